"""Seeded synthetic relaxation tests with known truth, for the tests and the shipped
example (data/relaxation/R01_synthetic.csv). Everything made here is synthetic and says
so in its metadata, with the generator and the seed.

:data:`PEACH_SLS` is a standard linear solid whose exact creep interconversion
(docs/relaxation.md) is the kv-instant chain k_inst = 3000 N/m, k = 1044.9 N/m,
t_rel = 37.16 s (b = 38 830 N s/m): the paper's creep fit (k = 1044 N/m,
b = 38 750 N s/m) with a free spring in series.
"""

from pathlib import Path

import numpy as np

from peachcal.lab.relaxation import RelaxationTest, peleg_force, relaxation_force

__all__ = ["PEACH_SLS", "relaxation_test", "write_relaxation_csv"]

#: a peach-flesh-like standard linear solid: k_e, k_1 [N/m], tau_1 [s]
PEACH_SLS = {"k_e": 775.0, "k_1": 2225.0, "tau_1": 9.6}
GENERATOR = "peachcal.lab.synthetic_relaxation.relaxation_test"


def relaxation_test(params=None, *, model="prony", duration=300.0, rate=4.0, d0=1e-3,
                    noise=0.004, seed=0, ramp=0.0, baseline=0.0, offset=0.0, drift=0.0,
                    declare_held=None, source="synthetic_relaxation.csv", sample_id=None):
    """A synthetic :class:`RelaxationTest`.

    Parameters
    ----------
    params : dict
        ``prony``: k_e, k_1, tau_1[, k_2, tau_2, ...] [N/m, s] (default
        :data:`PEACH_SLS`); ``peleg``: F0 [N], k1 [s], k2 [1].
    model : str
        ``"prony"`` (any number of Maxwell arms) or ``"peleg"``.
    duration : float
        Hold time [s] after the deformation is reached (from t = 0 for a ramp).
    rate : float
        Sampling rate [Hz].
    d0 : float
        Held displacement [m].
    noise : float
        Sd of the white force noise [N].
    seed : int
        Seed of the noise (numpy default_rng).
    ramp : float
        Rise time [s] of the deformation, linear from t = 0 (0: a step).
    baseline : float
        Undeformed time before t = 0 [s] (a displacement column then).
    offset, drift : float
        Force sensor zero error [N] and its drift [N/s].
    declare_held : bool, optional
        Record the deformation as held from t = 0 (``# displacement_mm:``), even when
        the true one ramps; default: held unless there is a baseline.

    Returns
    -------
    RelaxationTest
        Labelled synthetic in its metadata (``source``, ``generator``, ``seed``).
    """
    rng = np.random.default_rng(seed)
    dt = 1.0 / rate
    t = np.round(np.arange(-baseline, duration + dt / 2, dt) / dt) * dt + 0.0  # no -0
    if declare_held is None:
        declare_held = baseline == 0
    if model == "peleg":
        p = dict(params or {"F0": 3.0, "k1": 15.0, "k2": 1.4})
        clean = peleg_force(t, p["F0"], p["k1"], p["k2"])
    else:
        p = dict(params or PEACH_SLS)
        n = sum(1 for key in p if key.startswith("tau_"))
        k = [p["k_e"]] + [p[f"k_{i}"] for i in range(1, n + 1)]
        taus = [p[f"tau_{i}"] for i in range(1, n + 1)]
        d_true = d0 * (np.clip(t / ramp, 0.0, 1.0) if ramp > 0 else (t >= 0).astype(float))
        shape = RelaxationTest(t=t, force=np.zeros_like(t), displacement=d_true,
                               held=False, source=Path(source), sha256="")
        if baseline == 0 and ramp == 0:
            shape = RelaxationTest(t=t, force=np.zeros_like(t), displacement=d_true,
                                   held=True, source=Path(source), sha256="")
        clean = relaxation_force(shape, k, taus)
    force = clean + offset + drift * (t - t[0]) + rng.normal(0.0, noise, t.size)
    held = bool(declare_held)
    d = np.full_like(t, d0) if held else (
        d0 * (np.clip(t / ramp, 0.0, 1.0) if ramp > 0 else (t >= 0).astype(float)))
    metadata = {"sample_id": sample_id or Path(source).stem,
                "source": f"synthetic, {GENERATOR}, seed {seed}",
                "generator": GENERATOR, "seed": str(seed),
                "truth": ", ".join(f"{key}={value:g}" for key, value in p.items())}
    if held:
        metadata["displacement_mm"] = d0
    return RelaxationTest(t=t, force=force, displacement=d, held=held, source=Path(source),
                          sha256="", metadata=metadata)


def write_relaxation_csv(test, path, extra_metadata=None):
    """Write ``test`` as a relaxation CSV (docs/formats.md): the metadata lines, then
    ``time_s, force_N`` (and ``displacement_mm`` for a displacement history)."""
    lines = []
    meta = {**test.metadata, **(extra_metadata or {})}
    for key, value in meta.items():
        if key == "displacement_mm":
            value = f"{value * 1e3:.6g}"
        lines.append(f"# {key}: {value}")
    if test.held:
        lines.append("time_s,force_N")
        lines += [f"{a:.2f},{f:.5f}" for a, f in zip(test.t, test.force, strict=True)]
    else:
        lines.append("time_s,force_N,displacement_mm")
        lines += [f"{a:.2f},{f:.5f},{d * 1e3:.6f}"
                  for a, f, d in zip(test.t, test.force, test.displacement, strict=True)]
    Path(path).write_text("\n".join(lines) + "\n", encoding="utf-8")
