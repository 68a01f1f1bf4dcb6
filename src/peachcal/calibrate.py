"""``calibrate-dem``: the DEM creep test, iterated until its curve overlays the fit; the
``dem`` and ``calibration`` sections of params.yaml it gives.

The paper ran the creep test inside YADE and "corrected the input values until
both programs presented overlapped curves". Here the same loop is automatic.

The specimen as a DEM scene (docs/dem.md §4): one sphere of the specimen's
volume (12 x 10 mm cylinder -> radius 6.08 mm) and the fruit's density, on a
fixed rigid base, pressed by a rigid loaded platen (a wall of 1 g moving along
its normal) under the test's load; gravity off (the platen's weight is part of
the load). The measured displacement is the platen's travel: two contacts in
series, base and platen. Rigid walls (kn = cn = 0) are skipped by the series
rule, so each contact gets the fruit's own coefficients and the specimen's
apparent stiffness is kn / 2: the fitted k used naively as kn gives twice the
creep. The calibration finds the DEM inputs (kn, cn and the flow / instantaneous /
second-element terms of the richer models) whose DEM curve matches the fitted
model's creep curve F·J(t) over the test, by least squares on the log inputs.

The models are linear, so matching the step response over the test matches the
response to any load history (Boltzmann superposition): the target is the step
response of the fitted model at the test's nominal load.
"""

import math
import time as wallclock
import warnings
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import least_squares

from peachcal import __version__, paper
from peachcal.dem.contact import Material
from peachcal.dem.run import Simulation
from peachcal.dem.scene import Scene, Wall
from peachcal.errors import InputError, PeachcalWarning
from peachcal.lab.catalogue import CHAINS, PARAMETERS, SPECTRA
from peachcal.lab.creep import CREEP_MODELS, creep_compliance
from peachcal.lab.documents import now
from peachcal.params import Specimen, as_params

__all__ = ["DEM_INPUTS", "CalibrationResult", "CreepSpecimen", "calibrate_dem",
           "dem_creep_curve", "dem_sections"]


def _dem_inputs(chain):
    """{DEM input: the creep parameter that starts it} of a catalogue chain (the
    elements' ``dem``), or None when an element has no DEM counterpart.

    The KV elements take the DEM's KV pairs slowest first: the main element (explicit
    spring) the slowest, the second (implicit) the faster one. They are in series, so
    the order is free, and a fast element on the explicit spring would cap the stable
    step (the fit of kv2 keeps its second element the slower)."""
    parts = chain.parts
    if not all(e.dem for e in parts):
        return None
    kvs = [e for e in parts if e.kind == "kv"]
    inputs = dict(zip([name for e in kvs for name, _ in e.dem],
                      [source for e in reversed(kvs) for _, source in e.dem], strict=True))
    inputs.update((name, source) for e in parts if e.kind != "kv" for name, source in e.dem)
    return inputs


#: creep-model parameter that starts each DEM input, per model (the naive start)
DEM_INPUTS = {name: inputs for name, chain in CHAINS.items()
              if (inputs := _dem_inputs(chain)) is not None}
UNITS = {"ks": "N/m", "cs": "N s/m", "mu": "1", "dt": "s"} | {
    name: PARAMETERS[source].unit for inputs in DEM_INPUTS.values()
    for name, source in inputs.items()}

#: the calibration's goal: RMSE of the DEM curve against the fit, over F/k
TARGET_RMSE_REL = 0.005
REPRESENTATION = ("one sphere of the specimen's volume and the fruit's density between a "
                  "fixed rigid base and a rigid loaded platen (two contacts in series, "
                  "gravity off); displacement = platen travel")
RIGID = Material(kn=0.0, cn=0.0, density=1000.0)
PLATEN_MASS = 1e-3
N_TIMES = 200
#: steps over the test in a calibration run: the scheme's creep error is then
#: ~0.18 dt/t_rel ~ 6e-5 of F/k for the paper's test, so the inputs describe the
#: contact rather than compensate the step (and a fast second KV element cannot
#: drive the automatic step down)
CALIBRATION_STEPS = 30_000


@dataclass(frozen=True, slots=True)
class CreepSpecimen:
    """The creep test as the DEM sees it: nominal load [N], time under load [s],
    cylinder height and diameter [m], fruit density [kg/m^3]."""

    force: float
    duration: float
    height: float = paper.SPECIMEN_HEIGHT
    diameter: float = paper.SPECIMEN_DIAMETER
    density: float = paper.DENSITY_ASSUMED

    @property
    def radius(self):
        volume = math.pi * (self.diameter / 2) ** 2 * self.height
        return (3 * volume / (4 * math.pi)) ** (1 / 3)


def creep_scene(inputs, specimen):
    """The DEM creep scene for DEM inputs ``inputs`` (Material fields)."""
    r = specimen.radius
    fruit = Material(density=specimen.density, **inputs)
    times = np.array([0.0, specimen.duration * 10])
    load = np.full(2, specimen.force)
    return Scene(materials=[fruit, RIGID], positions=[[0.0, 0.0, r]], radii=r,
                 sphere_material=0, gravity=(0.0, 0.0, 0.0),
                 walls=[Wall((0, 0, 0), (0, 0, 1), 1),
                        Wall((0, 0, 2 * r), (0, 0, -1), 1, kind="loaded", mass=PLATEN_MASS,
                             times=times, values=load)])


def dem_creep_curve(inputs, specimen, times, dt=None):
    """Platen travel [m] of the DEM creep test at ``times`` [s]; also the dt used
    (``dt``, or less where the explicit springs need it).

    Parameters
    ----------
    inputs : dict
        The fruit's contact inputs, :class:`dem.contact.Material` fields in SI (kn
        [N/m], cn [N s/m] and the richer models' terms).
    specimen : CreepSpecimen
        The test: load [N], time under load [s], cylinder height and diameter [m],
        fruit density [kg/m^3].
    times : array_like
        The times of the curve [s], increasing, from the load's application.
    dt : float, optional
        The step [s] (capped at half the stability limit of the explicit springs);
        the scene's automatic step by default.

    Returns
    -------
    curve : ndarray
        The platen's travel at ``times`` [m].
    dt : float
        The step used [s].
    """
    scene = creep_scene(inputs, specimen)
    if dt is not None:
        dt = min(dt, 0.5 * scene.stability_dt())
    sim = Simulation(scene, dt=dt)
    curve = np.array(sim.record(times, lambda p: float(p.w_s[1])))
    return curve, sim.dt


@dataclass
class CalibrationResult:
    model: str
    inputs: dict
    initial_inputs: dict
    rmse_rel_initial: float
    rmse_rel: float
    iterations: int
    dem_runs: int
    converged: bool
    dt: float
    wall_time: float
    times: np.ndarray = field(repr=False)
    target: np.ndarray = field(repr=False)
    initial_curve: np.ndarray = field(repr=False)
    final_curve: np.ndarray = field(repr=False)


def _creep_target(creep, duration):
    """The chain the DEM matches and its parameters: the fitted model's own, or a broad
    spectrum's chain over the test's ``duration`` [s] (lab/spectrum.dem_target: a Prony
    series's two-element chain; a fractional model has none, InputError)."""
    fitted = {name: q.value for name, q in creep.parameters.items()}
    if creep.model in SPECTRA:
        from peachcal.lab.spectrum import dem_target

        return dem_target(creep.model, fitted, duration)
    if creep.model not in DEM_INPUTS:
        raise InputError(f"the DEM has no counterpart of every element of the {creep.model} "
                         "model", key="creep.model")
    return CREEP_MODELS[creep.model], fitted


def specimen_from_params(params):
    """The :class:`CreepSpecimen` of a params document (or :class:`Params`), and the
    assumptions it had to make: the load and the time under load must be in the creep
    section; a specimen geometry or fruit density the document does not give is the
    paper's (12 x 10 mm cylinder; 1032 kg/m^3), warned about and recorded."""
    p = as_params(params)
    if p.creep is None:
        raise InputError("no creep section: write one with fit-creep first", key="creep")
    entries = p.creep.entries
    first = entries[0]
    where = "creep.specimens.0" if p.creep.specimens else "creep"
    if first.load is None:
        raise InputError("missing: the DEM creep test needs the test's load and duration "
                         "(fit-creep writes them)", key=f"{where}.load")
    assumptions = {}
    geometry = first.specimen or Specimen()
    height, diameter = geometry.height_m, geometry.diameter_m
    if height is None or diameter is None:
        height = height or paper.SPECIMEN_HEIGHT
        diameter = diameter or paper.SPECIMEN_DIAMETER
        assumptions["specimen"] = (
            f"the creep files give no specimen_height_m / specimen_diameter_m: the paper's "
            f"{height * 1e3:g} x {diameter * 1e3:g} mm cylinder")
    density = p.fruit.density.value if p.fruit and p.fruit.density else None
    if density is None:
        density = paper.DENSITY_ASSUMED
        assumptions["density"] = (f"no fruit density in params (fruit.density): "
                                  f"{density:g} kg/m^3, a whole peach's")
    for text in assumptions.values():
        warnings.warn(f"calibrate-dem assumes {text}", PeachcalWarning, stacklevel=2)
    duration = max(e.load.duration_s for e in entries if e.load is not None)
    return CreepSpecimen(force=float(first.load.force_N), duration=float(duration),
                         height=float(height), diameter=float(diameter),
                         density=float(density)), assumptions


def calibrate_dem(params, *, dt=None, target=TARGET_RMSE_REL, max_evaluations=200):
    """Iterate the DEM inputs until the DEM creep curve overlays the fitted curve;
    ``dt``: the step of the calibration runs [s] (default: the test / 30000).

    Least squares (scipy's ``trf``) on the logarithms of the DEM inputs, from the fitted
    creep parameters they map to (:data:`DEM_INPUTS`), of the DEM curve's misfit to the
    fitted model's step response F·J(t) at 200 times over the test, over F/k.

    Parameters
    ----------
    params : dict or Params
        The params document: its ``creep`` section (the model, its fitted parameters
        in SI, the test's load [N] and duration [s], the specimen's height and
        diameter [m]) and the fruit density [kg/m^3] (the paper's specimen and a whole
        peach's density when absent, with a PeachcalWarning).
    dt : float, optional
        The step of the calibration runs [s] (default: the time under load / 30000);
        lowered to half the explicit springs' stability limit where needed.
    target : float
        The relative RMSE of the DEM curve against the fit, over F/k, at or below
        which the calibration counts as converged (default 0.005).
    max_evaluations : int
        The most evaluations of the misfit the least squares may take (each one a DEM
        run).

    Returns
    -------
    CalibrationResult
        The DEM inputs found (kn [N/m], cn [N s/m] and the richer models' terms, in SI)
        and those it started from, the relative RMSE before and after, iterations, DEM
        runs, ``converged`` (rmse_rel <= ``target``; not raised), the step used [s],
        the wall time [s], the times [s], the target, initial and final curves [m].

    Raises
    ------
    InputError
        ``dt`` is not positive, params has no creep section or no load in it, or the
        creep model has an element without a DEM counterpart.
    """
    if dt is not None and not dt > 0:
        raise InputError(f"`dt` must be positive, got {dt!r}", argument="dt")
    start = wallclock.perf_counter()
    params = as_params(params)
    specimen, _ = specimen_from_params(params)
    model, fitted = _creep_target(params.creep, specimen.duration)
    dt = specimen.duration / CALIBRATION_STEPS if dt is None else dt
    times = np.linspace(0.0, specimen.duration, N_TIMES + 1)[1:]
    goal = specimen.force * creep_compliance(model, fitted, times)
    scale = specimen.force / fitted["k"]  # F/k of the fit's first KV element
    names = list(DEM_INPUTS[model.name])
    initial = {name: float(fitted[DEM_INPUTS[model.name][name]]) for name in names}
    runs = 0

    def curve_of(log_inputs):
        nonlocal runs
        runs += 1
        inputs = {name: float(math.exp(v)) for name, v in zip(names, log_inputs, strict=True)}
        return dem_creep_curve(inputs, specimen, times, dt=dt)[0]

    def residual(log_inputs):
        return (curve_of(log_inputs) - goal) / scale

    x0 = np.log([initial[n] for n in names])
    initial_curve, dt_used = dem_creep_curve(initial, specimen, times, dt=dt)
    rmse0 = float(np.sqrt(np.mean(((initial_curve - goal) / scale) ** 2)))
    fit = least_squares(residual, x0, method="trf", diff_step=1e-5, xtol=1e-10, ftol=1e-12,
                        gtol=1e-12, max_nfev=max_evaluations)
    inputs = {name: float(math.exp(v)) for name, v in zip(names, fit.x, strict=True)}
    final_curve, dt_used = dem_creep_curve(inputs, specimen, times, dt=dt)
    rmse = float(np.sqrt(np.mean(((final_curve - goal) / scale) ** 2)))
    return CalibrationResult(
        model=model.name, inputs=inputs, initial_inputs=initial, rmse_rel_initial=rmse0,
        rmse_rel=rmse, iterations=int(fit.njev or fit.nfev), dem_runs=runs + 2,
        converged=bool(rmse <= target), dt=float(dt_used),
        wall_time=wallclock.perf_counter() - start, times=times, target=goal,
        initial_curve=initial_curve, final_curve=final_curve)


def _input_correlations(params, p, model, names):
    """{input: {input: r}}: the correlations of the DEM inputs' estimates, those of the
    creep parameters they start from (scaling by the calibration's ratio keeps a
    correlation). Several specimens: the population's correlation across specimens,
    which is also that of the means' estimates; one specimen: its fit's correlations.
    Empty when the creep document holds none."""
    if p.creep.population is not None:
        source = p.creep.population.correlation
    else:
        raw = params.get("creep", {}) if isinstance(params, dict) else {}
        source = raw.get("correlations") or {}
    start = DEM_INPUTS[model]
    out = {}
    for a in names:
        for b in names:
            r = (source.get(start[a]) or {}).get(start[b])
            if a != b and r is not None and math.isfinite(r):
                out.setdefault(a, {})[b] = float(r)
    return out


def dem_sections(result, params):
    """The ``dem`` and ``calibration`` sections of a :class:`CalibrationResult`.

    The standard error of each DEM input is that of the fitted parameter it started
    from, scaled by the calibration's ratio (the mapping is linear to first order);
    ``dem.correlations`` those parameters' correlations (:func:`_input_correlations`).

    Parameters
    ----------
    result : CalibrationResult
        What :func:`calibrate_dem` found.
    params : dict or Params
        The params document it was run on (its creep and friction sections, the fruit
        density).

    Returns
    -------
    dict
        ``{"dem": ..., "calibration": ...}``: each DEM input with its value, standard
        error and unit (kn [N/m], cn [N s/m], ...), mu [1] (the friction fit's, else the
        paper's), ks [N/m] and cs [N s/m] (zero), dt [s] and the density [kg/m^3]
        (``approximates`` where the chain approximates a broad spectrum: its model,
        duration_s and the error of J, rmse_rel and max_rel; the inputs then have no
        standard errors); the calibration's iterations, runs, errors, specimen
        (force_N, duration_s, height_m, diameter_m, sphere_radius_m), wall time [s]
        and provenance.

    Raises
    ------
    InputError
        params has no creep section or no load in it.
    """
    p = as_params(params)
    creep = p.creep.parameters
    dem = {"model": result.model, "representation": REPRESENTATION}
    approximate = False
    if p.creep.model in SPECTRA:  # a broad spectrum's chain (lab/spectrum.py)
        from peachcal.lab.spectrum import dem_approximation

        duration = float(result.times[-1])
        mapping = dem_approximation(p.creep.model, {n: q.value for n, q in creep.items()},
                                    duration)
        approximate = not mapping["exact"]
        if approximate:  # the chain fitted to the model's J(t): no standard errors
            dem["approximates"] = {"model": p.creep.model, "duration_s": duration,
                                   "rmse_rel": mapping["rmse_rel"],
                                   "max_rel": mapping["max_rel"]}
    for name, value in result.inputs.items():
        source = None if approximate else creep[DEM_INPUTS[result.model][name]]
        ratio = value / result.initial_inputs[name]
        stderr = None if source is None or source.stderr is None else source.stderr * ratio
        dem[name] = {"value": value, "stderr": stderr, "unit": UNITS[name]}
    correlations = {} if approximate else _input_correlations(params, p, result.model,
                                                              list(result.inputs))
    if correlations:
        dem["correlations"] = correlations
    friction = p.friction.parameters.mu if p.friction else None
    dem["mu"] = ({"value": friction.value, "stderr": friction.stderr, "unit": "1",
                  "source": "fit-friction"} if friction else
                 {"value": paper.MU_PEACH, "stderr": None, "unit": "1",
                  "source": "assumption: the paper's peach friction (no friction fit in "
                            "params)"})
    for name in ("ks", "cs"):
        dem[name] = {"value": 0.0, "stderr": None, "unit": UNITS[name],
                     "source": "assumption: the paper gives no tangential terms; YADE's "
                               "ViscElMat with kn, cn only has none (zero shear force)"}
    dem["dt"] = {"value": result.dt, "stderr": None, "unit": "s",
                 "source": "step of the calibration runs; each scene picks its own "
                           "automatic step"}
    specimen, assumptions = specimen_from_params(params)
    dem["density"] = {"value": specimen.density, "stderr": None, "unit": "kg/m^3"}
    if "density" in assumptions:
        dem["density"]["source"] = f"assumption: {assumptions['density']}"
    calibration = {
        "iterations": result.iterations, "dem_runs": result.dem_runs,
        "rmse_rel_initial": result.rmse_rel_initial, "rmse_rel": result.rmse_rel,
        "target_rmse_rel": TARGET_RMSE_REL, "converged": result.converged,
        "initial": {name: {"value": v, "unit": UNITS[name]}
                    for name, v in result.initial_inputs.items()},
        "specimen": {"force_N": specimen.force, "duration_s": specimen.duration,
                     "height_m": specimen.height, "diameter_m": specimen.diameter,
                     "sphere_radius_m": specimen.radius,
                     **({"assumption": assumptions["specimen"]} if "specimen" in assumptions
                        else {})},
        "wall_time_s": result.wall_time,
        "provenance": {"peachcal_version": __version__, "timestamp": now(),
                       "model": result.model},
    }
    return {"dem": dem, "calibration": calibration}
