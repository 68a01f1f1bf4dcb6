"""Regenerate the shipped synthetic lab data in data/creep, data/friction and
data/protocols.

    python tools/make_data.py

Everything here is synthetic, seeded (SEED below) and emulates the tests of
Pinto & Ferraz (2018). Some creep specimens carry a physical effect that a plain
Kelvin–Voigt fit misses; the files do not declare it, on purpose: finding it is
the diagnosis' job. SPECIMENS below is the truth, for tests (tests/test_30_data.py).
PROTOCOLS is the truth of data/protocols (tests/test_31_protocols.py): test protocols
beyond a step at t = 0, kept out of data/creep so that the demo's population of
specimens stays as it was.
"""

from pathlib import Path

import numpy as np

from peachcal import paper
from peachcal.lab.synthetic import creep_test, friction_test, write_creep_csv, write_friction_csv

SEED = 2018
ROOT = Path(__file__).resolve().parents[1] / "data"

#: sample id -> (effect carried, keyword arguments of synthetic.creep_test beyond k, b)
SPECIMENS = {
    "S01": (None, {}),
    "S02": (None, {}),
    "S03": ("instantaneous-elasticity", {"model": "kv-instant", "instant_share": 0.15}),
    "S04": (None, {"baseline": 10.0, "recovery": 120.0}),
    "S05": ("viscous-flow", {"model": "burgers", "flow_share": 0.08}),
    "S06": (None, {"strain": True}),
    "S07": ("load-ramp", {"ramp": 4.0}),
    "S08": (None, {"baseline": 10.0, "recovery": 120.0}),
}

#: data/protocols: sample id -> (effect carried, model that fits it, keyword arguments of
#: synthetic.creep_test beyond k, b). R01: creep-recovery (30 s unloaded, 300 s under
#: load, 300 s recovery); B01: a 30 s baseline, then a load that lands between two
#: samples (0.06 s after the t = 0 sample), no recovery.
PROTOCOLS = {
    "R01": ("viscous-flow", "burgers", {"model": "burgers", "flow_share": 0.08,
                                        "baseline": 30.0, "recovery": 300.0}),
    "B01": ("instantaneous-elasticity", "kv-instant",
            {"model": "kv-instant", "instant_share": 0.15, "baseline": 30.0, "onset": 0.06}),
}
#: when the load of each protocol file lands [s] (the file's time axis)
ONSET_S = {sample: spec.get("onset", 0.0) for sample, (_, _, spec) in PROTOCOLS.items()}

#: biological spread between specimens (log-normal coefficients of variation)
CV_K, CV_T_REL = 0.15, 0.10
NOISE_M, RESOLUTION_M = 2e-6, 1e-6


def specimen_parameters(rng):
    k = paper.K * rng.lognormal(-CV_K**2 / 2, CV_K)
    t_rel = paper.B / paper.K * rng.lognormal(-CV_T_REL**2 / 2, CV_T_REL)
    return k, k * t_rel


def make_creep(rng, folder="creep", specimens=None, first_seed=SEED):
    out = ROOT / folder
    out.mkdir(parents=True, exist_ok=True)
    specimens = SPECIMENS if specimens is None else specimens
    for i, (sample, (_effect, spec)) in enumerate(specimens.items()):
        seed = first_seed + i
        spec = dict(spec)
        k, b = specimen_parameters(rng)
        params = {"k": k, "b": b}
        model = spec.pop("model", "kv")
        if "instant_share" in spec:  # F/k_inst as a share of the total creep F/k_inst + F/k
            share = spec.pop("instant_share")
            params["k_inst"] = k * (1 - share) / share
        if "flow_share" in spec:  # flow over 300 s as a share of F/k
            params["b_flow"] = 300.0 * k / spec.pop("flow_share")
        strain = spec.pop("strain", False)
        test = creep_test(params, model=model, duration=300.0, rate=10.0,
                          force=paper.SPECIMEN_FORCE, noise=NOISE_M, resolution=RESOLUTION_M,
                          seed=seed, **spec)
        metadata = {
            "sample_id": sample,
            "source": f"synthetic, peachcal tools/make_data.py, seed {seed}",
            "cultivar": "BRS Rubimel (emulated)",
            "specimen_height_m": "0.012",
            "specimen_diameter_m": "0.010",
            "temperature_C": "22",
            "fruit_density_kg_m3": f"{rng.normal(1032.0, 15.0):.1f}",
            "fruit_diameter_m": f"{rng.normal(0.05911, 0.03 * 0.05911):.5f}",
        }
        write_creep_csv(out / f"{sample}.csv", test, metadata=metadata, strain=strain)


def make_friction():
    out = ROOT / "friction"
    out.mkdir(parents=True, exist_ok=True)
    # 7 fillings of the upper frame (4 to 10 peaches of 0.111 +- 0.010 kg), 3 replicates each
    rng = np.random.default_rng(SEED + 100)
    fillings = np.array([rng.normal(0.111, 0.010, n).sum() for n in np.repeat(range(4, 11), 3)])
    test = friction_test(mu=paper.MU_PEACH, normal_mass=fillings, noise=0.05, seed=SEED)
    write_friction_csv(out / "shear_box.csv", test, container_mass=0.050, tare=0.35,
                       metadata={"source": f"synthetic, peachcal tools/make_data.py, seed {SEED}",
                                 "method": "shear box, peaches in both frames; normal = peach "
                                           "mass in the upper frame; shear = hanging mass at "
                                           "first sliding (Pinto & Ferraz 2018)"})


def make_protocols():
    """data/protocols, from a generator of its own (seed SEED + 200): the files of
    data/creep and data/friction do not change when protocols are added."""
    rng = np.random.default_rng(SEED + 200)
    make_creep(rng, "protocols", {s: (e, spec) for s, (e, _, spec) in PROTOCOLS.items()},
               first_seed=SEED + 200)


if __name__ == "__main__":
    rng = np.random.default_rng(SEED)
    make_creep(rng)
    make_friction()
    make_protocols()
    print(f"wrote {ROOT / 'creep'}, {ROOT / 'friction'} and {ROOT / 'protocols'}")
