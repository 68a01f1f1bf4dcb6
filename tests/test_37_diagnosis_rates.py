"""Rates of the creep diagnosis on replicates of known truth, with margins: the false
alarms on clean curves, the Burgers body under every protocol and noise, single effects
under correlated noise. The same generator as benchmarks/bench_diagnosis.py
(lab.synthetic.diagnosis_case), on fewer replicates; the benchmark prints the full
matrix at 50 replicates per cell."""

import warnings

import pytest

from peachcal.errors import PeachcalWarning
from peachcal.lab.diagnose import diagnose_creep
from peachcal.lab.synthetic import DIAGNOSIS_PROTOCOLS, diagnosis_case

BURGERS = ("instantaneous-elasticity", "viscous-flow")


def _diagnose(effects, protocol, phi, seed):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", PeachcalWarning)
        diagnosis, _ = diagnose_creep(diagnosis_case(effects, protocol, phi, seed))
    return diagnosis


def _told(diagnosis, truth):
    """The truth is named, or reported as what this protocol cannot tell from the answer."""
    truth = sorted(truth)
    twins = [sorted(t["effects"]) for t in diagnosis["indistinguishable_with"]]
    return sorted(diagnosis["effects"]) == truth or truth in twins


@pytest.mark.parametrize("phi", [0.0, 0.8])
def test_clean_curves_raise_few_alarms_under_white_and_correlated_noise(phi):
    """Target 1 %: at most 2 alarms in 60 clean curves (20 per protocol)."""
    alarms = [(protocol, seed) for protocol in DIAGNOSIS_PROTOCOLS for seed in range(20)
              if _diagnose((), protocol, phi, seed)["effects"]]
    assert len(alarms) <= 2, alarms


@pytest.mark.parametrize("protocol", DIAGNOSIS_PROTOCOLS)
@pytest.mark.parametrize("phi", [0.0, 0.8])
def test_burgers_body_is_named_or_its_twin_reported(protocol, phi):
    misses = [seed for seed in range(3)
              if not _told(_diagnose(BURGERS, protocol, phi, seed), BURGERS)]
    assert len(misses) <= 1, misses


def test_single_effects_are_named_under_correlated_noise_on_creep_recovery():
    effects = ["instantaneous-elasticity", "viscous-flow", "second-retardation",
               "baseline-offset", "sensor-drift"]
    misses = [(effect, seed) for effect in effects for seed in range(2)
              if not _told(_diagnose((effect,), "creep-recovery", 0.8, seed), (effect,))]
    assert len(misses) <= 1, misses


def test_a_jump_the_model_lacks_is_structure_under_correlated_noise():
    """A load landing between two samples on a Burgers body: the KV fit's residual holds
    one innovation of hundreds of sigma, which the prewhitened Ljung-Box test alone does
    not see (the jump dominates its variance); the largest-innovation test does."""
    diagnosis = _diagnose(BURGERS, "baseline-step", 0.8, 1)
    assert diagnosis["structured"]
    assert diagnosis["effects"] == list(BURGERS)
