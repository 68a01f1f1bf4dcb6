"""The short human summaries of the commands' results: plain text, a few lines, built
from the documents the commands write (and the records they return). The command line
prints them on stderr; nothing here prints."""

from peachcal.report.diagnosis import findings_line, population_findings

__all__ = ["box_run_summary", "calibration_summary", "close_loop_summary", "creep_summary",
           "demo_summary", "ensemble_failures", "ensemble_summary", "friction_summary",
           "quantity", "sensitivity_summary", "validation_summary"]


def quantity(p, digits=4):
    """``value ± stderr unit`` of a document's parameter entry."""
    err = "n/a" if p["stderr"] is None else f"{p['stderr']:.{digits}g}"
    unit = "" if p["unit"] == "1" else f" {p['unit']}"
    return f"{p['value']:.{digits}g} ± {err}{unit}"


def creep_summary(doc):
    """Per specimen of a creep section, the parameters, the RMSE and the effects a
    structured residual names; with several specimens the population."""
    lines = []
    for entry in doc.get("specimens", [doc]):
        params = ", ".join(f"{k} = {quantity(v)}" for k, v in entry["parameters"].items())
        lines.append(f"{entry['sample_id']}: {params}; rmse "
                     f"{entry['statistics']['rmse']:.3g} m")
        if entry["diagnosis"]["structured"]:
            lines.append(f"  {findings_line(entry['diagnosis'])}")
    if "population" in doc:
        params = ", ".join(f"{k} = {quantity(v)}" for k, v in doc["parameters"].items())
        lines.append(f"population ({doc['population']['n_specimens']} specimens): {params}")
        across = population_findings(doc["diagnosis"])
        if across:
            lines.append(f"  {across}")
    return "\n".join(lines)


def friction_summary(doc):
    """mu ± stderr, its 95 % confidence interval and the number of trials."""
    mu = doc["parameters"]["mu"]
    lo, hi = mu["ci95"]
    return (f"mu = {quantity(mu)} (95 % CI {lo:.4f}-{hi:.4f}), n = "
            f"{doc['statistics']['n']}")


def calibration_summary(result):
    """The error before and after, iterations, DEM runs, wall time, the inputs and
    whether it converged, of a calibrate.CalibrationResult."""
    inputs = ", ".join(f"{k} = {v:.5g}" for k, v in result.inputs.items())
    return (f"calibrate-dem ({result.model}): rmse_rel {result.rmse_rel_initial:.3g} "
            f"(fitted values used naively) -> {result.rmse_rel:.2g} in "
            f"{result.iterations} iterations, {result.dem_runs} DEM runs, "
            f"{result.wall_time:.1f} s; {inputs}; "
            f"{'converged' if result.converged else 'NOT converged'}")


def box_run_summary(summary, run_dir):
    """The range of each PCT per snapshot, the steps, simulated and wall time of a box
    run's summary.json, and the folder written."""
    lines = []
    for snap, per in summary["snapshots"].items():
        text = ", ".join(f"{pct} {v['min_mm']:.3f}-{v['max_mm']:.3f} mm"
                         for pct, v in per.items())
        lines.append(f"t = {snap} s: {text}")
    lines.append(f"simulate-box: {summary['steps']} steps of {summary['dt_s']:.3g} s, "
                 f"{summary['sim_time_s']:g} sim-s in {summary['wall_time_s']:.1f} s wall; "
                 f"wrote {run_dir}")
    return "\n".join(lines)


def ensemble_summary(doc, snapshot, out_dir):
    """Each PCT's 90 % band and median at ``snapshot`` [s] (the last) of ensemble.json,
    the replicates completed, the wall time and the folder written."""
    lines = []
    for pct, bands in doc["quantiles"].items():
        b = bands.get(f"{snapshot:g}")
        if b:
            lines.append(f"{pct} at {snapshot:g} s: 90 % band {b['q05']:.3f}-{b['q95']:.3f} "
                         f"mm, median {b['q50']:.3f} mm ({b['n']} fruits)")
    lines.append(f"ensemble: {doc['completed']} of {doc['replicates']} replicates in "
                 f"{doc['wall_time_s']:.1f} s wall; wrote {out_dir}")
    return "\n".join(lines)


def ensemble_failures(doc):
    """One line per replicate of ensemble.json that failed twice, with its error."""
    return [f"replicate {f['replicate']} failed twice: {f['error']}" for f in doc["failed"]]


def sensitivity_summary(doc, out_dir):
    """Per PCT the three inputs of largest total index (ST ± conf, S1), the box runs,
    the wall time and the folder written, of sensitivity.json."""
    lines = []
    for pct, per in doc["indices"].items():
        ranked = sorted(per.items(), key=lambda kv: -kv[1]["ST"])[:3]
        lines.append(f"{pct}: " + ", ".join(
            f"{name} ST {v['ST']:.2f} ± {v['ST_conf']:.2f} (S1 {v['S1']:.2f})"
            for name, v in ranked))
    lines.append(f"sensitivity: {doc['runs']} box runs in {doc['wall_time_s']:.1f} s wall; "
                 f"wrote {out_dir}")
    return "\n".join(lines)


def _metrics_text(kind, m):
    if kind == "per-fruit":
        r2 = "–" if m["r2"] is None else f"{m['r2']:.3f}"
        return (f"R2 {r2}, RMSE {m['rmse_mm']:.3f} mm, within 0.2 mm "
                f"{m['share_within_0.2mm']:.0%}, under {m['share_under_0.2mm']:.0%}"
                f", over {m['share_over_0.2mm']:.0%}")
    return (f"simulated {m['sim_min_mm']:.2f}-{m['sim_max_mm']:.2f} mm, "
            f"measured {m['exp_min_mm']:.2f}-{m['exp_max_mm']:.2f} mm, "
            f"{'inside' if m['inside_measured_range'] else 'NOT inside'}, "
            f"covers {m['measured_range_covered']:.0%} of the measured range")


def validation_summary(doc):
    """The observable, the metrics per PCT and duration (under load too where that
    differs), and an ensemble's coverage and scores, of validate's document."""
    under = doc.get("under_load_metrics")
    differs = under is not None and under != doc["metrics"]
    lines = [f"observable: {doc['observable']}"]
    for pct, per in doc["metrics"].items():
        for duration, m in per.items():
            lines.append(f"{pct} {duration} s: {_metrics_text(doc['kind'], m)}")
            if differs and duration in under.get(pct, {}):
                lines.append(f"{pct} {duration} s under load (the paper's comparison): "
                             f"{_metrics_text(doc['kind'], under[pct][duration])}")
    if "ensemble" in doc:
        ens = doc["ensemble"]
        lines.append(f"ensemble of {ens['replicates']} replicates, {ens['band']} band: mean "
                     f"coverage {ens['coverage_mean']:.0%}")
        for pct, per in ens["per_pct"].items():
            for duration, e in per.items():
                extra = (f", CRPS {e['crps_mm']:.3f} mm" if "crps_mm" in e else
                         f", measured ends: CRPS {e['min']['crps_mm']:.3f} / "
                         f"{e['max']['crps_mm']:.3f} mm")
                lines.append(f"  {pct} {duration} s: coverage {e['coverage']:.0%}{extra}")
    return "\n".join(lines)


def close_loop_summary(doc, out_dir):
    """The effect found, the errors before and after, c_flow's uncertainty over an
    ensemble, the held-out check and the files written, of close_loop.json."""
    effect = doc["effect"]
    lines = [f"close-loop: effect {', '.join(effect['effects']) or 'none'}"
             + (f" (ambiguous with {', '.join(effect['ambiguous_with'])})"
                if effect["ambiguous_with"] else "")]
    for label, entry in (("before", doc["before"]), ("after", doc["after"])):
        if entry:
            parts = [f"{part} mean |error| {entry[part]['mean_abs_error_mm']:.3f} mm"
                     for part in ("calibration", "held_out") if entry.get(part)]
            lines.append(f"  {label}: {', '.join(parts)}")
    added = (effect.get("added") or {}).get("c_flow") or {}
    if added.get("uncertainty"):
        u = added["uncertainty"]
        lo, hi = u["combined_interval"]
        lines.append(f"  c_flow {added['value']:.4g} N s/m: fit se {u['fit_stderr'] or 0:.2g},"
                     f" sd over {u['replicates']} replicates {u['replicate_sd']:.2g}, "
                     f"combined se {u['combined_stderr']:.2g}, {u['level']:.0%} interval "
                     f"{lo:.4g}-{'inf' if hi is None else format(hi, '.4g')} N s/m")
    check = doc.get("held_out_check")
    for label in ("after", "before"):
        if check and check.get(label):
            lines.append(f"  held out ({', '.join(f'{d:g}' for d in check['durations_s'])}"
                         f" s), {label} ensemble's {check[label]['band']} band: coverage "
                         f"{check[label]['coverage']:.0%}, interval score "
                         f"{check[label]['interval_score_mm']:.3f} mm")
    lines.append(f"close-loop: wrote {out_dir}/close_loop.md, close_loop.json, "
                 "close_loop.png, params_closed.yaml, runs/")
    return "\n".join(lines)


def demo_summary(summary, out_dir):
    """The files and folders the demo wrote."""
    folders = ", ".join(f"{name}/" for name in summary["folders"])
    return f"peachcal demo: wrote {', '.join(summary['files'])} and {folders} to {out_dir}"
