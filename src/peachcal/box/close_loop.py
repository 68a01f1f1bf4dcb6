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

Ensembles (``replicates`` N). The before, probe and after runs are
then ensembles of N boxes (box.ensemble.run_ensemble, on Dask), each replicate drawing
its fruits' materials from the creep population (``vary: population``) from the same
seed in every stage: replicate r's before, probe and after boxes hold the same fruits
and differ only in c_flow. The model's prediction is the ensemble's (per fruit
position, the mean over the replicates; for range files, every fruit of every
replicate, as validate scores an ensemble); errors, trace and fit read it. c_flow's
uncertainty then has two parts (box.flow.flow_uncertainty):

- the fit: value and standard error of the fit above to the ensemble's mean
  response, the standard error from that fit's residual (noise and misfit);
- fruit to fruit: the same fit on each replicate alone, against the same
  measurement. The measured box is one draw of the population, as each replicate
  is, and its fruits' own materials are unknown: the spread of the replicates'
  c_flow (sd and 90 % interval) is what that does to c_flow. The replicates share
  the measurement, so the spread holds no measurement noise; it does not shrink with
  N (it is not divided by sqrt(N)).

They are combined in quadrature (independent sources: the measurement's noise, and
which fruits were measured), in the flow rate 1/c_flow in which the observable is
linear, and mapped to c_flow; the combined standard error is the one
params_closed.yaml carries. For per-fruit files the fit's residual holds some of the
measured fruits' scatter too, so the combination leans conservative. The held-out
check (``held_out_check``): at every held-out duration, the measured values (or
ranges) against the after ensemble's 90 % band (coverage, interval score, CRPS:
validate's ensemble scores), beside the before ensemble's.
"""

import contextlib
import copy
import json
import math
import shutil
import time as wallclock
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from peachcal import __version__
from peachcal.box.ensemble import dask_client, local_workers, run_ensemble
from peachcal.box.flow import (
    creep_flow_viscosity,
    fit_scale,
    flow_rate,
    flow_uncertainty,
    specimen_to_contact,
    with_flow,
)
from peachcal.box.measured import read_measured
from peachcal.box.observable import observable, observed_replicates, retardation_times
from peachcal.box.result import read_deformations, write_run
from peachcal.box.run import simulate
from peachcal.box.scores import band_check, comparison, ensemble_bands, errors
from peachcal.box.trace import trace
from peachcal.errors import InputError, SimulationError
from peachcal.files import dump_json, dump_yaml, write_atomic
from peachcal.paper import TOLERANCE_MM
from peachcal.params import as_params, merge_params

__all__ = ["ENSEMBLE_VARY", "PROBE_CN_FACTOR", "close_loop"]

#: a probe flow viscosity, as a multiple of the contact's cn, when the creep data
#: show no flow (the fit scales it; the value only sets the size of the probe)
PROBE_CN_FACTOR = 100.0
#: what each replicate of an ensemble close-loop draws (box.ensemble.VARY): the
#: fruits' materials from the creep population
ENSEMBLE_VARY = ("population",)
#: a fruit contact's row in deformations.csv
_SLOT = ["snapshot_s", "fruit_id", "layer", "row", "col", "pct"]


@dataclass(frozen=True, slots=True)
class _Seen:
    """One model's prediction as the measurement sees it: ``central``, the frame that
    the errors, the trace and the fit read; ``members``, every replicate's with
    ``replicate`` (None for one box run); ``tau``, the slowest retardation time [s]
    (None: not needed, nothing measured after the test); ``source``, where it ran."""

    central: pd.DataFrame
    members: pd.DataFrame | None
    tau: float | None
    source: str


def _check_durations(measured, calibrate_on, path):
    durations = sorted({float(d) for d in measured.duration_s})
    if calibrate_on is None:
        calibrate_on = durations[:-1] if len(durations) > 1 else durations
    calibrate_on = sorted(float(d) for d in calibrate_on)
    for d in calibrate_on:
        if not any(np.isclose(d, m) for m in durations):
            raise InputError(f"`calibrate_on` {d:g} s is not a measured duration "
                             f"({', '.join(f'{m:g}' for m in durations)} s)", file=path,
                             key="duration_s")
    calibrate_on = [m for m in durations if any(np.isclose(m, d) for d in calibrate_on)]
    held_out = [d for d in durations if d not in calibrate_on]
    return durations, calibrate_on, held_out


def close_loop(params, measured_path, config, out_dir, *, seed=0, calibrate_on=None,
               before_run=None, progress=None, dt=None, render=None, render_run=None,
               replicates=None, workers=None, scheduler=None, client=None,
               render_ensemble=None):
    """Run the whole loop; write ``out_dir`` (close_loop.json, close_loop.md,
    close_loop.png, params_closed.yaml, runs/) and return the document.

    ``before_run``: a simulate-box run folder of the same params and scene to use as
    the before run (it must have snapshots at the measured durations).
    ``progress(label, sim_time, total)`` is called as each box run advances.
    ``render(doc)``: {file name: bytes or text} written beside close_loop.json (the
    report and figure of report.files.close_loop_files); ``render_run``: the figures
    of each box run (run_box's ``render``).

    ``replicates`` (2 or more): every run is an ensemble of that many boxes (module
    docstring), ``seed`` its root seed; on the Dask ``client`` as it is, else one to
    ``scheduler`` or a LocalCluster of ``workers`` processes made for the loop.
    ``progress(label, done, total)`` then counts replicates; ``render_ensemble``: the
    figures of each ensemble folder (run_ensemble's ``render``).

    Parameters
    ----------
    params : dict
        The params document (its ``dem`` section, from calibrate-dem; the creep
        section for the flow seen in the lab and, with ``replicates``, its population
        of 3 or more specimens).
    measured_path : path
        The measured box file (box.measured): per fruit or the paper's ranges,
        deformations in mm, durations [s], an optional ``# measured_after_s:`` [s].
    config : BoxConfig
        The scene (box.scene); its snapshots are replaced by the measured durations
        [s] (on a copy).
    out_dir : path
        The output folder; built beside it and moved in at the end, so a failure
        leaves nothing behind.
    seed : int
        The box runs' seed (with ``replicates``, the ensembles' root seed).
    calibrate_on : list of float, optional
        The measured durations [s] c_flow is fitted on (default: all but the longest;
        the only one when there is one); the others are held out.
    before_run : path, optional
        A finished simulate-box run folder used as the before run (not with
        ``replicates``).
    progress : callable, optional
        ``progress(label, sim_time, total)`` [s] per box run; with ``replicates``,
        ``progress(label, done, total)`` in replicates.
    dt : float, optional
        The box runs' step [s] (default: the scene's run.dt_s, else automatic).
    render, render_run, render_ensemble : callable, optional
        The figures and reports of the loop, of each box run and of each ensemble
        folder, as above.
    replicates : int, optional
        Run every stage as an ensemble of that many boxes (2 or more).
    workers : int, optional
        The processes of the LocalCluster made for the ensembles (with
        ``replicates``).
    scheduler : str, optional
        The address of a Dask scheduler to run the ensembles on (with ``replicates``).
    client : dask.distributed.Client, optional
        A Dask client to run the ensembles on, used as it is.

    Returns
    -------
    dict
        The close_loop.json document: the observable, durations [s], the errors before
        and after per PCT and duration (``_mm`` [mm]), the paper's comparison, the
        residual and its trace, the effect found and, when flow was added, c_flow
        [N s/m] with its standard error, the probe run, the linearity [mm], ``metrics``
        and, with ``replicates``, the ensemble's bands and held-out check; the wall time
        [s].

    Raises
    ------
    InputError
        The measured file, ``calibrate_on``, ``before_run``, the ensemble's options or
        ``out_dir`` are bad, a measured position is no contact point of the scene, or
        params has no dem section.
    SimulationError
        A box run fails, or fewer than 2 replicates of an ensemble complete.
    """
    start = wallclock.perf_counter()
    kind, measured = read_measured(measured_path)
    after_s = float(measured.attrs["metadata"].get("measured_after_s", 0.0) or 0.0)
    durations, calibrate_on, held_out = _check_durations(measured, calibrate_on,
                                                         measured_path)
    if as_params(params).dem is None:
        raise InputError("no dem section: run calibrate-dem first", key="dem")
    if replicates is not None:
        _check_ensemble(replicates, params, before_run)
        if client is None:
            workers = local_workers(workers, scheduler)
    for name, value in (("workers", workers), ("scheduler", scheduler)):
        if replicates is None and value is not None:
            raise InputError(f"`{name}` runs the replicates of `replicates`: give "
                             "`replicates` N too", argument=name)
    config = copy.deepcopy(config)
    config.snapshots = durations
    if replicates is not None:
        config.material = "per-fruit"  # what each replicate draws (ENSEMBLE_VARY)
    out_dir = Path(out_dir)
    if out_dir.exists() and not out_dir.is_dir():
        raise InputError("names a file, expected a folder", file=out_dir)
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
        with _dask(replicates, client, workers, scheduler) as loop_client:
            ensemble = None if replicates is None else {
                "replicates": replicates, "client": loop_client, "workers": workers,
                "scheduler": scheduler, "render": render_ensemble}
            doc, seen, failed = _loop(
                params, kind, measured, measured_path, after_s, config, work, seed=seed,
                durations=durations, calibrate_on=calibrate_on, held_out=held_out,
                before_run=before_run, progress=progress, dt=dt, render_run=render_run,
                ensemble=ensemble)
            doc = _with_ensemble(_with_metrics(doc), seen, failed, kind, measured, ensemble)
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


def _check_ensemble(replicates, params, before_run):
    """The ensemble's options, before any run: 2 or more replicates (a spread needs two),
    no single before run, a creep population to draw from."""
    if (isinstance(replicates, bool) or not isinstance(replicates, int | np.integer)
            or replicates < 2):
        raise InputError(f"`replicates` must be 2 or more (the spread of c_flow over the "
                         f"replicates needs two), got {replicates!r}", argument="replicates")
    if before_run is not None:
        raise InputError("`before_run` is one box run, and `replicates` runs the before "
                         "model as an ensemble: give one of the two", argument="before_run")
    creep = as_params(params).creep
    population = creep.population if creep is not None else None
    if population is None or population.n_specimens < 3:
        raise InputError("`replicates` draws each fruit's material from the creep "
                         "population, which needs 3 or more specimens (fit-creep with "
                         "several files)", key="creep.population")


@contextlib.contextmanager
def _dask(replicates, client, workers, scheduler):
    """One Dask client for the loop's three ensembles (None without replicates):
    ``client`` as it is; else box.ensemble.dask_client's, closed at the end."""
    if replicates is None or client is not None:
        yield client
        return
    with dask_client(workers, scheduler) as own:
        yield own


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
    """A reusable before run: outside ``out_dir``, complete, with the measured snapshots and
    the scene and seed of this loop."""
    if before_run.resolve().is_relative_to(out_dir.resolve()):
        raise InputError("the before run lies inside `out_dir`, which close-loop replaces",
                         file=before_run)
    for name in ("deformations.csv", "fruits.csv", "summary.json"):
        if not (before_run / name).is_file():
            raise InputError(f"no {name}: not a finished simulate-box run folder",
                             file=before_run)
    frame = read_deformations(before_run)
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
                             "rerun without `before_run`", file=before_run / "summary.json",
                             key=key)
    return before_run


def _json(doc):
    return dump_json(doc, indent=1, default=float)


def _central(kind, members):
    """An ensemble's prediction: per fruit position, the mean over the replicates (the
    fit is linear in it); for range files every fruit of every replicate."""
    if kind == "ranges":
        return members
    columns = [c for c in ("deformation_mm", "permanent_mm", "under_load_mm") if c in members]
    return members.groupby(_SLOT, as_index=False)[columns].mean()


def _loop(params, kind, measured, measured_path, after_s, config, work, *, seed, durations,
          calibrate_on, held_out, before_run, progress, dt, render_run, ensemble):
    runs = work / "runs"
    total = config.settle + config.duration
    seen, failed = {}, {}

    def run(label, variant):
        folder = runs / label
        if ensemble is None:
            report = None if progress is None else (lambda t, _total: progress(label, t, total))
            result = simulate(variant, config, seed=seed, dt=dt, folder=folder,
                              progress=report)
            write_run(result, folder, render=render_run)
            tau = float(np.max(list(retardation_times(result, params).values())))
            seen[label] = _Seen(observable(result, params, after_s), None, tau,
                                f"runs/{label}")
            return seen[label]
        n = ensemble["replicates"]
        report = None if progress is None else (lambda done, _n: progress(label, done, n))
        arrived = []
        result = run_ensemble(variant, config, folder, replicates=n, seed=seed,
                              vary=ENSEMBLE_VARY, client=ensemble["client"],
                              workers=ensemble["workers"], scheduler=ensemble["scheduler"],
                              dt=dt, progress=report, render=ensemble["render"],
                              keep=lambda r: arrived.append((r.index, r.result)))
        if result["failed"]:
            failed[label] = result["failed"]
        if result["completed"] < 2:
            why = "; ".join(f"replicate {f['replicate']}: {f['error']}"
                            for f in result["failed"][:1]) or "none ran"
            raise SimulationError(f"{label}: {result['completed']} of {n} replicates "
                                  f"completed ({why}); a spread needs 2")
        members, tau = observed_replicates(arrived, params, after_s)
        seen[label] = _Seen(_central(kind, members), members, tau, f"runs/{label}")
        return seen[label]

    # 1. before
    if before_run is None:
        before = run("before", params)
    else:
        tau = float(np.max(list(retardation_times(before_run, params).values())))
        before = _Seen(observable(before_run, params, after_s), None, tau, str(before_run))
    tau = before.tau
    under_load = before.central.assign(deformation_mm=before.central.under_load_mm)
    # 2. residual and trace
    dem = as_params(params).dem
    c_before = dem.value("c_flow")
    traced = trace(kind, measured, before.central, measured_after_s=after_s,
                   retardation_s=tau, model_has_flow=c_before > 0)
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
        "before": {"model": dem.model, "run": before.source,
                   **errors(kind, measured, before.central, calibrate_on, held_out)},
        "paper_comparison": errors(kind, measured, under_load, calibrate_on, held_out),
        "residual": {k: traced[k] for k in ("growth", "model_growth", "residual_rms_mm",
                                            "points")},
        "effect": {k: traced[k] for k in ("effects", "ambiguous_with", "evidence")},
    }
    doc["effect"]["structured"] = traced.get("structured", False)
    models = {"before": before.central, "paper_comparison": under_load}
    if traced["effects"] != ["viscous-flow"]:
        doc["after"] = None
        doc["params_closed"] = params
        doc["comparison"] = comparison(kind, measured, models, calibrate_on)
        return doc, seen, failed
    # 3. add the flow: probe, fit, rerun
    c_creep, creep_note = creep_flow_viscosity(params)
    if c_creep is not None and not math.isclose(c_creep, c_before, rel_tol=0.1):
        c_probe, probe_name = c_creep, "flow_creep"
    else:
        # twice the model's flow, or a size from its dashpot when it has none
        c_probe = c_before / 2 if c_before else \
            PROBE_CN_FACTOR * dem.cn.value
        probe_name = "flow_probe"
    probe = run(probe_name, with_flow(params, c_probe, "close-loop probe"))
    s, se_s, n_fit = fit_scale(before.central, probe.central, kind, measured, calibrate_on)
    # the observable is linear in the flow rate 1/c_flow: 1/c = 1/c0 + s (1/c_probe - 1/c0)
    rate0 = 1 / c_before if c_before else 0.0
    rate = flow_rate(s, c_probe, c_before)
    if not rate > 0:
        doc["effect"].update(effects=["unexplained"], ambiguous_with=[])
        doc["effect"]["evidence"].append(
            f"the best flow on the calibration durations is none (scale {s:.3g}): "
            "adding viscous-flow does not reduce the error")
        doc["after"] = None
        doc["params_closed"] = params
        models[probe_name] = probe.central
        doc["comparison"] = comparison(kind, measured, models, calibrate_on)
        return doc, seen, failed
    c_fit = 1 / rate
    c_se = None if se_s is None else se_s * abs(1 / c_probe - rate0) * c_fit**2
    uncertainty = None
    if before.members is not None:
        uncertainty = flow_uncertainty(c_fit, c_se, _replicate_rates(
            before, probe, kind, measured, calibrate_on, c_probe, c_before))
    c_stderr = c_se if uncertainty is None else uncertainty["combined_stderr"]
    source = (f"close-loop: fitted on the box measurement {Path(measured_path).name} at "
              f"{', '.join(f'{d:g}' for d in calibrate_on)} s")
    closed = with_flow(params, c_fit, source)
    closed["dem"]["c_flow"]["stderr"] = c_stderr
    closed["dem"]["model"] = "burgers" if not dem.value("kn2") else "kv2-flow"
    after = run("after", closed)
    linearity = _linearity(before, probe, after, s)
    remaining = trace(kind, measured, after.central, measured_after_s=after_s,
                      retardation_s=tau, model_has_flow=True)
    after_errors = errors(kind, measured, after.central, calibrate_on, held_out)
    before_cal = doc["before"]["calibration"]["mean_abs_error_mm"]
    after_cal = after_errors["calibration"]["mean_abs_error_mm"]
    factor = specimen_to_contact(params)
    doc["effect"]["added"] = {"c_flow": {
        "value": c_fit, "stderr": c_stderr, "unit": "N s/m",
        "meaning": ("series flow dashpot on every fruit contact: irrecoverable overlap "
                    "F·t/c_flow, tracked per contact"),
        "fitted_on": {"durations_s": calibrate_on, "points": n_fit},
        "specimen_b_flow_equivalent": (None if factor is None else
                                       {"value": c_fit / factor,
                                        "stderr": None if c_stderr is None else
                                        c_stderr / factor,
                                        "unit": "N s/m"}),
        "before_c_flow": c_before or None,
        "from_creep": (None if c_creep is None else {"value": c_creep, "unit": "N s/m"}),
        "creep_note": creep_note}}
    if uncertainty is not None:
        doc["effect"]["added"]["c_flow"]["uncertainty"] = uncertainty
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
                       **errors(kind, measured, probe.central, calibrate_on, held_out)}
    models.update({probe_name: probe.central, "after": after.central})
    doc["comparison"] = comparison(kind, measured, models, calibrate_on)
    doc["params_closed"] = closed
    return doc, seen, failed


def _replicate_rates(before, probe, kind, measured, calibrate_on, c_probe, c_before):
    """The flow rate 1/c_flow that each replicate's own fit gives: its probe response
    against the measurement, on the replicates that completed in both ensembles."""
    rates = []
    for r in sorted(set(before.members.replicate) & set(probe.members.replicate)):
        s, _, _ = fit_scale(before.members[before.members.replicate == r],
                            probe.members[probe.members.replicate == r], kind, measured,
                            calibrate_on)
        rates.append(flow_rate(s, c_probe, c_before))
    return rates


def _linearity(before, probe, after, s):
    """The largest deviation [mm] of the rerun from the linear prediction of the probe
    at scale ``s``; for ensembles, replicate by replicate."""
    if before.members is None:
        linear = before.central.deformation_mm + s * (probe.central.deformation_mm
                                                      - before.central.deformation_mm)
        return float(np.max(np.abs(after.central.deformation_mm - linear)))
    keys = ["replicate", "snapshot_s", "fruit_id", "pct"]
    m = before.members[[*keys, "deformation_mm"]]
    for name, other in (("probe", probe), ("after", after)):
        m = m.merge(other.members[[*keys, "deformation_mm"]], on=keys,
                    suffixes=("", f"_{name}"))
    linear = m.deformation_mm + s * (m.deformation_mm_probe - m.deformation_mm)
    return float(np.max(np.abs(m.deformation_mm_after - linear)))


def _with_ensemble(doc, seen, failed, kind, measured, ensemble):
    """The ensemble's part of the document: its inputs, each model's 90 % bands, and the
    held-out check of the kept model's (and the before model's) band."""
    if ensemble is None:
        return doc
    kept = "after" if doc["after"] is not None and "added" in doc["effect"] else "before"
    doc["ensemble"] = {
        "replicates": ensemble["replicates"], "vary": list(ENSEMBLE_VARY),
        "seed": doc["seed"],
        "workers": ensemble["workers"] if ensemble["scheduler"] is None else None,
        "scheduler": ensemble["scheduler"],
        "prediction": ("every fruit of every replicate" if kind == "ranges" else
                       "per fruit position, the mean over the replicates"),
        "completed": {name: int(s.members.replicate.nunique()) for name, s in seen.items()},
        "failed": failed,
        "bands": {name: ensemble_bands(s.members) for name, s in seen.items()}}
    held_out = doc["held_out_s"]
    doc["held_out_check"] = None if not held_out else {
        "kept": kept, "durations_s": held_out,
        **{name: (band_check(kind, measured, seen[name].members, held_out)
                  if name in seen and (name == "before" or doc["after"] is not None)
                  else None) for name in ("before", "after")}}
    return doc


def _with_metrics(doc):
    """The result contract (docs/formats.md): ``metrics`` per PCT and duration at the
    top: the after model's, or the before model's when nothing was added."""
    kept = doc["after"] is not None and "added" in doc["effect"]
    doc["metrics"] = (doc["after"] if kept else doc["before"])["metrics"]
    return doc
