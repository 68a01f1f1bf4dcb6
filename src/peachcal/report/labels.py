"""Names of the models that close-loop compares, as the report and the figure show them."""

__all__ = ["MODEL_LABELS"]

MODEL_LABELS = {
    "paper_comparison": "KV under load (the paper's comparison)",
    "before": "KV, what remains at the measurement",
    "flow_creep": "+ viscous flow, c_flow from the creep data",
    "after": "+ viscous flow, c_flow fitted on the box",
}
