"""``close-loop``: the box model against measured deformations — find the residual,
trace it to the effect the model lacks, add it, rerun, report the error before and
after (docs/close_loop.md).

The observable. A measured file says when it was measured (``# measured_after_s``:
the time from the end of the test to the measurement; the paper: 24 h). What a
contact shows then is what remains after unloading: the flow dashpot's part stays,
the recoverable part decays no slower than the fruit's slowest retardation time τ,

    remaining = permanent + (deformation - permanent) · exp(-t_after / τ),

so a Kelvin–Voigt contact (τ ≈ 35 s) shows nothing 24 h later. Without
``measured_after_s`` the observable is the deformation under load at the end of
the test. The paper compared the KV deformation under load with its 24 h
measurement; that comparison is reported too (``paper_comparison``), beside the
like-for-like one (``before``).

1. before: the box with the model of params.yaml, snapshots at the measured
   durations; residual = measured - predicted per PCT and duration (per fruit when
   the file has per-fruit values, the range midpoints when it has the paper's
   ranges).
2. trace (:func:`trace`): the residual regressed on duration with one level per
   PCT. Box catalogue: ``viscous-flow`` when it grows (one-sided p < 0.05 and by at
   least 0.05 mm over the measured durations) while the model does not;
   a relevant structure that does not grow is ``unexplained``; otherwise
   ``effects: []``. Measured under load, a slow recoverable element would grow the
   same way: ``ambiguous_with: [second-retardation]``.
3. add: a flow dashpot c_flow in series on every fruit's contact (the Burgers
   contact of the DEM; the irrecoverable overlap is tracked per contact). The
   loads in the box are set by the fruits' weight, so the flow is F·t/c_flow and
   the observable is linear in 1/c_flow: one probe run gives the response, a
   one-parameter least-squares fit on the calibration durations gives c_flow and
   its standard error, and the rerun checks the linearity. The probe's c_flow
   comes from the creep specimens in which viscous-flow was diagnosed, when there
   are any (a prediction from the lab data alone, reported as ``flow_creep``).
4. after: the rerun at the fitted c_flow; errors before and after per PCT and
   duration, in sample (calibration durations) and out of sample (the others),
   with the paper's metrics; what the after-residual still shows (``remaining``).
"""

import copy
import json
import math
import shutil
import time as wallclock
from pathlib import Path

import numpy as np
import pandas as pd

from peachcal import __version__
from peachcal.box.flow import creep_flow_viscosity, fit_scale, specimen_to_contact, with_flow
from peachcal.box.measured import read_measured
from peachcal.box.observable import observable, retardation_times
from peachcal.box.run import run_box
from peachcal.box.scores import comparison, errors
from peachcal.box.trace import trace
from peachcal.errors import InputError
from peachcal.files import dump_yaml, write_atomic
from peachcal.paper import TOLERANCE_MM
from peachcal.params import as_params, merge_params

__all__ = ["PROBE_CN_FACTOR", "close_loop"]

#: a probe flow viscosity, as a multiple of the contact's cn, when the creep data
#: show no flow (the fit scales it; the value only sets the size of the probe)
PROBE_CN_FACTOR = 100.0


def _check_durations(measured, calibrate_on, path):
    durations = sorted({float(d) for d in measured.duration_s})
    if calibrate_on is None:
        calibrate_on = durations[:-1] if len(durations) > 1 else durations
    calibrate_on = sorted(float(d) for d in calibrate_on)
    for d in calibrate_on:
        if not any(np.isclose(d, m) for m in durations):
            raise InputError(f"--calibrate-on {d:g} s is not a measured duration "
                             f"({', '.join(f'{m:g}' for m in durations)} s)", file=path,
                             key="duration_s")
    calibrate_on = [m for m in durations if any(np.isclose(m, d) for d in calibrate_on)]
    held_out = [d for d in durations if d not in calibrate_on]
    return durations, calibrate_on, held_out


def close_loop(params, measured_path, config, out_dir, *, seed=0, calibrate_on=None,
               before_run=None, progress=None, dt=None, render=None, render_run=None):
    """Run the whole loop; write ``out_dir`` (close_loop.json, close_loop.md,
    close_loop.png, params_closed.yaml, runs/) and return the document.

    ``before_run``: a simulate-box run folder of the same params and scene to use as
    the before run (it must have snapshots at the measured durations).
    ``progress(label, sim_time, total)`` is called as each box run advances.
    ``render(doc)``: {file name: bytes or text} written beside close_loop.json (the
    report and figure of report.files.close_loop_files); ``render_run``: the figures
    of each box run (run_box's ``render``)."""
    start = wallclock.perf_counter()
    kind, measured = read_measured(measured_path)
    after_s = float(measured.attrs["metadata"].get("measured_after_s", 0.0) or 0.0)
    durations, calibrate_on, held_out = _check_durations(measured, calibrate_on,
                                                         measured_path)
    if as_params(params).dem is None:
        raise InputError("no dem section: run calibrate-dem first", key="dem")
    config = copy.deepcopy(config)
    config.snapshots = durations
    out_dir = Path(out_dir)
    if out_dir.exists() and not out_dir.is_dir():
        raise InputError("--out names a file, expected a folder", file=out_dir)
    if kind == "per-fruit":
        _check_positions(measured, config, measured_path)
    if before_run is not None:
        before_run = _check_before_run(Path(before_run), out_dir, durations, config, seed)
    # everything is built beside the output folder and moved in at the end: a failure
    # leaves nothing behind
    work = out_dir.parent / f".{out_dir.name}.close_loop.partial"
    if work.exists():
        shutil.rmtree(work)
    work.mkdir(parents=True)
    try:
        doc = _with_metrics(_loop(
            params, kind, measured, measured_path, after_s, config, work, seed=seed,
            durations=durations, calibrate_on=calibrate_on, held_out=held_out,
            before_run=before_run, progress=progress, dt=dt, render_run=render_run))
        doc["wall_time_s"] = wallclock.perf_counter() - start
        closed = doc.pop("params_closed")
        write_atomic(work / "close_loop.json", _json(doc))
        write_atomic(work / "params_closed.yaml", dump_yaml(merge_params(None, closed)))
        for name, data in (render(doc) if render is not None else {}).items():
            write_atomic(work / name, data)
    except BaseException:
        shutil.rmtree(work, ignore_errors=True)
        raise
    out_dir.mkdir(parents=True, exist_ok=True)
    for item in work.iterdir():
        target = out_dir / item.name
        if target.is_dir():
            shutil.rmtree(target)
        item.replace(target)
    work.rmdir()
    return doc


def _check_positions(measured, config, path):
    """Every per-fruit row must be a fruit and contact point of the scene: PCT1 and
    PCT2 on the bottom layer (PCT2 only below another layer), PCT3 above it."""
    cells = config.columns * config.rows
    for row in measured.itertuples(index=False):
        layer, position = int(row.layer), int(row.position)
        fits = (1 <= position <= cells and float(row.layer) == layer
                and float(row.position) == position
                and {"PCT1": layer == 1, "PCT2": layer == 1 and config.layers > 1,
                     "PCT3": 2 <= layer <= config.layers}[row.pct])
        if not fits:
            raise InputError(
                f"{row.pct} at layer {row.layer:g}, position {row.position:g} is not a contact "
                f"point of the scene ({config.layers} layers of {config.columns} x "
                f"{config.rows}; PCT1, PCT2 on layer 1, PCT3 above)", file=path, key="position")


def _check_before_run(before_run, out_dir, durations, config, seed):
    """A reusable before run: outside --out, complete, with the measured snapshots and
    the scene and seed of this loop."""
    if before_run.resolve().is_relative_to(out_dir.resolve()):
        raise InputError("the before run lies inside --out, which close-loop replaces",
                         file=before_run)
    for name in ("deformations.csv", "fruits.csv", "summary.json"):
        if not (before_run / name).is_file():
            raise InputError(f"no {name}: not a finished simulate-box run folder",
                             file=before_run)
    frame = pd.read_csv(before_run / "deformations.csv")
    missing = [d for d in durations if not np.isclose(frame.snapshot_s, d).any()]
    if missing:
        raise InputError(f"the before run has no snapshot at {missing[0]:g} s",
                         file=before_run / "deformations.csv", key="snapshot_s")
    summary = json.loads((before_run / "summary.json").read_text())
    expected = {"seed": seed, "settle_s": config.settle,
                "fruit.material": config.material, "fruit.diameters": config.diameters,
                "fruit.n": config.columns * config.rows * config.layers}
    for key, value in expected.items():
        node = summary
        for part in key.split("."):
            node = (node or {}).get(part)
        if node != value:
            raise InputError(f"the before run has {key} = {node!r}, this loop {value!r}: "
                             "rerun without --before-run", file=before_run / "summary.json",
                             key=key)
    return before_run


def _json(doc):
    return json.dumps(doc, indent=1, allow_nan=False, default=float) + "\n"


def _loop(params, kind, measured, measured_path, after_s, config, work, *, seed, durations,
          calibrate_on, held_out, before_run, progress, dt, render_run):
    runs = work / "runs"
    total = config.settle + config.duration

    def run(label, variant):
        report = None if progress is None else (lambda t, _total: progress(label, t, total))
        run_box(variant, config, runs / label, seed=seed, dt=dt, progress=report,
                render=render_run)
        return runs / label

    # 1. before
    if before_run is None:
        before_dir = run("before", params)
        before_source = "runs/before"
    else:
        before_dir, before_source = before_run, str(before_run)
    tau = float(np.max(list(retardation_times(before_dir, params).values())))
    before = observable(before_dir, params, after_s)
    under_load = before.assign(deformation_mm=before.under_load_mm)
    # 2. residual and trace
    dem = as_params(params).dem
    c_before = dem.value("c_flow")
    traced = trace(kind, measured, before, measured_after_s=after_s, retardation_s=tau,
                   model_has_flow=c_before > 0)
    doc = {
        "kind": kind, "measured": str(measured_path),
        "observable": (f"what remains {after_s:g} s after the test (permanent + recoverable "
                       f"x exp(-t/τ), τ ≤ {tau:.3g} s)" if after_s else
                       "the deformation under load at the end of the test"),
        "measured_after_s": after_s, "durations_s": durations,
        "calibrate_on_s": calibrate_on, "held_out_s": held_out, "seed": seed,
        "tolerance_mm": TOLERANCE_MM, "peachcal_version": __version__,
        "scene": {"name": config.name, "material": config.material,
                  "diameters": config.diameters, "settle_s": config.settle},
        "before": {"model": dem.model, "run": before_source,
                   **errors(kind, measured, before, calibrate_on, held_out)},
        "paper_comparison": errors(kind, measured, under_load, calibrate_on, held_out),
        "residual": {k: traced[k] for k in ("growth", "model_growth", "residual_rms_mm",
                                            "points")},
        "effect": {k: traced[k] for k in ("effects", "ambiguous_with", "evidence")},
    }
    doc["effect"]["structured"] = traced.get("structured", False)
    models = {"before": before, "paper_comparison": under_load}
    if traced["effects"] != ["viscous-flow"]:
        doc["after"] = None
        doc["params_closed"] = params
        doc["comparison"] = comparison(kind, measured, models, calibrate_on)
        return doc
    # 3. add the flow: probe, fit, rerun
    c_creep, creep_note = creep_flow_viscosity(params)
    if c_creep is not None and not math.isclose(c_creep, c_before, rel_tol=0.1):
        c_probe, probe_name = c_creep, "flow_creep"
    else:
        # twice the model's flow, or a size from its dashpot when it has none
        c_probe = c_before / 2 if c_before else \
            PROBE_CN_FACTOR * dem.cn.value
        probe_name = "flow_probe"
    probe_dir = run(probe_name, with_flow(params, c_probe, "close-loop probe"))
    probe = observable(probe_dir, params, after_s)
    s, se_s, n_fit = fit_scale(before, probe, kind, measured, calibrate_on)
    # the observable is linear in the flow rate 1/c_flow: 1/c = 1/c0 + s (1/c_probe - 1/c0)
    rate0 = 1 / c_before if c_before else 0.0
    rate = rate0 + s * (1 / c_probe - rate0)
    if not rate > 0:
        doc["effect"].update(effects=["unexplained"], ambiguous_with=[])
        doc["effect"]["evidence"].append(
            f"the best flow on the calibration durations is none (scale {s:.3g}): "
            "adding viscous-flow does not reduce the error")
        doc["after"] = None
        doc["params_closed"] = params
        models[probe_name] = probe
        doc["comparison"] = comparison(kind, measured, models, calibrate_on)
        return doc
    c_fit = 1 / rate
    c_se = None if se_s is None else se_s * abs(1 / c_probe - rate0) * c_fit**2
    source = (f"close-loop: fitted on the box measurement {Path(measured_path).name} at "
              f"{', '.join(f'{d:g}' for d in calibrate_on)} s")
    closed = with_flow(params, c_fit, source)
    closed["dem"]["c_flow"]["stderr"] = c_se
    closed["dem"]["model"] = "burgers" if not dem.value("kn2") else "kv2+flow"
    after_dir = run("after", closed)
    after = observable(after_dir, params, after_s)
    linear = before.deformation_mm + s * (probe.deformation_mm - before.deformation_mm)
    linearity = float(np.max(np.abs(after.deformation_mm - linear)))
    remaining = trace(kind, measured, after, measured_after_s=after_s, retardation_s=tau,
                      model_has_flow=True)
    after_errors = errors(kind, measured, after, calibrate_on, held_out)
    before_cal = doc["before"]["calibration"]["mean_abs_error_mm"]
    after_cal = after_errors["calibration"]["mean_abs_error_mm"]
    factor = specimen_to_contact(params)
    doc["effect"]["added"] = {"c_flow": {
        "value": c_fit, "stderr": c_se, "unit": "N s/m",
        "meaning": ("series flow dashpot on every fruit contact: irrecoverable overlap "
                    "F·t/c_flow, tracked per contact"),
        "fitted_on": {"durations_s": calibrate_on, "points": n_fit},
        "specimen_b_flow_equivalent": (None if factor is None else
                                       {"value": c_fit / factor,
                                        "stderr": None if c_se is None else c_se / factor,
                                        "unit": "N s/m"}),
        "before_c_flow": c_before or None,
        "from_creep": (None if c_creep is None else {"value": c_creep, "unit": "N s/m"}),
        "creep_note": creep_note}}
    doc["effect"]["improves_calibration_error"] = bool(after_cal < before_cal)
    if not after_cal < before_cal:
        # the minimum-improvement rule: the flow is tried, reported, and not kept
        doc["effect"].update(effects=["unexplained"], ambiguous_with=[])
        doc["effect"]["rejected"] = doc["effect"].pop("added")
        doc["effect"]["evidence"].append("adding viscous-flow does not reduce the error on "
                                         "the calibration durations: not kept")
        closed = params
    doc["after"] = {"model": closed["dem"]["model"], "run": "runs/after",
                    "linearity_max_dev_mm": linearity, **after_errors,
                    "remaining": {k: remaining[k] for k in ("effects", "evidence",
                                                            "residual_rms_mm", "growth")}}
    doc[probe_name] = {"c_flow": c_probe, "run": f"runs/{probe_name}",
                       **errors(kind, measured, probe, calibrate_on, held_out)}
    models.update({probe_name: probe, "after": after})
    doc["comparison"] = comparison(kind, measured, models, calibrate_on)
    doc["params_closed"] = closed
    return doc


def _with_metrics(doc):
    """The result contract (docs/formats.md): ``metrics`` per PCT and duration at the
    top: the after model's, or the before model's when nothing was added."""
    kept = doc["after"] is not None and "added" in doc["effect"]
    doc["metrics"] = (doc["after"] if kept else doc["before"])["metrics"]
    return doc
