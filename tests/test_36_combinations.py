"""The creep diagnosis in combination: the Burgers body, and explanations that the
test's protocol cannot tell apart (indistinguishable_with, separate_by)."""

import warnings

import pytest

from peachcal.errors import PeachcalWarning
from peachcal.lab.catalogue import CHAINS
from peachcal.lab.creep import CREEP_MODELS, chain_elements, chain_model
from peachcal.lab.diagnose import NOT_MATERIAL, diagnose_creep
from peachcal.lab.synthetic import creep_test

PAPER = {"k": 1044.0, "b": 38750.0}
#: Mohsenin's four-element body, fruit-like: flow over 300 s is 20 % of F/k
BURGERS = {**PAPER, "k_inst": 5000.0, "b_flow": 300.0 * 1044.0 / 0.2}
BOTH = ["instantaneous-elasticity", "viscous-flow"]
KEYS = {"structured", "effects", "ambiguous_with", "indistinguishable_with", "before", "after",
        "candidates", "combinations"}


def _diagnose(test):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", PeachcalWarning)
        return diagnose_creep(test)


def _twin(diagnosis, effects):
    return next((e for e in diagnosis["indistinguishable_with"] if e["effects"] == effects),
                None)


def test_combined_chains_are_models():
    assert chain_model(True, 1, True) == "burgers4"
    assert [p.name for p in CREEP_MODELS["burgers4"].fitted] == ["k_inst", "k", "b", "b_flow"]
    for name in CHAINS:  # the series chains (the broad spectra are not chains)
        assert chain_model(*chain_elements(name)) == name


def test_burgers_body_under_a_declared_step_is_named_and_its_twin_reported():
    """A step with no baseline: KV + offset + drift is the same curve as the Burgers body;
    the material explanation is named and the sensor one reported, never dropped."""
    for seed in range(3):
        diagnosis, fit = _diagnose(creep_test(BURGERS, model="burgers4", seed=seed))
        assert diagnosis["effects"] == BOTH, (seed, diagnosis["effects"])
        assert fit.model.name == "burgers4"
        assert "instantaneous-elasticity+viscous-flow" in diagnosis["combinations"]
        twin = _twin(diagnosis, ["sensor-drift"])
        assert twin is not None, diagnosis["indistinguishable_with"]
        assert twin["separate_by"] == ("an unloaded baseline before the load, or a recovery "
                                       "phase after unloading")
        assert "sensor-drift" in diagnosis["ambiguous_with"]
        assert diagnosis["added_parameters"]["k_inst"]["value"] == pytest.approx(5000, rel=0.1)


def test_burgers_body_with_baseline_and_recovery_is_told_from_the_sensor():
    for seed in range(2):
        test = creep_test(BURGERS, model="burgers4", baseline=60.0, recovery=300.0,
                          declare_step=False, seed=seed)
        diagnosis, fit = _diagnose(test)
        assert diagnosis["effects"] == BOTH, (seed, diagnosis["effects"])
        for twin in diagnosis["indistinguishable_with"]:
            assert not set(twin["effects"]) & NOT_MATERIAL, twin
        assert not {"baseline-offset", "sensor-drift"} & set(diagnosis["ambiguous_with"])
        added = diagnosis["added_parameters"]
        assert added["k_inst"]["value"] == pytest.approx(5000, rel=0.05)
        assert added["b_flow"]["value"] == pytest.approx(BURGERS["b_flow"], rel=0.05)
        assert not fit.residual_tests["structured"]


def test_instant_and_offset_coincide_on_a_step_without_baseline():
    diagnosis, _ = _diagnose(creep_test({**PAPER, "k_inst": 6000.0}, model="kv-instant",
                                        seed=1))
    assert diagnosis["effects"] == ["instantaneous-elasticity"]  # material first
    twin = _twin(diagnosis, ["baseline-offset"])
    assert twin["separate_by"] == "an unloaded baseline before the load"
    assert twin["rms_difference_sd"] < 0.1


def test_flow_and_drift_coincide_without_recovery():
    diagnosis, _ = _diagnose(creep_test({**PAPER, "b_flow": 3.9e6}, model="burgers", seed=2))
    assert diagnosis["effects"] == ["viscous-flow"]
    assert _twin(diagnosis, ["sensor-drift"])["separate_by"] == (
        "a recovery phase after unloading")


def test_flow_with_an_offset_in_a_history_file_is_a_pair():
    for seed in range(2):
        test = creep_test({**PAPER, "b_flow": 3.9e6}, model="burgers", offset=80e-6,
                          baseline=20.0, recovery=150.0, seed=seed)
        diagnosis, _ = _diagnose(test)
        assert diagnosis["effects"] == ["viscous-flow", "baseline-offset"], diagnosis
        combination = diagnosis["combinations"]["viscous-flow+baseline-offset"]
        assert combination["bic_gain_over_parts"] >= 10 and combination["white"]


def test_clean_kv_curves_name_nothing_in_20_seeds():
    for seed in range(20):
        diagnosis, _ = _diagnose(creep_test(PAPER, noise=2e-6, seed=50_000 + seed))
        assert set(diagnosis) >= KEYS
        assert diagnosis["effects"] == [], (seed, diagnosis["effects"])
        assert diagnosis["indistinguishable_with"] == []


def test_a_3000_point_diagnosis_tries_the_pairs():
    """The time per diagnosis is the benchmark's (benchmarks/bench_diagnosis.py prints
    it); here only that the pairs are searched."""
    test = creep_test(BURGERS, model="burgers4", seed=7)
    assert len(test.t) >= 3000
    diagnosis, _ = _diagnose(test)
    assert len(diagnosis["combinations"]) >= 5


def test_the_joint_model_of_twins_is_singular_and_of_a_named_pair_is_not():
    from peachcal.lab.diagnose import SINGULAR_SHARE, UNIDENTIFIABLE_SD, joint_information

    diagnosis, _ = _diagnose(creep_test({**PAPER, "k_inst": 6000.0}, model="kv-instant",
                                        seed=1))
    joint = _twin(diagnosis, ["baseline-offset"])["joint"]
    assert joint["model"] == "kv-instant+offset"
    # exactly dependent columns: the verdict holds with a margin of 1e3 below the
    # threshold (round-off and the finite differences put them near 1e-10 on any CPU)
    assert joint["identifiability"] == "singular" and not joint["identifiable"]
    assert joint["singular_share"] < SINGULAR_SHARE / 1e3
    assert joint["weakest_sd"] is None and joint["weakest_sd_reason"].startswith("singular:")
    assert {"k_inst", "x0"} <= set(joint["weakest"])  # the spring trades for the offset
    test = creep_test(BURGERS, model="burgers4", baseline=60.0, recovery=300.0,
                      declare_step=False, seed=0)
    diagnosis, fit = _diagnose(test)
    assert diagnosis["effects"] == BOTH
    info = joint_information(fit, diagnosis["noise"])
    # identified with margins of 1e3 on both thresholds
    assert info["identifiability"] == "identified"
    assert info["weakest_sd"] < UNIDENTIFIABLE_SD / 1e3
    assert info["singular_share"] > SINGULAR_SHARE * 1e3


def test_the_projected_start_finds_two_retardation_times():
    """Variable projection (lab/projection.py) on a two-element curve: the start is
    already near the truth, and the fit from it lands on the truth."""
    from peachcal.lab.creep import CREEP_MODELS
    from peachcal.lab.fit import fit_creep
    from peachcal.lab.projection import projected_start

    truth = {**PAPER, "k2": 3 * 1044.0, "b2": 3 * 1044.0 * 150.0}
    test = creep_test(truth, model="kv2", seed=3)
    start = projected_start(CREEP_MODELS["kv2"], test, (), {"k": 1000.0, "duration": 300.0})
    for name in ("k", "k2"):
        assert start[name] == pytest.approx(truth[name], rel=0.1)
    fit = fit_creep(test, "kv2")
    assert fit.converged
    for name, value in truth.items():
        assert fit.parameters[name].value == pytest.approx(value, rel=0.05)


def test_a_population_at_one_load_level_says_nonlinear_stiffness_is_untested():
    from peachcal.lab.documents import creep_document
    from peachcal.lab.fit import fit_creep
    from peachcal.report.diagnosis import population_findings

    fits = [fit_creep(creep_test(PAPER, seed=s)) for s in range(3)]
    doc = creep_document(fits)
    (entry,) = doc["diagnosis"]["indistinguishable_with"]
    assert entry["effects"] == ["nonlinear-stiffness"]
    assert "second load level" in entry["separate_by"]
    assert "cannot be tested on one load level" in population_findings(doc["diagnosis"])
