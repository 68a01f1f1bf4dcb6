"""``sensitivity``: global (Sobol) indices of each contact point's deformation to the
contact and scene inputs, run through the ensemble's Dask machinery.

The inputs (:data:`INPUTS`) and their ranges: each varies uniformly over
[1 - s, 1 + s] times its value in the params and the scene (``s`` =
:data:`RELATIVE_RANGE` unless ``ranges`` says otherwise): the contact stiffness kn and
damping cn, the flow viscosity c_flow (only when the params have a flow dashpot), the
fruit density, the mean diameter, the fruit friction coefficient mu, and the
excitation: a sine's amplitude and frequency, a random vibration's (psd) Grms (the
profile's shape kept, the same realization of the signal scaled), nothing of a
recorded trace. A relative range treats every input alike; a lab that knows an input
better narrows its range (``ranges``).

Sampling and indices are SALib's: Saltelli's extension of Sobol' sequences
(``SALib.sample.sobol.sample``, first and total order: N (D + 2) box runs for D
inputs) and ``SALib.analyze.sobol.analyze`` with bootstrap confidence intervals (95 %).
The output of a run is the mean deformation over the fruits of each PCT at the last
snapshot [mm]. Each run is a pure function of its input values (the scene itself is
not random: one material, fixed diameters, and a random vibration's one realization,
of the run's seed 0 or the scene's excitation seed, scaled to each Grms), so the
indices are those of the inputs alone. A packed box that bounces on a truck makes its
deformation at one instant a chaotic function of them, and its indices carry that
scatter: at N = 8, 60 s of settling and a 30 s run, the largest total index's 95 %
interval was +-0.9 to 1.2 on the shipped truck scene against +-0.42 on the paper's
sine table (the demo's params); such a scene needs a larger N.
"""

import json
import time as wallclock
from dataclasses import replace
from pathlib import Path

import numpy as np

from peachcal import __version__
from peachcal.box.build import PCTS
from peachcal.box.ensemble import run_on_dask
from peachcal.box.excitation import EXCITATIONS, excitation_of
from peachcal.box.result import as_written
from peachcal.box.run import check_box_step, simulate
from peachcal.errors import InputError
from peachcal.files import REASON_SUFFIX, dump_json, finite_or_null, write_atomic
from peachcal.params import as_params, validate_params

__all__ = ["INPUTS", "RELATIVE_RANGE", "run_sample", "run_sensitivity", "sensitivity_problem"]

#: input -> (where it lives, meaning); the excitations' inputs are their kinds'
#: (box.excitation), a scene's own kind's only acting
INPUTS = {"kn": ("dem", "contact stiffness [N/m]"),
          "cn": ("dem", "contact damping [N s/m]"),
          "c_flow": ("dem", "flow viscosity of the contact [N s/m]"),
          "density": ("dem", "fruit density [kg/m^3]"),
          "diameter": ("scene", "mean fruit diameter [m]"),
          "mu": ("dem", "fruit friction coefficient"),
          **{name: ("scene", meaning) for kind in EXCITATIONS.values()
             for name, (_, meaning) in kind.inputs.items()}}
#: the excitation inputs, by the scene's excitation kind
EXCITATION_INPUTS = {kind: tuple(record.inputs) for kind, record in EXCITATIONS.items()}
#: half-width of each input's range, relative to its value
RELATIVE_RANGE = 0.2


def _nominal(params, config):
    p = as_params(params)
    dem = p.dem
    if dem is None:
        raise InputError("no dem section: run calibrate-dem first", key="dem")
    values = {"kn": dem.value("kn"), "cn": dem.value("cn"), "c_flow": dem.value("c_flow"),
              "density": p.density, "diameter": config.diameter_mean, "mu": dem.value("mu")}
    # a scene's other excitation kinds keep their defaults, which move nothing
    values.update({name: None for names in EXCITATION_INPUTS.values() for name in names})
    values.update(excitation_of(config).nominal(config))
    return values


def sensitivity_problem(params, config, ranges=None):
    """SALib's problem: the inputs with a nonzero value that the scene uses, each over
    [1 - s, 1 + s] times its value (``ranges``: {input: s} to change s).

    Parameters
    ----------
    params : dict or Params
        The params document (its ``dem`` section and the fruit density).
    config : BoxConfig
        The scene (its mean diameter [m] and excitation).
    ranges : dict, optional
        {input of :data:`INPUTS`: relative half-width s, 0 < s < 1}; the others
        :data:`RELATIVE_RANGE`.

    Returns
    -------
    problem : dict
        SALib's ``num_vars``, ``names`` and ``bounds`` (in each input's SI unit: kn
        [N/m], cn and c_flow [N s/m], density [kg/m^3], diameter [m], mu [1], the
        excitation's).
    nominal : dict
        Every input's nominal value (SI), None where the scene's kind has none.

    Raises
    ------
    InputError
        params has no dem section, an input of ``ranges`` is unknown or does not act
        here, or its range is not between 0 and 1.
    """
    ranges = dict(ranges or {})
    unknown = [name for name in ranges if name not in INPUTS]
    if unknown:
        raise InputError(f"unknown sensitivity input {unknown[0]!r}: choose from "
                         f"{', '.join(INPUTS)}", argument="ranges")
    nominal = _nominal(params, config)
    names = [n for n in INPUTS if nominal[n] is not None and nominal[n] > 0]
    for name in ranges:
        if name not in names:
            excitation = any(name in inputs for inputs in EXCITATION_INPUTS.values())
            why = (f"a {config.excitation} excitation has no {name}" if excitation
                   else f"the params give no {name}")
            raise InputError(f"sensitivity input {name!r} does not act here ({why}); the "
                             f"inputs here: {', '.join(names)}", argument="ranges")
    bounds = []
    for name in names:
        s = ranges.get(name, RELATIVE_RANGE)
        if not 0 < s < 1:
            raise InputError(f"the range of {name} must be between 0 and 1 (relative), got "
                             f"{s}", key=name)
        bounds.append([nominal[name] * (1 - s), nominal[name] * (1 + s)])
    return {"num_vars": len(names), "names": names, "bounds": bounds}, nominal


def _with_inputs(params, config, values):
    """(params document, scene config) with the inputs set to ``values``."""
    doc = json.loads(json.dumps(params))
    dem = doc["dem"]
    for name in ("kn", "cn", "c_flow", "mu"):
        if name in values:
            dem[name]["value"] = float(values[name])
    if "density" in values:
        unit = {"value": float(values["density"]), "stderr": None, "unit": "kg/m^3"}
        dem["density"] = {**(dem.get("density") or unit), "value": float(values["density"])}
    changes = {}
    if "diameter" in values:
        changes["diameter_mean"] = float(values["diameter"])
    for name, (field, _) in excitation_of(config).inputs.items():
        if name in values:
            changes[field] = float(values[name])
    return doc, replace(config, diameters="fixed", material="single", **changes)


def run_sample(params, config, values, dt=None):
    """One box run at the input ``values``: {PCT: mean deformation [mm] at the last
    snapshot}, of the deformations as the run folder would hold them
    (box.result.as_written).

    Parameters
    ----------
    params : dict
        The params document.
    config : BoxConfig
        The scene; run with one material and fixed diameters, seed 0.
    values : dict
        {input of :data:`INPUTS`: value in its SI unit}.
    dt : float, optional
        The step [s] (default: the scene's run.dt_s, else automatic).

    Returns
    -------
    dict
        {PCT: mean deformation [mm]}; NaN for a PCT the scene has no contact of.
    """
    doc, scene = _with_inputs(params, config, values)
    result = simulate(doc, scene, seed=0, dt=dt, keep_excitation=False)
    frame = as_written(result.deformations)
    last = frame[frame.snapshot_s == frame.snapshot_s.max()]
    return {pct: float(last[last.pct == pct].deformation_mm.mean()) for pct in PCTS}


def run_sensitivity(params, config, out_dir, *, samples, seed=0, ranges=None, workers=None,
                    scheduler=None, client=None, dt=None, progress=None, render=None):
    """Sample, run, analyse; write and return sensitivity.json (docs/formats.md).

    Parameters
    ----------
    params : dict
        The params document (its ``dem`` section and the fruit density).
    config : BoxConfig
        The scene; its last snapshot [s] is the output's time.
    out_dir : path
        The folder sensitivity.json (and the figures) go into.
    samples : int
        N of Saltelli's sampling, a power of 2: N (D + 2) box runs for D inputs.
    seed : int
        Seeds the Sobol' sampling and the bootstrap.
    ranges : dict, optional
        {input: relative half-width} (:func:`sensitivity_problem`).
    workers : int, optional
        The processes of the LocalCluster made when neither ``client`` nor
        ``scheduler`` is given.
    scheduler : str, optional
        The address of a Dask scheduler.
    client : dask.distributed.Client, optional
        A client used as it is.
    dt : float, optional
        The step [s] (default: the scene's run.dt_s, else automatic).
    progress : callable, optional
        ``progress(done, total)`` in box runs.
    render : callable, optional
        ``render(doc)`` -> {file name: bytes or text}, written beside sensitivity.json.

    Returns
    -------
    dict
        sensitivity.json's document: samples, runs, seed, the wall time [s], the
        output (mean deformation per PCT at ``snapshot_s`` [s], in mm), each input's
        nominal, low and high (SI), and per PCT the first-order and total indices S1,
        ST with their 95 % confidence half-widths (null with a reason when undefined).

    Raises
    ------
    InputError
        Bad params or ``ranges``, ``samples`` not a power of 2 of at least 2, a step
        the streamed excitation cannot take, an ``out_dir`` that is a file, or a box run
        that failed twice.
    """
    from SALib.analyze import sobol as analyze
    from SALib.sample import sobol as sample

    params = validate_params(params, "params")
    if samples < 2 or samples & (samples - 1):
        raise InputError(f"`samples` must be a power of 2 (Sobol' sequence), 2 or more, got "
                         f"{samples}", argument="samples")
    problem, nominal = sensitivity_problem(params, config, ranges)
    # the nominal box's step (an automatic one that an input's range pushes below the
    # sample period still fails that run, reported with the others)
    check_box_step(params, config, dt=dt)
    x = sample.sample(problem, samples, calc_second_order=False, seed=seed)
    out_dir = Path(out_dir)
    if out_dir.exists() and not out_dir.is_dir():
        raise InputError("names a file, expected a folder", file=out_dir)
    start = wallclock.perf_counter()
    outputs = {}
    jobs = {i: (run_sample, (params, config, dict(zip(problem["names"], row, strict=True)),
                             dt)) for i, row in enumerate(x)}
    failed = run_on_dask(jobs, outputs.__setitem__, client=client, workers=workers,
                         scheduler=scheduler, name=f"sample-{seed}", progress=progress)
    if failed:
        raise InputError(f"{len(failed)} of {len(jobs)} box runs failed (first: run "
                         f"{failed[0]['replicate']}, {failed[0]['error']}); the indices need "
                         "every run")
    indices, undefined = {}, {}
    for pct in PCTS:
        y = np.array([outputs[i][pct] for i in range(len(x))])
        if not np.all(np.isfinite(y)):  # the scene has no such contact (one layer)
            indices[pct] = None
            undefined[pct] = f"undefined: the scene has no {pct} contact"
            continue
        if not np.ptp(y) > 0:
            indices[pct] = None
            undefined[pct] = ("undefined: the output is the same in every run (no variance "
                              "to apportion)")
            continue
        with np.errstate(divide="ignore", invalid="ignore"):
            result = analyze.analyze(problem, y, calc_second_order=False, seed=seed)
        indices[pct] = {name: {k: v for key in ("S1", "S1_conf", "ST", "ST_conf")
                               for k, v in finite_or_null(
                                   key, float(result[key][j]),
                                   "undefined: the bootstrap of too few samples").items()}
                        for j, name in enumerate(problem["names"])}
    doc = {"peachcal_version": __version__, "samples": samples, "runs": len(x),
           "seed": seed, "workers": workers if scheduler is None else None,
           "scheduler": scheduler, "wall_time_s": wallclock.perf_counter() - start,
           "output": "mean fruit deformation per PCT at the last snapshot [mm]",
           "snapshot_s": float(max(config.snapshots)),
           "inputs": {name: {"nominal": float(nominal[name]), "low": float(lo),
                             "high": float(hi), "meaning": INPUTS[name][1]}
                      for name, (lo, hi) in zip(problem["names"], problem["bounds"],
                                                strict=True)},
           "indices": indices}
    if undefined:
        doc["indices" + REASON_SUFFIX] = undefined
    out_dir.mkdir(parents=True, exist_ok=True)
    write_atomic(out_dir / "sensitivity.json", dump_json(doc))
    if render is not None:
        for name, data in render(doc).items():
            write_atomic(out_dir / name, data)
    return doc
