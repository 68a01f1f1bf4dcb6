"""The creep diagnosis on data with an undeclared effect (creep level)."""

import warnings

import numpy as np
import pytest

from peachcal.errors import PeachcalWarning
from peachcal.lab.diagnose import EFFECTS, diagnose_creep
from peachcal.lab.load import read_creep_csv
from peachcal.lab.records import CreepTest
from peachcal.lab.synthetic import creep_test

PAPER = {"k": 1044.0, "b": 38750.0}
HISTORY = {"baseline": 20.0, "recovery": 150.0}  # a file with a force_N column

#: effect -> (generator keywords, the effects the data cannot tell it from)
INJECTED = {
    "instantaneous-elasticity": ({"model": "kv-instant",
                                  "params": {**PAPER, "k_inst": 6000.0}}, set()),
    "viscous-flow": ({"model": "burgers", "params": {**PAPER, "b_flow": 3.9e6}}, set()),
    "second-retardation": ({"model": "kv2", "params": {"k": 2000.0, "b": 2000 * 12.0,
                                                        "k2": 2000.0, "b2": 2000 * 90.0}},
                           set()),
    "baseline-offset": ({"offset": 80e-6}, set()),
    "sensor-drift": ({"offset": 10e-6, "drift": 0.2e-6}, set()),
}


def _diagnose(test):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", PeachcalWarning)
        return diagnose_creep(test)


def test_effect_names_are_the_catalogue():
    assert EFFECTS == ("instantaneous-elasticity", "viscous-flow", "second-retardation",
                       "load-ramp", "baseline-offset", "sensor-drift", "nonlinear-stiffness")


@pytest.mark.parametrize("effect", list(INJECTED))
def test_undeclared_effect_in_a_history_file_is_named(effect):
    """With baseline and recovery segments every effect is told from the others."""
    kwargs, _ = INJECTED[effect]
    kwargs = dict(kwargs)
    params = kwargs.pop("params", PAPER)
    for seed in range(3):
        test = creep_test(params, seed=seed, **HISTORY, **kwargs)
        diagnosis, fit = _diagnose(test)
        assert diagnosis["structured"]
        assert diagnosis["effects"] == [effect], (seed, diagnosis["effects"],
                                                  diagnosis["candidates"])
        assert diagnosis["after"]["rmse"] < 0.5 * diagnosis["before"]["rmse"]
        assert not fit.residual_tests["structured"]


def test_undeclared_load_ramp_in_a_step_file_is_named():
    for seed in range(3):
        diagnosis, _ = _diagnose(creep_test(PAPER, ramp=4.0, declare_step=True, seed=seed))
        assert diagnosis["effects"] == ["load-ramp"]
        assert diagnosis["added_parameters"]["t_ramp"]["value"] == pytest.approx(4.0, rel=0.05)


def test_step_file_without_baseline_cannot_tell_instant_from_offset():
    diagnosis, _ = _diagnose(creep_test({**PAPER, "k_inst": 6000.0}, model="kv-instant",
                                        seed=1))
    named = set(diagnosis["effects"]) | set(diagnosis["ambiguous_with"])
    assert {"instantaneous-elasticity", "baseline-offset"} <= named
    assert diagnosis["effects"][0] in {"instantaneous-elasticity", "baseline-offset"}


def test_clean_data_gives_no_effect_in_95_percent_of_200_replicates():
    clean = 0
    for seed in range(200):
        diagnosis, _ = _diagnose(creep_test(PAPER, noise=2e-6, seed=30_000 + seed))
        clean += diagnosis["effects"] == []
    assert clean >= 190, clean


def test_a_disturbance_outside_the_catalogue_is_unexplained():
    test = creep_test(PAPER, seed=5)
    x = test.x + 15e-6 * np.sin(2 * np.pi * test.t / 20.0)  # a 20 s periodic disturbance
    periodic = CreepTest(t=test.t, x=x, force=test.force, step_load=True, source=test.source,
                         sha256="synthetic", specimen_height=0.012, specimen_diameter=0.010)
    diagnosis, _ = _diagnose(periodic)
    assert diagnosis["structured"] and diagnosis["effects"] == ["unexplained"]


def test_shipped_specimens_with_undeclared_effects(data_dir):
    import importlib.util

    spec = importlib.util.spec_from_file_location("make_data",
                                                  data_dir.parent / "tools" / "make_data.py")
    make_data = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(make_data)
    for sample, (effect, _) in make_data.SPECIMENS.items():
        diagnosis, _ = _diagnose(read_creep_csv(data_dir / "creep" / f"{sample}.csv"))
        named = set(diagnosis["effects"]) | set(diagnosis["ambiguous_with"])
        if effect is None:
            assert diagnosis["effects"] == [], sample
        else:
            assert effect in named and diagnosis["effects"][0] == effect, (sample, diagnosis)


# --- friction ---------------------------------------------------------------------------

def _friction(**kwargs):
    from peachcal.lab.diagnose import diagnose_friction
    from peachcal.lab.synthetic import friction_test

    return diagnose_friction([friction_test(**kwargs)])


@pytest.mark.parametrize(("kwargs", "effect"), [
    ({"offset": 0.4}, "constant-offset"),
    ({"mu_slope": 0.01}, "load-dependent-friction"),
])
def test_undeclared_friction_effects_are_named(kwargs, effect):
    for seed in range(5):
        diagnosis, _ = _friction(noise=0.05, seed=seed, **kwargs)
        assert diagnosis["effects"] == [effect], (seed, diagnosis)
        assert diagnosis["after"]["rmse"] < diagnosis["before"]["rmse"]
    offset = diagnosis["added_parameters"].get("offset_N")
    if effect == "constant-offset":
        assert offset["value"] == pytest.approx(0.4, abs=4 * offset["stderr"])


def test_clean_friction_data_gives_no_effect_in_95_percent_of_200_replicates():
    clean = sum(_friction(noise=0.05, seed=40_000 + s)[0]["effects"] == [] for s in range(200))
    assert clean >= 190, clean


def test_shipped_friction_file_is_clean(data_dir):
    from peachcal.lab.diagnose import diagnose_friction
    from peachcal.lab.load import read_friction_csv

    diagnosis, _ = diagnose_friction([read_friction_csv(data_dir / "friction" /
                                                        "shear_box.csv")])
    assert diagnosis["effects"] == []


# --- across load levels -----------------------------------------------------------------

def _load_series(stiffening, seed):
    from peachcal.lab.fit import fit_creep

    rng = np.random.default_rng(seed)
    fits = []
    for i, force in enumerate((1.0, 1.5, 2.0, 2.5, 3.0, 3.5)):
        k = 1044.0 * (1 + stiffening * (force - 2.25)) * rng.lognormal(0, 0.05)
        fits.append(fit_creep(creep_test({"k": k, "b": k * 37.1}, force=force,
                                          seed=seed * 10 + i), "kv"))
    return fits


def test_nonlinear_stiffness_across_load_levels():
    from peachcal.lab.diagnose import diagnose_load_levels

    found = diagnose_load_levels(_load_series(0.2, seed=1))
    assert found["effects"] == ["nonlinear-stiffness"]
    assert found["added_parameters"]["dk_dF"]["value"] == pytest.approx(0.2 * 1044, rel=0.3)
    assert found["after"]["rmse_k"] < found["before"]["rmse_k"]
    clean = sum(diagnose_load_levels(_load_series(0.0, seed=s))["effects"] == []
                for s in range(20))
    assert clean >= 19


def test_one_load_level_says_nothing():
    from peachcal.lab.diagnose import diagnose_load_levels
    from peachcal.lab.fit import fit_creep

    fits = [fit_creep(creep_test(PAPER, seed=s), "kv") for s in range(3)]
    assert diagnose_load_levels(fits) is None
