"""Seeded synthetic lab data with known truth, for tests, benchmarks and the shipped
demo files (tools/make_data.py). Everything it makes is synthetic and says so in
its metadata; which physical effect a curve carries is known only to the caller.
"""

from pathlib import Path

import numpy as np

from peachcal.models.creep import CREEP_MODELS, creep_response
from peachcal.records import CreepTest, FrictionTest
from peachcal.units import G0

__all__ = ["box_measurements", "creep_test", "friction_test", "load_history",
           "write_box_csv", "write_creep_csv", "write_friction_csv"]

#: the paper's creep test (Pinto & Ferraz 2018): 2.5 N on a 12 x 10 mm cylinder
PAPER_FORCE = 2.5
PAPER_K = 1044.0
PAPER_B = 38750.0
PAPER_MU = 0.512
SPECIMEN_HEIGHT = 0.012
SPECIMEN_DIAMETER = 0.010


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


def creep_test(params=None, *, model="kv", duration=300.0, rate=10.0, force=PAPER_FORCE,
               noise=2e-6, resolution=0.0, seed=0, ramp=0.0, baseline=0.0, recovery=0.0,
               declare_step=None, offset=0.0, drift=0.0, height=SPECIMEN_HEIGHT,
               diameter=SPECIMEN_DIAMETER, source="synthetic.csv"):
    """A synthetic :class:`CreepTest` of ``model`` with parameters ``params``.

    duration : time under load [s]; rate : sampling rate [Hz]; noise : sd of white
    sensor noise [m]; resolution : sensor quantisation [m] (0: none); ramp : load rise
    time [s]; baseline / recovery : unloaded time before / after the hold [s];
    declare_step : record the load as a step at t = 0 even when the true one differs
    (defaults to True when there is neither baseline nor recovery); offset [m] and
    drift [m/s] : sensor zero error and its drift.
    """
    params = dict(params or {"k": PAPER_K, "b": PAPER_B})
    rng = np.random.default_rng(seed)
    dt = 1.0 / rate
    t = np.round(np.arange(-baseline, duration + recovery + dt / 2, dt) / dt) * dt
    unload_at = duration if recovery > 0 else None
    true_force = load_history(t, force, ramp=ramp, unload_at=unload_at)
    if declare_step is None:
        declare_step = baseline == 0 and recovery == 0
    spec = CREEP_MODELS[model]
    exact = ramp == 0 and declare_step
    x = creep_response(spec, params, t, true_force, step_load=exact)
    x = x + offset + drift * (t - t[0]) + rng.normal(0.0, noise, t.size)
    if resolution > 0:
        x = np.round(x / resolution) * resolution
    recorded = np.full_like(t, force) if declare_step else true_force
    return CreepTest(t=t, x=x, force=recorded, step_load=bool(declare_step),
                     source=Path(source), sha256="synthetic",
                     metadata={"source": "synthetic", "seed": seed},
                     specimen_height=height, specimen_diameter=diameter)


def friction_test(*, mu=PAPER_MU, normal_mass=None, noise=0.05, offset=0.0, mu_slope=0.0,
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


def box_measurements(params, config, *, c_flow=None, measured_after_s=86400.0, noise=0.05,
                     replicates=3, offset=0.0, seed=0, run_dir=None, noise_seed=None):
    """Per-fruit box deformations [mm] of known truth: a DEM box run of ``params`` (with a
    flow dashpot ``c_flow`` [N s/m] on every fruit when given) on the scene ``config``,
    seen ``measured_after_s`` after the test (0: under load), plus a constant ``offset``
    [mm] on every fruit (a disturbance outside the box catalogue) and white
    measurement noise of sd ``noise`` [mm] on each of ``replicates`` measurements.

    ``seed`` seeds the scene (sampled diameters, per-fruit materials), ``noise_seed``
    (default: seed) the noise. Returns (DataFrame in the per-fruit format of
    validate.read_measured, the truth's run folder or None when ``run_dir`` is not
    given: the run then lives in a temporary folder, removed). The effect is in the
    numbers only."""
    import tempfile

    from peachcal.close_loop import _with_flow, observable
    from peachcal.simulate import run_box
    from peachcal.validate import with_position

    truth = _with_flow(params, c_flow, "synthetic truth") if c_flow else params
    with tempfile.TemporaryDirectory(prefix="peachcal-box-truth-") as tmp:
        folder = Path(run_dir or tmp)
        run_box(truth, config, folder, seed=seed, figures=False)
        seen = observable(folder, truth, measured_after_s)
    seen = with_position(seen)
    return noisy_box_measurements(seen, noise=noise, replicates=replicates, offset=offset,
                                  seed=seed if noise_seed is None else noise_seed), \
        (Path(run_dir) if run_dir else None)


def noisy_box_measurements(seen, *, noise=0.05, replicates=3, offset=0.0, seed=0):
    """Replicated noisy measurements of an observable frame (close_loop.observable with a
    ``position`` column); negative readings are clipped at 0, as a gauge reads."""
    import pandas as pd

    rng = np.random.default_rng(seed)
    frames = []
    for replicate in range(1, replicates + 1):
        values = seen.deformation_mm.to_numpy() + offset + rng.normal(0.0, noise, len(seen))
        frames.append(pd.DataFrame({
            "duration_s": seen.snapshot_s.to_numpy(), "pct": seen.pct.to_numpy(),
            "layer": seen.layer.to_numpy(), "position": seen.position.to_numpy(),
            "replicate": replicate, "deformation_mm": np.clip(values, 0.0, None)}))
    return pd.concat(frames, ignore_index=True)


def write_box_csv(path, frame, *, measured_after_s=86400.0, metadata=None):
    """Write per-fruit box measurements (``duration_s, pct, layer, position, replicate,
    deformation_mm``) with ``# measured_after_s`` and the given metadata."""
    path = Path(path)
    meta = {"source": "synthetic", **(metadata or {}), "measured_after_s": f"{measured_after_s:g}"}
    lines = [f"# {key}: {value}" for key, value in meta.items()]
    lines.append("duration_s,pct,layer,position,replicate,deformation_mm")
    for row in frame.itertuples(index=False):
        lines.append(f"{row.duration_s:g},{row.pct},{int(row.layer)},{int(row.position)},"
                     f"{int(row.replicate)},{round(row.deformation_mm, 4) + 0.0:.4f}")
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path
