"""report.md of ``peachcal demo``: the lab fits and their diagnosis, the DEM
calibration, the box run against the paper's ranges, and the close-loop. Every
sentence is computed from the documents it is given."""

from peachcal import __version__
from peachcal.report.close_loop import close_loop_markdown

__all__ = ["box_section", "close_loop_section", "lab_section"]


def _effects(diagnosis):
    effects = ", ".join(diagnosis.get("effects") or []) or "–"
    others = diagnosis.get("ambiguous_with") or []
    return effects + (f" ({', '.join(others)})" if others else "")


def box_section(box, validation):
    """The box section of report.md."""
    lines = [
        "## The box on the vibrating table",
        "",
        f"The paper's scene (`data/scenes/pinto2018.yaml`, assumptions listed there) with "
        f"per-fruit contacts drawn from the creep population and sampled diameters (seed "
        f"{box['seed']}): {box['settle_s']:g} s of settling and 7200 s at 12 Hz, 1 mm, "
        f"{box['steps']} steps of {box['dt_s']:.3g} s in {box['wall_time_s']:.0f} s wall "
        "(run folder `box_run/`).",
        "",
        "| PCT | duration [s] | simulated [mm] | measured (paper) [mm] | inside | "
        "covers measured range |",
        "|---|---|---|---|---|---|",
    ]
    for pct, per in validation["metrics"].items():
        for duration, m in per.items():
            lines.append(f"| {pct} | {duration} | {m['sim_min_mm']:.2f}–{m['sim_max_mm']:.2f} | "
                         f"{m['exp_min_mm']:.2f}–{m['exp_max_mm']:.2f} | "
                         f"{'yes' if m['inside_measured_range'] else 'no'} | "
                         f"{m['measured_range_covered']:.0%} |")
    lines += [
        "",
        f"`permanent_mm`: {box['permanent_note']}. The measured values (taken 24 h after "
        "the test) grow with duration; the Kelvin–Voigt ones do not.",
        "",
        "![box deformation map](box_run/deformation_map.png)",
        "",
        "![validation](validation.png)",
        "",
    ]
    return "\n".join(lines)


def close_loop_section(loop):
    """The close-loop section of report.md: close_loop/close_loop.md one level down."""
    text = close_loop_markdown(loop).replace("](close_loop.png)", "](close_loop/close_loop.png)")
    body = text.split("\n", 1)[1]
    return "\n".join([
        "## Close the loop on the paper's measurement",
        "",
        "The box run above is the before run; the measurement was taken 24 h after the "
        "test (`data/box/pinto2018_ranges.csv`), so what it shows is what did not recover. "
        "Details, the runs and `params_closed.yaml` (the model with the added effect) are "
        "in `close_loop/`.",
        body.replace("\n## ", "\n### ")])


def _pm(p, fmt=".4g"):
    err = "–" if p["stderr"] is None else format(p["stderr"], fmt)
    return f"{format(p['value'], fmt)} ± {err}"


def lab_section(creep_doc, friction_doc, calibration, dem, data_dir):
    """The demo's report.md."""
    lines = [
        "# peachcal demo report",
        "",
        f"peachcal {__version__}. Data: `{data_dir}` (the shipped files are **synthetic**, "
        "made by `tools/make_data.py`; see the README in each data folder).",
        "",
        "## Creep tests: Kelvin–Voigt fits (the paper's model)",
        "",
        "x(t) = F/k · (1 − exp(−t/t_rel)), t_rel = b/k; ± one standard error.",
        "",
        "| specimen | k [N/m] | b [N s/m] | t_rel [s] | corr(k,b) | RMSE [µm] | R² | "
        "residual structured | diagnosed effect (ambiguous with) | RMSE after [µm] |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for s in creep_doc["specimens"]:
        p = s["parameters"]
        lines.append(
            f"| {s['sample_id']} | {_pm(p['k'])} | {_pm(p['b'])} | {_pm(p['t_rel'])} | "
            f"{s['correlations']['k,b']:.3f} | {s['statistics']['rmse'] * 1e6:.2f} | "
            f"{s['statistics']['r2']:.6f} | {'**yes**' if s['diagnosis']['structured'] else 'no'}"
            f" | {_effects(s['diagnosis'])} | {s['diagnosis']['after']['rmse'] * 1e6:.2f} |")
    pop = creep_doc["population"]["parameters"]
    lines += [
        "",
        f"Population of {creep_doc['population']['n_specimens']} specimens (mean, sd, CV):",
        "",
        "| parameter | mean | sd | CV |",
        "|---|---|---|---|",
    ]
    for name, s in pop.items():
        lines.append(f"| {name} [{s['unit']}] | {s['mean']:.4g} | {s['sd']:.4g} | "
                     f"{100 * s['cv']:.1f} % |")
    structured = creep_doc["diagnosis"]["structured_specimens"]
    lines += [
        "",
        "The paper's values for comparison: k = 1044 N/m, b = 38750 N s/m (t_rel ≈ 37.1 s).",
        "",
        ("Specimens whose KV residual is structured (runs or Ljung–Box test, p < 0.01): "
         + ", ".join(structured) + ". A plain KV contact misses something in these curves; "
         "`fit-creep --model kv-instant | burgers | kv2` fits the richer models."
         ) if structured else "No KV residual shows structure.",
        "",
        "![creep fits](creep_fit.png)",
        "",
        "## Shear-box friction",
        "",
    ]
    mu = friction_doc["parameters"]["mu"]
    st = friction_doc["statistics"]
    lo, hi = mu["ci95"]
    lines += [
        f"Coulomb F = mu·N through the origin over {st['n']} trials: mu = {_pm(mu)} "
        f"(95 % CI {lo:.4f}–{hi:.4f}), RMSE {st['rmse']:.3g} N. The paper reports 0.512.",
        "",
        "![friction fit](friction_fit.png)",
        "",
    ]
    lines += [
        "## DEM creep test calibrated to the fit",
        "",
        f"The DEM specimen: {dem['representation']}. Starting from the fitted values "
        f"used naively as DEM inputs (the paper's starting point) the DEM curve misses "
        f"the fit by rmse_rel "
        f"{calibration['rmse_rel_initial']:.1%} of F/k; after {calibration['iterations']} "
        f"iterations ({calibration['dem_runs']} DEM runs, {calibration['wall_time_s']:.1f} s) "
        f"it is {calibration['rmse_rel']:.2g} (target ≤ {calibration['target_rmse_rel']:.1%}"
        f"; {'converged' if calibration['converged'] else 'NOT converged'}).",
        "",
        "| DEM input | fitted value used naively | calibrated |",
        "|---|---|---|",
    ]
    for name, start in calibration["initial"].items():
        lines.append(f"| {name} [{start['unit']}] | {start['value']:.5g} | "
                     f"{dem[name]['value']:.5g} |")
    lines += ["", "![DEM calibration](dem_calibration.png)", ""]
    notes = creep_doc.get("warnings", []) + friction_doc.get("warnings", [])
    if notes:
        lines += ["## Warnings", ""] + [f"- {w}" for w in notes] + [""]
    lines += ["All parameters, statistics and provenance are in `params.yaml`.", ""]
    return "\n".join(lines)
