"""``peachcal demo``: the whole pipeline on the shipped data, into one folder with
params.yaml, figures and report.md.

Every shipped creep specimen fitted with the paper's KV model and its residual
diagnosed, the shear-box friction fit, the DEM creep test calibrated against the
population fit, one params.yaml, the 7200 s box run with snapshots and its
validation against the paper's ranges, and the close-loop on the paper's
measurement (close_loop/: the residual traced to viscous flow, the flow added,
calibrated on 60 and 90 min and checked on 120 min).
"""

from importlib import resources
from pathlib import Path

from peachcal import __version__, export, plotting
from peachcal.calibrate import calibrate_dem
from peachcal.close_loop import close_loop
from peachcal.close_loop import report as loop_report
from peachcal.diagnose import diagnose_creep
from peachcal.errors import InputError
from peachcal.fit import fit_creep, fit_friction
from peachcal.load import read_creep_csv, read_friction_csv
from peachcal.simulate import load_scene, run_box
from peachcal.validate import validate

__all__ = ["LabPipeline", "run_demo", "shipped_data_dir"]


def shipped_data_dir():
    """The shipped ``data/`` folder: inside the installed wheel, or the source checkout's."""
    packaged = Path(str(resources.files("peachcal"))) / "shipped_data"
    if packaged.is_dir():
        return packaged
    checkout = Path(__file__).resolve().parents[2] / "data"
    if checkout.is_dir():
        return checkout
    raise InputError("shipped data not found: reinstall peachcal (pip install .)")


class LabPipeline:
    """The lab stage on a data folder: the creep tests and their KV fits, the friction
    fit, and params (creep, friction, fruit, dem, calibration sections)."""

    def __init__(self, data_dir=None):
        data = Path(data_dir) if data_dir is not None else shipped_data_dir()
        creep_files = sorted((data / "creep").glob("*.csv"))
        friction_files = sorted((data / "friction").glob("*.csv"))
        if not creep_files or not friction_files:
            raise InputError("no creep or friction CSV files in the data folder", file=data)
        self.data = data
        self.tests = [read_creep_csv(f) for f in creep_files]
        self.creep_fits = []
        for test in self.tests:
            fit = fit_creep(test, "kv")
            fit.diagnosis, _ = diagnose_creep(test, fit)
            self.creep_fits.append(fit)
        self.friction_fit = fit_friction([read_friction_csv(f) for f in friction_files])
        self.params = {"creep": export.creep_document(self.creep_fits),
                       "friction": export.friction_document(self.friction_fit),
                       "fruit": export.fruit_section(self.tests)}
        self.calibration = calibrate_dem(self.params)
        self.params.update(export.dem_sections(self.calibration, self.params))


def run_demo(out_dir, data_dir=None):
    """Run the pipeline on the shipped data and write the demo folder; returns a summary."""
    out_dir = Path(out_dir)
    if out_dir.exists() and not out_dir.is_dir():
        raise InputError("--out names a file, expected a folder", file=out_dir)
    lab = LabPipeline(data_dir)
    data, params, calibration = lab.data, lab.params, lab.calibration
    creep_fits, friction_fit = lab.creep_fits, lab.friction_fit
    creep_doc, friction_doc = params["creep"], params["friction"]
    files = {
        "creep_fit.png": plotting.figure_bytes(plotting.creep_figure(creep_fits),
                                               "creep_fit.png"),
        "friction_fit.png": plotting.figure_bytes(plotting.friction_figure(friction_fit),
                                                  "friction_fit.png"),
        "dem_calibration.png": plotting.figure_bytes(plotting.calibration_figure(calibration),
                                                     "dem_calibration.png"),
        "report.md": report(creep_doc, friction_doc, params["calibration"], params["dem"], data),
    }
    out_dir.mkdir(parents=True, exist_ok=True)
    # the box: the paper's scene with per-fruit materials and sampled diameters (the
    # measured spread is biological), 7200 s, then validation against the ranges
    config = load_scene(data / "scenes" / "pinto2018.yaml")
    config.diameters, config.material = "sampled", "per-fruit"
    box = run_box(params, config, out_dir / "box_run", seed=2018)
    validation, _ranges = validate(out_dir / "box_run", data / "box" / "pinto2018_ranges.csv")
    files["validation.png"] = plotting.figure_bytes(plotting.validation_figure(validation),
                                                    "validation.png")
    files["validation.yaml"] = export.dump_yaml(validation)
    files["report.md"] += box_report(box, validation)
    # close the loop on the paper's measurement, reusing the box run as the before run
    loop = close_loop(params, data / "box" / "pinto2018_ranges.csv", config,
                      out_dir / "close_loop", seed=2018, before_run=out_dir / "box_run")
    files["report.md"] += close_loop_report(loop)
    # a fresh document each run: the demo never merges into an older one
    files = {"params.yaml": export.dump_yaml(export.merge_params(None, params)), **files}
    for name, payload in files.items():
        export.write_atomic(out_dir / name, payload)
    return {"out": str(out_dir), "files": list(files),
            "creep": {"model": creep_doc["model"],
                      "parameters": creep_doc["parameters"],
                      "structured_specimens": creep_doc["diagnosis"]["structured_specimens"]},
            "friction": {"mu": friction_doc["parameters"]["mu"]},
            "calibration": {k: params["calibration"][k] for k in
                            ("iterations", "rmse_rel_initial", "rmse_rel", "converged")},
            "box": {"wall_time_s": box["wall_time_s"], "steps": box["steps"],
                    "snapshots": box["snapshots"]},
            "close_loop": {"effects": loop["effect"]["effects"],
                           "c_flow": loop["effect"].get("added", {}).get("c_flow"),
                           "before": {k: loop["before"][k] for k in ("calibration", "held_out")},
                           "after": None if loop["after"] is None else
                           {k: loop["after"][k] for k in ("calibration", "held_out")},
                           "wall_time_s": loop["wall_time_s"]}}


def _effects(diagnosis):
    effects = ", ".join(diagnosis.get("effects") or []) or "–"
    others = diagnosis.get("ambiguous_with") or []
    return effects + (f" ({', '.join(others)})" if others else "")


def box_report(box, validation):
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


def close_loop_report(loop):
    """The close-loop section of report.md: close_loop/close_loop.md one level down."""
    text = loop_report(loop).replace("](close_loop.png)", "](close_loop/close_loop.png)")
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


def report(creep_doc, friction_doc, calibration, dem, data_dir):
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
