"""How far a box prediction is from the measurement: the paper's metrics per PCT and
duration (box.validate) plus the error of the mean, summarised over the calibration
and the held-out durations; and the rows that compare several models per PCT and
duration (the report's table and figure)."""

import numpy as np

from peachcal.box.trace import measured_points, residual_table
from peachcal.box.validate import per_fruit_metrics, range_metrics
from peachcal.paper import TOLERANCE_MM

__all__ = ["comparison", "errors"]


def errors(kind, measured, predicted, calibration, held_out):
    """Per PCT and duration: the paper's metrics (validate) plus the error of the mean
    (predicted - measured mean or range midpoint); summaries over the calibration
    and the held-out durations."""
    metrics = (per_fruit_metrics(predicted, measured) if kind == "per-fruit"
               else range_metrics(predicted, measured))
    table = residual_table(kind, measured, predicted)
    for pct, per in metrics.items():
        for duration, entry in per.items():
            rows = table[(table.pct == pct) & np.isclose(table.duration_s, float(duration))]
            entry["error_mm"] = float((rows.predicted_mm - rows.measured_mm).mean())
            entry["sim_mean_mm"] = float(predicted[(predicted.pct == pct) & np.isclose(
                predicted.snapshot_s, float(duration))].deformation_mm.mean())

    def summary(durations):
        rows = table[table.duration_s.isin(durations)]
        if rows.empty:
            return None
        err = (rows.predicted_mm - rows.measured_mm).to_numpy()
        doc = {"n": int(err.size), "mean_abs_error_mm": float(np.mean(np.abs(err))),
               "rmse_mm": float(np.sqrt(np.mean(err**2))),
               "share_within_0.2mm": float(np.mean(np.abs(err) <= TOLERANCE_MM)),
               "share_under_0.2mm": float(np.mean(err < -TOLERANCE_MM)),
               "share_over_0.2mm": float(np.mean(err > TOLERANCE_MM))}
        if kind == "ranges":
            ov = [metrics[p][f"{d:g}"]["range_overlap"] for p in metrics for d in durations
                  if f"{d:g}" in metrics[p]]
            doc["mean_range_overlap"] = float(np.mean(ov)) if ov else None
        return doc

    return {"metrics": metrics, "calibration": summary(calibration),
            "held_out": summary(held_out), "all": summary(calibration + held_out)}


# --------------------------------------------------------------------------- driver


def comparison(kind, measured, models, calibrate_on):
    """Rows for the report and the figure: per PCT and duration, the measurement and
    each model's min, mean, max and error of the mean."""
    points = measured_points(kind, measured)
    tables = {name: residual_table(kind, measured, frame) for name, frame in models.items()}
    rows = []
    for (duration, pct), group in points.groupby(["duration_s", "pct"]):
        row = {"pct": pct, "duration_s": float(duration),
               "role": "calibration" if duration in calibrate_on else "held-out"}
        if kind == "ranges":
            m = measured[(measured.pct == pct) & np.isclose(measured.duration_s, duration)]
            row["measured"] = {"min_mm": float(m.exp_min_mm.iloc[0]),
                               "max_mm": float(m.exp_max_mm.iloc[0]),
                               "mean_mm": float(group.measured_mm.iloc[0]),
                               "statistic": "range midpoint"}
        else:
            row["measured"] = {"min_mm": float(group.measured_mm.min()),
                               "max_mm": float(group.measured_mm.max()),
                               "mean_mm": float(group.measured_mm.mean()),
                               "statistic": "mean over fruits"}
        for name, frame in models.items():
            sel = frame[(frame.pct == pct) & np.isclose(frame.snapshot_s, duration)]
            if sel.empty:
                continue
            table = tables[name]
            t = table[(table.pct == pct) & np.isclose(table.duration_s, duration)]
            row[name] = {"min_mm": float(sel.deformation_mm.min()),
                         "mean_mm": float(sel.deformation_mm.mean()),
                         "max_mm": float(sel.deformation_mm.max()),
                         "error_mm": float((t.predicted_mm - t.measured_mm).mean())}
        rows.append(row)
    return rows


# --------------------------------------------------------------------------- report
