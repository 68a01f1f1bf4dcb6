"""Seeded synthetic lab data (creep and shear-box tests) with known truth, for tests,
benchmarks and the shipped demo files (tools/make_data.py). Everything it makes is
synthetic and says so in its metadata; which physical effect a curve carries is known
only to the caller.
"""

from pathlib import Path

import numpy as np
from scipy.signal import lfilter

from peachcal import paper
from peachcal.lab.catalogue import EFFECTS, ELEMENTS, SPECTRA, TERMS, chain_of, effect_parts
from peachcal.lab.creep import creep_response, model_for
from peachcal.lab.records import CreepTest, FrictionTest
from peachcal.units import G0

__all__ = ["DIAGNOSIS_EFFECTS", "DIAGNOSIS_PROTOCOLS", "ar1_noise", "creep_test",
           "diagnosis_case", "diagnosis_truths", "friction_test", "load_history",
           "write_creep_csv", "write_friction_csv"]



def ar1_noise(n, phi, sd, rng):
    """n samples of AR(1) noise of marginal sd ``sd``: e_i = phi e_(i-1) + sqrt(1 - phi^2)
    sd z_i, stationary from the first (white when phi = 0)."""
    z = rng.normal(0.0, sd, n)
    if phi == 0:
        return z
    return lfilter([np.sqrt(1 - phi**2)], [1.0, -phi], np.r_[z[0] / np.sqrt(1 - phi**2),
                                                              z[1:]])


def load_history(t, force, *, ramp=0.0, unload_at=None, unload_ramp=0.0):
    """Load [N] at times t [s]: 0 before t = 0, a linear rise over ``ramp`` s to
    ``force``, hold, and a linear fall over ``unload_ramp`` s from ``unload_at``."""
    t = np.asarray(t, dtype=float)
    rise = np.clip(t / ramp, 0.0, 1.0) if ramp > 0 else (t >= 0).astype(float)
    f = force * rise
    if unload_at is not None:
        fall = (np.clip((t - unload_at) / unload_ramp, 0.0, 1.0) if unload_ramp > 0
                else (t >= unload_at).astype(float))
        f = f * (1.0 - fall)
    return f


def creep_test(params=None, *, model="kv", duration=300.0, rate=10.0, force=paper.SPECIMEN_FORCE,
               noise=2e-6, resolution=0.0, seed=0, ramp=0.0, baseline=0.0, recovery=0.0,
               declare_step=None, offset=0.0, drift=0.0, height=paper.SPECIMEN_HEIGHT,
               diameter=paper.SPECIMEN_DIAMETER, source="synthetic.csv", onset=0.0,
               preload=False, phi=0.0):
    """A synthetic :class:`CreepTest` of ``model`` (a name of lab.creep.CREEP_MODELS)
    with parameters ``params`` (default: the paper's KV element; a broad spectrum's
    catalogue example, lab/catalogue.SPECTRA; a Prony series has as many modes as
    ``params`` holds, k, b, k2, b2, k3, b3, ..., and a free spring with k_inst).

    duration : time under load [s]; rate : sampling rate [Hz]; noise : sd of white
    sensor noise [m]; resolution : sensor quantisation [m] (0: none); ramp : load rise
    time [s]; baseline / recovery : unloaded time before / after the hold [s];
    declare_step : record the load as a step at t = 0 even when the true one differs
    (defaults to True when there is neither baseline nor recovery); offset [m] and
    drift [m/s] : sensor zero error and its drift.

    onset [s] : the time the load truly lands (the ramp starts), between two samples
    when it is not a multiple of 1/rate; the hold still ends at ``duration``. preload :
    the sample at t = ``onset`` was recorded just before the load landed (baseline level,
    zero force in a force column). With either, the displacement is the exact response
    to the true piecewise-linear load (steps at the onset and the unload); a declared
    step then records the load as a step at t = 0 as the lab would. The defaults
    (0, False): a step at t = 0, held.

    phi : lag-1 correlation of the sensor noise, AR(1) of marginal sd ``noise`` (0: white;
    the draws of a seed are then those of white noise alone).
    """
    params = dict(params or (SPECTRA[model].example if model in SPECTRA
                             else {"k": paper.K, "b": paper.B}))
    rng = np.random.default_rng(seed)
    dt = 1.0 / rate
    t = np.round(np.arange(-baseline, duration + recovery + dt / 2, dt) / dt) * dt
    unload_at = duration if recovery > 0 else None
    true_force = load_history(t, force, ramp=ramp, unload_at=unload_at)
    if declare_step is None:
        declare_step = baseline == 0 and recovery == 0
    spec = model_for(model, params)
    if onset != 0.0 or preload:
        true_force = load_history(t - onset, force, ramp=ramp,
                                  unload_at=None if unload_at is None else unload_at - onset)
        if preload:
            true_force[t == onset] = 0.0
        x = _exact_response(spec, params, t, true_force, force, onset, ramp, unload_at,
                            preload)
    else:
        exact = ramp == 0 and declare_step
        x = creep_response(spec, params, t, true_force, step_load=exact)
    x = x + offset + drift * (t - t[0]) + ar1_noise(t.size, phi, noise, rng)
    if resolution > 0:
        x = np.round(x / resolution) * resolution
    recorded = np.full_like(t, force) if declare_step else true_force
    return CreepTest(t=t, x=x, force=recorded, step_load=bool(declare_step),
                     source=Path(source), sha256="synthetic",
                     metadata={"source": "synthetic", "seed": seed},
                     specimen_height=height, specimen_diameter=diameter)


def _exact_response(spec, params, t, true_force, force, onset, ramp, unload_at, preload):
    """Displacement at the samples t under the true load: 0 before ``onset``, a step
    (or a ramp over ``ramp`` s) to ``force`` there, a step back to 0 at ``unload_at``.
    The knots of the load are inserted between the samples so that the first-order
    hold of the superposition is exact; the samples are then picked out again."""
    knots = [(onset, 0.0, preload), (onset + ramp, force, preload)] if ramp > 0 else \
        [(onset, 0.0, preload), (onset, force, preload)]
    if unload_at is not None:
        knots += [(unload_at, force, False), (unload_at, 0.0, False)]
    at = [int(np.searchsorted(t, time, side="right" if after else "left"))
          for time, _, after in knots]  # np.insert keeps the order of equal positions
    tt = np.insert(np.asarray(t, dtype=float), at, [k[0] for k in knots])
    ff = np.insert(np.asarray(true_force, dtype=float), at, [k[1] for k in knots])
    is_sample = np.insert(np.ones(len(t), dtype=bool), at, False)
    return creep_response(spec, params, tt, ff, step_load=False)[is_sample]


def friction_test(*, mu=paper.MU_PEACH, normal_mass=None, noise=0.05, offset=0.0, mu_slope=0.0,
                  seed=0, source="synthetic.csv"):
    """Synthetic shear-box trials: one per peach mass in ``normal_mass`` [kg] (default 21
    from 0.45 to 1.15 kg), F = offset + (mu + mu_slope*N) N + white noise, sd ``noise`` [N]."""
    rng = np.random.default_rng(seed)
    masses = np.linspace(0.45, 1.15, 21) if normal_mass is None else np.asarray(normal_mass)
    normal = masses * G0
    shear = offset + (mu + mu_slope * normal) * normal + rng.normal(0.0, noise, normal.size)
    return FrictionTest(normal=normal, shear=shear, source=Path(source), sha256="synthetic",
                        from_masses=False, metadata={"source": "synthetic", "seed": seed})


def _write(path, metadata, header, rows, formats):
    path = Path(path)
    lines = [f"# {key}: {value}" for key, value in metadata.items()]
    lines.append(",".join(header))
    for row in zip(*rows, strict=True):
        # "+ 0.0" after rounding keeps "-0.000" out of the files
        lines.append(",".join(f % (round(v, 6) + 0.0) for f, v in zip(formats, row,
                                                                     strict=True)))
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")


def write_creep_csv(path, test, *, metadata=None, strain=False):
    """Write a creep test in the lab format: displacement in mm (or strain), and the
    load as a ``# force_N`` header for a step test or a ``force_N`` column otherwise."""
    meta = dict(metadata or {})
    if test.step_load:
        meta["force_N"] = f"{test.force[0]:g}"
    # enough decimals to keep the sampling interval, at least two
    decimals = max(2, int(np.ceil(-np.log10(np.min(np.diff(test.t))) - 1e-6)) + 1)
    header, rows, formats = ["time_s"], [test.t], [f"%.{decimals}f"]
    if strain:
        meta.setdefault("specimen_height_m", f"{test.specimen_height:g}")
        header.append("strain")
        rows.append(test.x / test.specimen_height)
        formats.append("%.6f")
    else:
        header.append("displacement_mm")
        rows.append(test.x * 1e3)
        formats.append("%.3f")
    if not test.step_load:
        header.append("force_N")
        rows.append(test.force)
        formats.append("%.4f")
    _write(path, meta, header, rows, formats)


def write_friction_csv(path, test, *, metadata=None, container_mass=0.0, tare=0.0):
    """Write shear-box trials in the paper's raw-mass form (masses in kg)."""
    meta = dict(metadata or {})
    meta["container_mass_kg"] = f"{container_mass:g}"
    meta["tare_N"] = f"{tare:g}"
    hanging = (test.shear + tare) / G0 - container_mass
    trials = np.arange(1, len(test.normal) + 1)
    _write(path, meta, ["trial", "normal_mass_kg", "hanging_mass_kg"],
           [trials, test.normal / G0, hanging], ["%d", "%.4f", "%.4f"])



# --- the diagnosis benchmark's curves ----------------------------------------------------

#: the size of each effect in a diagnosis case (the catalogue's: fruit-like, each well
#: above the noise), by parameter
DIAGNOSIS_SIZES = {name: dict(effect.size) for name, effect in EFFECTS.items()
                   if effect.size is not None}
DIAGNOSIS_EFFECTS = tuple(DIAGNOSIS_SIZES)
#: a declared step; an unloaded baseline then a step (force column); creep–recovery
DIAGNOSIS_PROTOCOLS = ("declared-step", "baseline-step", "creep-recovery")


def diagnosis_truths(protocol):
    """Clean KV, every single effect and every pair the protocol can carry (a measured
    load history holds its own ramp)."""
    from itertools import combinations

    usable = [e for e in DIAGNOSIS_EFFECTS
              if protocol == "declared-step" or not EFFECTS[e].step_load_only]
    return [(), *((e,) for e in usable), *combinations(usable, 2)]


def diagnosis_case(effects, protocol, phi, seed, *, noise=2e-6):
    """A synthetic creep test of known truth for the diagnosis: the paper's KV element
    (k = 1044 N/m, b = 38750 N s/m, 2.5 N) plus ``effects`` (names of
    :data:`DIAGNOSIS_SIZES`, at those sizes), under ``protocol`` (300 s under load at
    10 Hz; 30 s of baseline before a force column's step; 300 s of recovery after a
    creep–recovery test's unloading), sensor noise of sd ``noise`` [m], AR(1) with
    lag-1 correlation ``phi``. Seeded: ``seed``."""
    params = {"k": paper.K, "b": paper.B}
    terms = {}  # creep_test's keywords of the terms
    synthetic = {term.parameter.name: term.synthetic for term in TERMS.values()}
    for effect in effects:
        for name, value in DIAGNOSIS_SIZES[effect].items():
            if name in synthetic:
                terms[synthetic[name]] = value
            else:
                params[name] = value
    model = chain_of(effect_parts(effects) & set(ELEMENTS))
    step = protocol == "declared-step"
    return creep_test(params, model=model, seed=seed, noise=noise, phi=phi,
                      baseline=0.0 if step else 30.0,
                      recovery=300.0 if protocol == "creep-recovery" else 0.0,
                      declare_step=step, **terms)
