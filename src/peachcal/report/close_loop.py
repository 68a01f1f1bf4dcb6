"""close_loop.md: the residual, its trace, what was added, and the error before and after,
from a close_loop.json document."""

from peachcal.report.labels import MODEL_LABELS

__all__ = ["close_loop_markdown"]


def _fmt(x, spec=".2f"):
    return "–" if x is None else format(x, spec)


def close_loop_markdown(doc):
    """close_loop.md."""
    eff = doc["effect"]
    lines = [
        "# Close the loop: box deformations",
        "",
        f"Measured: `{doc['measured']}` ({doc['kind']}); observable: {doc['observable']}. "
        f"Durations {', '.join(f'{d:g}' for d in doc['durations_s'])} s; the flow is "
        f"calibrated on {', '.join(f'{d:g}' for d in doc['calibrate_on_s'])} s"
        + (f" and predicts {', '.join(f'{d:g}' for d in doc['held_out_s'])} s out of sample"
           if doc["held_out_s"] else "") + ".",
        "",
        "## 1–2. Residual and trace",
        "",
    ]
    lines += [f"- {e}" for e in eff["evidence"]]
    lines += ["", f"**Effect: {', '.join(eff['effects']) or 'none'}**"
              + (f" (ambiguous with {', '.join(eff['ambiguous_with'])})"
                 if eff["ambiguous_with"] else ""), ""]
    added = (eff.get("added") or eff.get("rejected") or {}).get("c_flow")
    if added:
        title = ("Added" if "added" in eff else
                 "Tried and not kept (it does not reduce the error)")
        lines += [f"## 3. {title}: a flow dashpot in series on every fruit contact", "",
                  f"c_flow = {added['value']:.4g} ± {_fmt(added['stderr'], '.2g')} N s/m "
                  f"(fitted on {added['fitted_on']['points']} points at "
                  f"{', '.join(f'{d:g}' for d in added['fitted_on']['durations_s'])} s)"
                  + (f"; as a creep specimen's b_flow: "
                     f"{added['specimen_b_flow_equivalent']['value']:.4g} N s/m"
                     if added["specimen_b_flow_equivalent"] else "") + ".",
                  "",
                  f"From the creep data: {added['creep_note']}"
                  + (f" -> c_flow = {added['from_creep']['value']:.4g} N s/m (a prediction "
                     "from the lab data alone, the `flow_creep` column)."
                     if added["from_creep"] else "."),
                  "",
                  f"The rerun at the fitted c_flow equals the linear prediction from the "
                  f"probe to {doc['after']['linearity_max_dev_mm']:.2g} mm.", ""]
    names = [n for n in ("paper_comparison", "before", "flow_creep", "flow_probe", "after")
             if any(n in row for row in doc["comparison"])]
    lines += ["## 4. Error before and after", "",
              "Mean per PCT and duration (range midpoint for the paper's ranges); error = "
              "model − measured [mm].", "",
              "| PCT | duration [s] | role | measured [mm] | "
              + " | ".join(MODEL_LABELS.get(n, n) for n in names) + " |",
              "|---|---|---|---|" + "---|" * len(names)]
    for row in doc["comparison"]:
        m = row["measured"]
        cells = [f"{row[n]['mean_mm']:.2f} ({row[n]['error_mm']:+.2f})" if n in row else "–"
                 for n in names]
        lines.append(f"| {row['pct']} | {row['duration_s']:g} | {row['role']} | "
                     f"{m['mean_mm']:.2f} [{m['min_mm']:.2f}–{m['max_mm']:.2f}] | "
                     + " | ".join(cells) + " |")
    ranges = doc["kind"] == "ranges"
    lines += ["", "Summary (mean |error|, RMSE, share of points within 0.2 mm"
              + (", mean overlap of the simulated and measured ranges" if ranges else "")
              + "):", "",
              "| model | calibration durations | held-out durations |", "|---|---|---|"]
    for n in names:
        entry = doc["after"] if n == "after" else doc.get(n)
        if not entry:
            continue
        cells = []
        for part in ("calibration", "held_out"):
            s = entry.get(part)
            cells.append("–" if not s else
                         f"{s['mean_abs_error_mm']:.3f} / {s['rmse_mm']:.3f} mm / "
                         f"{s['share_within_0.2mm']:.0%}"
                         + (f" / {s['mean_range_overlap']:.0%}" if ranges else ""))
        lines.append(f"| {MODEL_LABELS.get(n, n)} | {cells[0]} | {cells[1]} |")
    if doc.get("after"):
        rem = doc["after"]["remaining"]
        growth = rem.get("growth") or {}
        lines += ["", "What the after-residual still shows: "
                  + (", ".join(rem["effects"]) if rem["effects"] else
                     "no effect the data establish (growth p = "
                     f"{_fmt(growth.get('p_growth'), '.2g')}, residual against zero p = "
                     f"{_fmt(growth.get('p_nonzero'), '.2g')})") + ":", ""]
        lines += [f"- {e}" for e in rem["evidence"]]
    lines += ["", "![close the loop](close_loop.png)", ""]
    return "\n".join(lines)
