"""The residual of a box prediction against the measurement, and the box effect it
points to (docs/close_loop.md).

The residual (measured - predicted, per fruit or per range midpoint) is regressed on
duration with one level per PCT. Box catalogue: ``viscous-flow`` when it grows
(one-sided p < :data:`ALPHA_GROWTH` and by at least :data:`MIN_GROWTH_MM` over the
measured durations) while the model does not; a relevant structure that does not
grow is ``unexplained``; otherwise ``effects: []``. Measured under load, a slow
recoverable element would grow the same way: ``ambiguous_with:
[second-retardation]``.
"""

import math

import numpy as np

from peachcal.box.measured import with_position
from peachcal.errors import InputError
from peachcal.paper import TOLERANCE_MM

__all__ = ["ALPHA_GROWTH", "ALPHA_STRUCTURE", "MIN_GROWTH_MM", "measured_points",
           "residual_table", "trace"]

#: one-sided level of the growth test (few points: 3 durations x 3 PCTs for ranges)
ALPHA_GROWTH = 0.05
#: the least growth over the measured durations that counts [mm]: a quarter of the
#: paper's 0.2 mm tolerance (what a curvature gauge resolves)
MIN_GROWTH_MM = 0.05
#: level of the test that the residual is not zero (its PCT levels and slope)
ALPHA_STRUCTURE = 0.01


def measured_points(kind, measured):
    """(pct, duration_s, layer, position, measured_mm): per fruit (replicates
    averaged), or the range midpoints."""
    if kind == "per-fruit":
        return (measured.groupby(["duration_s", "pct", "layer", "position"], as_index=False)
                .deformation_mm.mean().rename(columns={"deformation_mm": "measured_mm"}))
    points = measured[["duration_s", "pct"]].copy()
    points["measured_mm"] = (measured.exp_min_mm + measured.exp_max_mm) / 2
    return points


def residual_table(kind, measured, predicted):
    """Measured, predicted and residual (measured - predicted) [mm] per point."""
    points = measured_points(kind, measured)
    sim = with_position(predicted)
    if kind == "per-fruit":
        merged = points.merge(sim.rename(columns={"snapshot_s": "duration_s"})
                              [["duration_s", "pct", "layer", "position", "deformation_mm"]],
                              on=["duration_s", "pct", "layer", "position"], how="inner")
    else:
        means = (sim.groupby(["snapshot_s", "pct"], as_index=False).deformation_mm.mean()
                 .rename(columns={"snapshot_s": "duration_s"}))
        merged = points.merge(means, on=["duration_s", "pct"], how="inner")
    merged = merged.rename(columns={"deformation_mm": "predicted_mm"})
    merged["residual_mm"] = merged.measured_mm - merged.predicted_mm
    return merged


def _growth(points, column):
    """OLS of ``column`` on duration [h] with one level per PCT: slope [mm/h], its
    stderr, the one-sided p of slope > 0, and the F-test p of the whole model against
    zero. With one duration (or too few points for a slope) the slope entries are
    None and the F-test is that of the PCT levels alone; None when even those leave
    no degree of freedom."""
    import statsmodels.api as sm
    from scipy import stats

    hours = points.duration_s.to_numpy() / 3600.0
    pcts = sorted(points.pct.unique())
    levels = [(points.pct == p).to_numpy(float) for p in pcts]
    y = points[column].to_numpy()
    with_slope = np.ptp(hours) > 0 and len(y) > len(levels) + 1
    design = np.column_stack([*levels, hours] if with_slope else levels)
    if len(y) <= design.shape[1]:
        return None
    fit = sm.OLS(y, design).fit()
    # the whole model against a zero residual (no intercept in the null)
    rss0, rss1 = float(y @ y), float(fit.ssr)
    k = design.shape[1]
    if rss1 > 0:
        f = ((rss0 - rss1) / k) / (rss1 / fit.df_resid)
        p_structure = float(stats.f.sf(f, k, fit.df_resid))
    else:
        p_structure = 0.0 if rss0 > 0 else 1.0
    doc = {"slope_mm_per_h": None, "stderr_mm_per_h": None, "p_growth": None,
           "growth_over_durations_mm": None, "p_nonzero": p_structure, "n": len(y),
           "dof": int(fit.df_resid)}
    if with_slope:
        slope, se = float(fit.params[-1]), float(fit.bse[-1])
        t = slope / se if se > 0 else (math.inf if slope > 0 else -math.inf)
        doc.update(slope_mm_per_h=slope, stderr_mm_per_h=se,
                   p_growth=float(stats.t.sf(t, fit.df_resid)),
                   growth_over_durations_mm=slope * float(np.ptp(hours)))
    return doc


def trace(kind, measured, predicted, *, measured_after_s=0.0, retardation_s=None,
          model_has_flow=False):
    """The residual of a prediction against the measurement, and the box effect it
    points to (module docstring, step 2). ``model_has_flow``: the predicting model
    has a flow dashpot already (a growing residual then means too little flow)."""
    table = residual_table(kind, measured, predicted)
    if table.empty:
        raise InputError("no measured point matches the simulated fruits and snapshots",
                         key="position")
    growth = _growth(table, "residual_mm")
    model = _growth(table, "predicted_mm")
    rms = float(np.sqrt(np.mean(table.residual_mm**2)))
    evidence, effects, ambiguous = [], [], []
    result = {"residual_rms_mm": rms, "growth": growth, "model_growth": model,
              "points": _points_doc(table)}
    if growth is None:
        evidence.append(f"{len(table)} points for {table.pct.nunique()} PCT levels: too "
                        f"few to test (residual rms {rms:.3f} mm)")
        return {"effects": [], "ambiguous_with": [], "evidence": evidence,
                "structured": None, **result}
    testable = growth["p_growth"] is not None
    grows = testable and (growth["p_growth"] < ALPHA_GROWTH
                          and growth["growth_over_durations_mm"] >= MIN_GROWTH_MM)
    structured = grows or (growth["p_nonzero"] < ALPHA_STRUCTURE and rms > TOLERANCE_MM / 2)
    span = f"{table.duration_s.min():g}-{table.duration_s.max():g} s"
    if testable:
        evidence.append(
            f"residual grows by {growth['slope_mm_per_h']:.3f} ± "
            f"{growth['stderr_mm_per_h']:.3f} mm/h (one-sided p = {growth['p_growth']:.3g};"
            f" {growth['growth_over_durations_mm']:.2f} mm over {span})")
    else:
        evidence.append(f"one duration ({span}) or too few points: growth with duration "
                        "cannot be tested")
    by_pct = table.groupby("pct").residual_mm.mean()
    evidence.append("mean residual per PCT: " + ", ".join(
        f"{pct} {value:+.2f} mm" for pct, value in by_pct.items()))
    if model is not None and model["growth_over_durations_mm"] is not None:
        evidence.append(f"the model grows by {model['growth_over_durations_mm']:.3f} mm "
                        f"over {span}")
    irrecoverable = bool(measured_after_s) and retardation_s is not None and \
        measured_after_s >= 5 * retardation_s
    if irrecoverable:
        remaining = float(predicted.deformation_mm.mean())
        evidence.append(
            f"measured {measured_after_s:g} s after the test, "
            f"{measured_after_s / retardation_s:.0f} retardation times: only irrecoverable "
            "deformation is left "
            f"(the model leaves {remaining:.3f} mm on average; measured "
            f"{table.measured_mm.mean():.3f} mm)")
    if grows:
        # the measurement grows faster than the model: permanent deformation
        # accumulating with time, or more of it than the model's flow gives
        effects = ["viscous-flow"]
        if model_has_flow:
            evidence.append("the model's flow dashpot gives too little flow: refit c_flow")
        if not irrecoverable:
            # under load a slow recoverable element grows the same way
            ambiguous = ["second-retardation"]
            evidence.append("measured under load: recoverable or not cannot be told")
    elif structured:
        effects = ["unexplained"]
        evidence.append(f"residual rms {rms:.3f} mm (F-test against zero p = "
                        f"{growth['p_nonzero']:.3g}) that "
                        + (f"does not grow with duration (by {MIN_GROWTH_MM} mm or more)"
                           if testable else "cannot be tested for growth")
                        + ": no box effect in the catalogue explains it")
    return {"effects": effects, "ambiguous_with": ambiguous, "evidence": evidence,
            "structured": bool(structured), **result}


def _points_doc(table):
    return [{k: (float(v) if isinstance(v, np.floating | float) else
                 int(v) if isinstance(v, np.integer) else v) for k, v in row.items()}
            for row in table.to_dict("records")]


# --------------------------------------------------------------------------- the flow
