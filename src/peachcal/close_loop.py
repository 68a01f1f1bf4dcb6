"""``close-loop``: the box model against measured deformations — find the residual,
trace it to the effect the model lacks, add it, rerun, report the error before and
after (DESIGN.md §3, §4).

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
import math
import shutil
import time as wallclock
from pathlib import Path

import numpy as np
import pandas as pd

from peachcal import __version__
from peachcal.errors import InputError
from peachcal.validate import (
    TOLERANCE_MM,
    _per_fruit_metrics,
    _range_metrics,
    read_measured,
    with_position,
)

__all__ = ["ALPHA_GROWTH", "close_loop", "creep_flow_viscosity", "observable", "trace"]

#: one-sided level of the growth test (few points: 3 durations x 3 PCTs for ranges)
ALPHA_GROWTH = 0.05
#: the least growth over the measured durations that counts [mm]: a quarter of the
#: paper's 0.2 mm tolerance (what a curvature gauge resolves)
MIN_GROWTH_MM = 0.05
#: level of the test that the residual is not zero (its PCT levels and slope)
ALPHA_STRUCTURE = 0.01
#: a probe flow viscosity, as a multiple of the contact's cn, when the creep data
#: show no flow (the fit scales it; the value only sets the size of the probe)
PROBE_CN_FACTOR = 100.0
MODEL_LABELS = {
    "paper_comparison": "KV under load (the paper's comparison)",
    "before": "KV, what remains at the measurement",
    "flow_creep": "+ viscous flow, c_flow from the creep data",
    "after": "+ viscous flow, c_flow fitted on the box",
}


# --------------------------------------------------------------------------- observable
def _retardation_times(run_dir, params):
    """Slowest retardation time [s] per fruit id of a run (fruits.csv; a second KV
    element from params counts as well)."""
    fruits = pd.read_csv(Path(run_dir) / "fruits.csv")
    tau = fruits.cn.to_numpy() / fruits.kn.to_numpy()
    dem = params.get("dem") or {}
    if dem.get("kn2", {}).get("value"):
        tau = np.maximum(tau, dem["cn2"]["value"] / dem["kn2"]["value"])
    return dict(zip(range(1, len(tau) + 1), tau, strict=True))


def observable(run_dir, params, measured_after_s):
    """deformations.csv of a run with ``deformation_mm`` replaced by what the measurement
    sees ``measured_after_s`` after the test (module docstring); the deformation
    under load is kept as ``under_load_mm``."""
    frame = pd.read_csv(Path(run_dir) / "deformations.csv")
    frame["under_load_mm"] = frame.deformation_mm
    if measured_after_s:
        tau = frame.fruit_id.map(_retardation_times(run_dir, params))
        recoverable = (frame.deformation_mm - frame.permanent_mm).clip(lower=0.0)
        frame["deformation_mm"] = (frame.permanent_mm
                                   + recoverable * np.exp(-measured_after_s / tau))
    return frame


# --------------------------------------------------------------------------- residual
def _measured_points(kind, measured):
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
    points = _measured_points(kind, measured)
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
def _specimen_to_contact(params):
    """The calibration's factor from a creep specimen's element to a DEM contact input
    (DEM kn / creep k), or None without both."""
    try:
        return (float(params["dem"]["kn"]["value"])
                / float(params["creep"]["parameters"]["k"]["value"]))
    except (KeyError, TypeError, ZeroDivisionError):
        return None


def creep_flow_viscosity(params):
    """(c_flow [N s/m] as a DEM contact input, note) from the creep specimens in which
    viscous-flow was named, or (None, why not).

    The DEM calibration maps a specimen's elements onto contact inputs by one factor
    (two contacts in series: kn = 2 k, cn = 2 b); the same factor maps b_flow. Several
    flowing specimens combine by their mean flow rate (harmonic mean of b_flow)."""
    creep = params.get("creep") or {}
    factor = _specimen_to_contact(params)
    if factor is None:
        return None, "no creep k and DEM kn to map the creep fit onto the contact"
    # one specimen: the document is the specimen's own entry
    specimens = creep.get("specimens") or [creep]
    n = len(specimens)
    if "b_flow" in (creep.get("parameters") or {}):
        # the population was fitted with the Burgers model
        b_flow = float(creep["parameters"]["b_flow"]["value"])
        source = "the population fit"
    else:
        flows, names = [], []
        for spec in specimens:
            diag = spec.get("diagnosis") or {}
            added = (diag.get("added_parameters") or {}).get("b_flow")
            if "viscous-flow" in (diag.get("effects") or []) and added:
                flows.append(float(added["value"]))
                names.append(str(spec.get("sample_id")))
        if not flows:
            return None, "no creep specimen shows viscous flow"
        b_flow = len(flows) / sum(1 / f for f in flows)
        source = (f"{', '.join(names)} ({len(flows)} of {n} specimens show flow: every "
                  "fruit of the box is given it)")
    note = f"b_flow = {b_flow:.4g} N s/m from {source}, times {factor:.4g} (DEM kn / creep k)"
    return b_flow * factor, note


def _with_flow(params, c_flow, source):
    variant = copy.deepcopy(params)
    variant.setdefault("dem", {})["c_flow"] = {"value": float(c_flow), "stderr": None,
                                               "unit": "N s/m", "source": source}
    return variant


def _fit_scale(before, probe, kind, measured, durations):
    """Least-squares s in observable ≈ before + s·(probe - before) on the calibration
    durations, with its stderr (n - 1 degrees of freedom)."""
    b = residual_table(kind, measured, before)
    p = residual_table(kind, measured, probe)
    keys = ["duration_s", "pct"] + (["layer", "position"] if kind == "per-fruit" else [])
    m = b.merge(p[[*keys, "predicted_mm"]], on=keys, suffixes=("_before", "_probe"))
    m = m[m.duration_s.isin(durations)]
    delta = (m.predicted_mm_probe - m.predicted_mm_before).to_numpy()
    target = (m.measured_mm - m.predicted_mm_before).to_numpy()
    sxx = float(delta @ delta)
    if sxx <= 0:
        raise InputError("the probe flow changed nothing at the calibration durations")
    s = float(delta @ target) / sxx
    rss = float(np.sum((target - s * delta) ** 2))
    se = math.sqrt(rss / (len(delta) - 1) / sxx) if len(delta) > 1 else None
    return s, se, len(delta)


# --------------------------------------------------------------------------- errors
def _errors(kind, measured, predicted, calibration, held_out):
    """Per PCT and duration: the paper's metrics (validate) plus the error of the mean
    (predicted - measured mean or range midpoint); summaries over the calibration
    and the held-out durations."""
    metrics = (_per_fruit_metrics(predicted, measured) if kind == "per-fruit"
               else _range_metrics(predicted, measured))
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
               before_run=None, progress=None, dt=None):
    """Run the whole loop; write ``out_dir`` (close_loop.json, close_loop.md,
    close_loop.png, params_closed.yaml, runs/) and return the document.

    ``before_run``: a simulate-box run folder of the same params and scene to use as
    the before run (it must have snapshots at the measured durations).
    ``progress(label, sim_time, total)`` is called as each box run advances."""
    from peachcal import export, plotting
    from peachcal.simulate import run_box

    start = wallclock.perf_counter()
    kind, measured = read_measured(measured_path)
    after_s = float(measured.attrs["metadata"].get("measured_after_s", 0.0) or 0.0)
    durations, calibrate_on, held_out = _check_durations(measured, calibrate_on,
                                                         measured_path)
    if not (params.get("dem") or {}).get("kn"):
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
            before_run=before_run, progress=progress, dt=dt, run_box=run_box))
        doc["wall_time_s"] = wallclock.perf_counter() - start
        closed = doc.pop("params_closed")
        export.write_atomic(work / "close_loop.json", _json(doc))
        export.write_atomic(work / "close_loop.md", report(doc))
        export.write_atomic(work / "close_loop.png", plotting.figure_bytes(
            plotting.close_loop_figure(doc), "close_loop.png"))
        export.write_atomic(work / "params_closed.yaml",
                            export.dump_yaml(export.merge_params(None, closed)))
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
    import json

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
    import json

    return json.dumps(doc, indent=1, allow_nan=False, default=float) + "\n"


def _loop(params, kind, measured, measured_path, after_s, config, work, *, seed, durations,
          calibrate_on, held_out, before_run, progress, dt, run_box):
    runs = work / "runs"
    total = config.settle + config.duration

    def run(label, variant):
        report = None if progress is None else (lambda t, _total: progress(label, t, total))
        run_box(variant, config, runs / label, seed=seed, dt=dt, progress=report)
        return runs / label

    # 1. before
    if before_run is None:
        before_dir = run("before", params)
        before_source = "runs/before"
    else:
        before_dir, before_source = before_run, str(before_run)
    tau = float(np.max(list(_retardation_times(before_dir, params).values())))
    before = observable(before_dir, params, after_s)
    under_load = before.assign(deformation_mm=before.under_load_mm)
    # 2. residual and trace
    c_before = float(((params.get("dem") or {}).get("c_flow") or {}).get("value") or 0.0)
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
        "before": {"model": (params.get("dem") or {}).get("model", "kv"), "run": before_source,
                   **_errors(kind, measured, before, calibrate_on, held_out)},
        "paper_comparison": _errors(kind, measured, under_load, calibrate_on, held_out),
        "residual": {k: traced[k] for k in ("growth", "model_growth", "residual_rms_mm",
                                            "points")},
        "effect": {k: traced[k] for k in ("effects", "ambiguous_with", "evidence")},
    }
    doc["effect"]["structured"] = traced.get("structured", False)
    models = {"before": before, "paper_comparison": under_load}
    if traced["effects"] != ["viscous-flow"]:
        doc["after"] = None
        doc["params_closed"] = params
        doc["comparison"] = _comparison(kind, measured, models, calibrate_on)
        return doc
    # 3. add the flow: probe, fit, rerun
    c_creep, creep_note = creep_flow_viscosity(params)
    if c_creep is not None and not math.isclose(c_creep, c_before, rel_tol=0.1):
        c_probe, probe_name = c_creep, "flow_creep"
    else:
        # twice the model's flow, or a size from its dashpot when it has none
        c_probe = c_before / 2 if c_before else \
            PROBE_CN_FACTOR * float(params["dem"]["cn"]["value"])
        probe_name = "flow_probe"
    probe_dir = run(probe_name, _with_flow(params, c_probe, "close-loop probe"))
    probe = observable(probe_dir, params, after_s)
    s, se_s, n_fit = _fit_scale(before, probe, kind, measured, calibrate_on)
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
        doc["comparison"] = _comparison(kind, measured, models, calibrate_on)
        return doc
    c_fit = 1 / rate
    c_se = None if se_s is None else se_s * abs(1 / c_probe - rate0) * c_fit**2
    source = (f"close-loop: fitted on the box measurement {Path(measured_path).name} at "
              f"{', '.join(f'{d:g}' for d in calibrate_on)} s")
    closed = _with_flow(params, c_fit, source)
    closed["dem"]["c_flow"]["stderr"] = c_se
    closed["dem"]["model"] = "burgers" if not params["dem"].get("kn2") else "kv2+flow"
    after_dir = run("after", closed)
    after = observable(after_dir, params, after_s)
    linear = before.deformation_mm + s * (probe.deformation_mm - before.deformation_mm)
    linearity = float(np.max(np.abs(after.deformation_mm - linear)))
    remaining = trace(kind, measured, after, measured_after_s=after_s, retardation_s=tau,
                      model_has_flow=True)
    after_errors = _errors(kind, measured, after, calibrate_on, held_out)
    before_cal = doc["before"]["calibration"]["mean_abs_error_mm"]
    after_cal = after_errors["calibration"]["mean_abs_error_mm"]
    factor = _specimen_to_contact(params)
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
                       **_errors(kind, measured, probe, calibrate_on, held_out)}
    models.update({probe_name: probe, "after": after})
    doc["comparison"] = _comparison(kind, measured, models, calibrate_on)
    doc["params_closed"] = closed
    return doc


def _with_metrics(doc):
    """DESIGN.md §3: ``metrics`` per PCT and duration at the top: the after model's, or
    the before model's when nothing was added."""
    kept = doc["after"] is not None and "added" in doc["effect"]
    doc["metrics"] = (doc["after"] if kept else doc["before"])["metrics"]
    return doc


def _comparison(kind, measured, models, calibrate_on):
    """Rows for the report and the figure: per PCT and duration, the measurement and
    each model's min, mean, max and error of the mean."""
    points = _measured_points(kind, measured)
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
def _fmt(x, spec=".2f"):
    return "–" if x is None else format(x, spec)


def report(doc):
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
