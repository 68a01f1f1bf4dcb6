"""``validate``: a box run against measured deformations, with the paper's metrics.

Two kinds of measured file (box.measured):

- per fruit: ``duration_s, pct, layer, position, deformation_mm[, replicate]``
  (replicates are averaged). Simulated and measured values pair by position; the
  events are then sorted by the measured value, as in the paper's Figures 4-12.
  Metrics per PCT and duration: RMSE, R² (1 - SS_res/SS_tot of the simulation as a
  prediction of the measurement), r2_trend (squared correlation of the pairs, the
  R² of a trend line through them: the paper's Table 1 does not say which it
  used), and the shares of events within 0.2 mm, underestimated (simulated below
  measured by more than 0.2 mm) and overestimated by more than 0.2 mm.
- ranges (the paper's published summary, data/box/pinto2018_ranges.csv):
  ``duration_s, pct, exp_min_mm, exp_max_mm, sim_min_mm, sim_max_mm``. Without
  per-fruit values only ranges compare: the overlap of the simulated and measured
  intervals (intersection over union), the share of the measured range the
  simulated one covers, and whether it lies inside; for peachcal and for the
  paper's YADE.
"""

from pathlib import Path

import numpy as np
import pandas as pd

from peachcal.box.measured import read_measured, with_position
from peachcal.errors import InputError
from peachcal.paper import TOLERANCE_MM

__all__ = ["per_fruit_metrics", "range_metrics", "read_run", "validate"]


def read_run(run_dir):
    run_dir = Path(run_dir)
    path = run_dir / "deformations.csv"
    if not path.exists():
        raise InputError("no deformations.csv: not a simulate-box run folder", file=run_dir)
    return pd.read_csv(path)


def per_fruit_metrics(sim, exp):
    exp = (exp.groupby(["duration_s", "pct", "layer", "position"], as_index=False)
           .deformation_mm.mean())
    sim = with_position(sim)
    metrics = {}
    for (duration, pct), e in exp.groupby(["duration_s", "pct"]):
        s = sim[(np.isclose(sim.snapshot_s, duration)) & (sim.pct == pct)]
        if s.empty:
            continue
        pairs = e.merge(s[["layer", "position", "deformation_mm"]], on=["layer", "position"],
                        suffixes=("_exp", "_sim")).sort_values("deformation_mm_exp")
        x, y = pairs.deformation_mm_exp.to_numpy(), pairs.deformation_mm_sim.to_numpy()
        diff = y - x
        ss_tot = float(np.sum((x - x.mean()) ** 2))
        r = np.corrcoef(x, y)[0, 1] if len(x) > 2 and np.std(y) > 0 and np.std(x) > 0 else np.nan
        metrics.setdefault(pct, {})[f"{duration:g}"] = {
            "n": len(x),
            "rmse_mm": float(np.sqrt(np.mean(diff**2))),
            "r2": float(1 - np.sum(diff**2) / ss_tot) if ss_tot > 0 else None,
            "r2_trend": None if not np.isfinite(r) else float(r**2),
            "share_within_0.2mm": float(np.mean(np.abs(diff) <= TOLERANCE_MM)),
            "share_under_0.2mm": float(np.mean(diff < -TOLERANCE_MM)),
            "share_over_0.2mm": float(np.mean(diff > TOLERANCE_MM)),
            "events": {"measured_mm": x.tolist(), "simulated_mm": y.tolist()},
        }
    return metrics


def _overlap(a0, a1, b0, b1):
    inter = max(0.0, min(a1, b1) - max(a0, b0))
    union = max(a1, b1) - min(a0, b0)
    return inter / union if union > 0 else 1.0


def _covered(a0, a1, b0, b1):
    """Share of the measured range [b0, b1] that the simulated range [a0, a1] covers."""
    inter = max(0.0, min(a1, b1) - max(a0, b0))
    return inter / (b1 - b0) if b1 > b0 else float(a0 <= b0 <= a1)


def range_metrics(sim, ranges):
    metrics = {}
    for _, r in ranges.iterrows():
        s = sim[np.isclose(sim.snapshot_s, r.duration_s) & (sim.pct == r.pct)]
        if s.empty:
            continue
        lo, hi = float(s.deformation_mm.min()), float(s.deformation_mm.max())
        entry = {"sim_min_mm": lo, "sim_max_mm": hi,
                 "exp_min_mm": float(r.exp_min_mm), "exp_max_mm": float(r.exp_max_mm),
                 "range_overlap": _overlap(lo, hi, r.exp_min_mm, r.exp_max_mm),
                 "measured_range_covered": _covered(lo, hi, r.exp_min_mm, r.exp_max_mm),
                 "inside_measured_range": bool(r.exp_min_mm <= lo and hi <= r.exp_max_mm),
                 "mean_minus_measured_midpoint_mm":
                     float(s.deformation_mm.mean() - (r.exp_min_mm + r.exp_max_mm) / 2)}
        if "sim_min_mm" in r and np.isfinite(r.get("sim_min_mm", np.nan)):
            entry["paper_sim_range_overlap"] = _overlap(r.sim_min_mm, r.sim_max_mm,
                                                        r.exp_min_mm, r.exp_max_mm)
            entry["paper_sim_measured_range_covered"] = _covered(
                r.sim_min_mm, r.sim_max_mm, r.exp_min_mm, r.exp_max_mm)
        metrics.setdefault(r.pct, {})[f"{r.duration_s:g}"] = entry
    return metrics


def validate(run_dir, measured_path):
    """The validate document: kind, metrics per PCT and duration, and the inputs."""
    sim = read_run(run_dir)
    kind, measured = read_measured(measured_path)
    metrics = (per_fruit_metrics(sim, measured) if kind == "per-fruit"
               else range_metrics(sim, measured))
    durations = sorted({float(d) for d in measured.duration_s})
    snapshots = sorted({float(t) for t in sim.snapshot_s})
    if not metrics:
        raise InputError(f"no measured duration ({', '.join(f'{d:g}' for d in durations)} s) "
                         f"is a snapshot of the run ({', '.join(f'{t:g}' for t in snapshots)}"
                         " s): run simulate-box with those snapshots", file=measured_path,
                         key="duration_s")
    doc = {"kind": kind, "run": str(run_dir), "measured": str(measured_path),
           "tolerance_mm": TOLERANCE_MM, "metrics": metrics,
           "durations_not_simulated_s": [d for d in durations
                                         if not any(np.isclose(d, t) for t in snapshots)]}
    if kind == "per-fruit":
        diffs = [np.array(m["events"]["simulated_mm"]) - np.array(m["events"]["measured_mm"])
                 for per in metrics.values() for m in per.values()]
        alld = np.concatenate(diffs)
        doc["overall"] = {"n": int(alld.size),
                          "share_within_0.2mm": float(np.mean(np.abs(alld) <= TOLERANCE_MM)),
                          "share_under_0.2mm": float(np.mean(alld < -TOLERANCE_MM)),
                          "share_over_0.2mm": float(np.mean(alld > TOLERANCE_MM))}
    return doc, measured
