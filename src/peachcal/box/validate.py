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

The observable (as in close-loop, box.observable): a measured file's
``# measured_after_s`` (the time from the end of the test to the measurement; the
paper: 24 h) makes ``metrics`` compare what remains of the simulated deformation then
(permanent + recoverable · exp(-t/τ), τ the fruit's slowest retardation time from the
run's fruits.csv and, when the run folder has a run.json, its params), like for like;
the deformation under load at the end of the test, the paper's comparison, is reported
beside it as ``under_load_metrics``. Without it (or 0) ``metrics`` are under load and
there is no ``under_load_metrics``.
"""

import json
from pathlib import Path

import numpy as np
import pandas as pd

from peachcal.box.measured import read_measured, with_position
from peachcal.box.observable import observable, retardation_times
from peachcal.errors import InputError
from peachcal.paper import TOLERANCE_MM

__all__ = ["per_fruit_metrics", "range_metrics", "read_run", "run_params", "validate"]


def read_run(run_dir):
    run_dir = Path(run_dir)
    path = run_dir / "deformations.csv"
    if not path.exists():
        raise InputError("no deformations.csv: not a simulate-box run folder", file=run_dir)
    return pd.read_csv(path)


def run_params(run_dir):
    """The params a run was made with, from its run.json (written by simulate-box); {}
    when the folder has none (box.run.run_box called without a record): the
    retardation times then come from fruits.csv alone."""
    path = Path(run_dir) / "run.json"
    if not path.is_file():
        return {}
    try:
        record = json.loads(path.read_text())
    except (OSError, ValueError) as err:
        raise InputError(f"unreadable run.json: {err}", file=path) from None
    params = record.get("params") if isinstance(record, dict) else None
    return params if isinstance(params, dict) else {}


def _observed(run_dir, after_s):
    """(deformations as the measurement sees them, slowest retardation time [s] or None)."""
    run_dir = Path(run_dir)
    if not after_s:
        return read_run(run_dir), None
    read_run(run_dir)  # the folder check, with its message
    if not (run_dir / "fruits.csv").is_file():
        raise InputError("no fruits.csv: the measured file's measured_after_s needs the "
                         "fruits' retardation times; rerun simulate-box", file=run_dir)
    params = run_params(run_dir)
    tau = float(np.max(list(retardation_times(run_dir, params).values())))
    return observable(run_dir, params, after_s), tau


def _metrics(kind, sim, measured):
    return (per_fruit_metrics(sim, measured) if kind == "per-fruit"
            else range_metrics(sim, measured))


def _overall(metrics):
    diffs = [np.array(m["events"]["simulated_mm"]) - np.array(m["events"]["measured_mm"])
             for per in metrics.values() for m in per.values()]
    alld = np.concatenate(diffs)
    return {"n": int(alld.size),
            "share_within_0.2mm": float(np.mean(np.abs(alld) <= TOLERANCE_MM)),
            "share_under_0.2mm": float(np.mean(alld < -TOLERANCE_MM)),
            "share_over_0.2mm": float(np.mean(alld > TOLERANCE_MM))}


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
    """The validate document: kind, the observable, metrics per PCT and duration (like
    for like: what the measurement sees), ``under_load_metrics`` when the measurement
    was taken after the test (the paper's comparison), and the inputs."""
    kind, measured = read_measured(measured_path)
    after_s = float(measured.attrs.get("metadata", {}).get("measured_after_s", 0.0) or 0.0)
    sim, tau = _observed(run_dir, after_s)
    metrics = _metrics(kind, sim, measured)
    durations = sorted({float(d) for d in measured.duration_s})
    snapshots = sorted({float(t) for t in sim.snapshot_s})
    if not metrics:
        raise InputError(f"no measured duration ({', '.join(f'{d:g}' for d in durations)} s) "
                         f"is a snapshot of the run ({', '.join(f'{t:g}' for t in snapshots)}"
                         " s): run simulate-box with those snapshots", file=measured_path,
                         key="duration_s")
    doc = {"kind": kind, "run": str(run_dir), "measured": str(measured_path),
           "measured_after_s": after_s,
           "observable": (f"what remains {after_s:g} s after the test (permanent + "
                          f"recoverable x exp(-t/τ), τ ≤ {tau:.3g} s)" if after_s else
                          "the deformation under load at the end of the test"),
           "tolerance_mm": TOLERANCE_MM, "metrics": metrics,
           "durations_not_simulated_s": [d for d in durations
                                         if not any(np.isclose(d, t) for t in snapshots)]}
    if after_s:
        doc["retardation_s"] = tau
        doc["under_load_metrics"] = _metrics(
            kind, sim.assign(deformation_mm=sim.under_load_mm), measured)
    if kind == "per-fruit":
        doc["overall"] = _overall(metrics)
        if after_s:
            doc["under_load_overall"] = _overall(doc["under_load_metrics"])
    return doc, measured
