"""Seeded synthetic box measurements of known truth: a DEM truth run, seen as a
measurement would see it, written per fruit in replicate with gauge noise. Nothing in
the file names the effect the truth carries; it is in the numbers only."""

from pathlib import Path

import numpy as np
import pandas as pd

from peachcal.box.flow import with_flow
from peachcal.box.measured import with_position
from peachcal.box.observable import observable
from peachcal.box.result import write_run
from peachcal.box.run import simulate
from peachcal.files import write_atomic

__all__ = ["box_measurements", "noisy_box_measurements", "write_box_csv"]


def box_measurements(params, config, *, c_flow=None, measured_after_s=86400.0, noise=0.05,
                     replicates=3, offset=0.0, seed=0, run_dir=None, noise_seed=None):
    """Per-fruit box deformations [mm] of known truth: a DEM box run of ``params`` (with a
    flow dashpot ``c_flow`` [N s/m] on every fruit when given) on the scene ``config``,
    seen ``measured_after_s`` after the test (0: under load), plus a constant ``offset``
    [mm] on every fruit (a disturbance outside the box catalogue) and white
    measurement noise of sd ``noise`` [mm] on each of ``replicates`` measurements.

    ``seed`` seeds the scene (sampled diameters, per-fruit materials), ``noise_seed``
    (default: seed) the noise. Returns (DataFrame in the per-fruit format of
    box.measured.read_measured, the truth's run folder or None when ``run_dir`` is not
    given: the run then stays in memory). The effect is in the numbers only."""
    truth = with_flow(params, c_flow, "synthetic truth") if c_flow else params
    result = simulate(truth, config, seed=seed, folder=run_dir)
    if run_dir:
        write_run(result, run_dir)
    seen = with_position(observable(result, truth, measured_after_s))
    return noisy_box_measurements(seen, noise=noise, replicates=replicates, offset=offset,
                                  seed=seed if noise_seed is None else noise_seed), \
        (Path(run_dir) if run_dir else None)


def noisy_box_measurements(seen, *, noise=0.05, replicates=3, offset=0.0, seed=0):
    """Replicated noisy measurements of an observable frame (close_loop.observable with a
    ``position`` column); negative readings are clipped at 0, as a gauge reads."""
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
    write_atomic(path, "\n".join(lines) + "\n")
    return path
