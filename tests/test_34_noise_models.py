"""The noise models of lab/noise.py beyond white and AR(1): AR(1) + white (arma11),
noise proportional to the signal (and proportional + absolute), the bound on the
correlation time that keeps a model's misfit from being called noise, and curves too
short to test (``structured`` null everywhere, plain least squares).

All data are synthetic: numpy.random.default_rng with the seeds below, the paper's KV
element (lab.synthetic.creep_test, k = 1044 N/m, b = 38750 N s/m, 2.5 N, 300 s at
10 Hz) with the noise added here. The rate checks (replicates, marked slow) measured at
these seeds:

=======================================================  ==========
check                                                    measured
=======================================================  ==========
white noise, 400 replicates: a model other than white    0.000
proportional + absolute noise, KV fit, 60 replicates:
  structured                                             0.000
  coverage of k, WLS stderr (white-noise stderr)         0.95 (0.93)
AR(1) + white noise, residual_structure, 200 replicates  0.015
=======================================================  ==========
"""

import dataclasses
import functools
import json
import warnings

import lmfit
import numpy as np
import pytest

from peachcal.errors import PeachcalWarning
from peachcal.files import REASON_SUFFIX
from peachcal.lab import noise
from peachcal.lab.diagnose import diagnose_creep
from peachcal.lab.fit import fit_creep, residual_structure
from peachcal.lab.synthetic import ar1_noise, creep_test

SD = 2e-6  # sd of the white sensor noise [m]
N = 3000
T = np.arange(N) * 0.1  # 300 s at 10 Hz
# a creep-like signal [m] for the proportional models: 0 -> 2.4 mm
SIGNAL = 2.4e-3 * (1 - np.exp(-T / 37.1))
RELATIVE, ABSOLUTE = 2e-3, 5e-7  # proportional noise: sd = ABSOLUTE + RELATIVE |x|
N_REPLICATES = 60


def _arma(n, phi, ar_sd, white_sd, rng):
    """AR(1) of marginal sd ``ar_sd`` plus independent white noise of sd ``white_sd``."""
    return ar1_noise(n, phi, ar_sd, rng) + rng.normal(0.0, white_sd, n)


def _fit(test, model="kv"):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", PeachcalWarning)
        return fit_creep(test, model)


def _proportional_test(seed):
    """The paper's KV curve (synthetic.creep_test, noiseless) with proportional +
    absolute noise, sd = ABSOLUTE + RELATIVE |x|, seeded."""
    clean = creep_test(noise=0.0, seed=seed)
    rng = np.random.default_rng(seed)
    sd = ABSOLUTE + RELATIVE * np.abs(clean.x)
    return dataclasses.replace(clean, x=clean.x + sd * rng.normal(0.0, 1.0, clean.x.size))


# --- each model recovered ---------------------------------------------------------------

def test_white_noise_is_white_with_its_sd():
    e = np.random.default_rng(1).normal(0.0, SD, N)
    result = noise.estimate_noise(e, T, signal=SIGNAL)
    assert result["model"] == "white"
    assert result["sigma"] == pytest.approx(SD, rel=0.05)
    assert set(result["bic"]) == {"white", "ar1", "proportional", "proportional-absolute"}


def test_ar1_recovered_and_tau_bounded():
    e = ar1_noise(N, 0.8, SD, np.random.default_rng(2))
    result = noise.estimate_noise(e, T, signal=SIGNAL)
    assert result["model"] == "ar1"
    assert result["phi"] == pytest.approx(0.8, abs=0.03)
    assert result["tau_max_s"] == pytest.approx(noise.AR1_TAU_SHARE * T[-1])
    assert result["parameters"]["tau_s"] == pytest.approx(-0.1 / np.log(0.8), rel=0.15)


def test_arma11_recovered():
    """AR(1) phi 0.95 of sd 2 um plus white noise of 2 um: the AR(1) alone fits it with
    a smaller phi; arma11 separates the two parts."""
    e = _arma(N, 0.95, SD, SD, np.random.default_rng(3))
    result = noise.estimate_noise(e, T)
    assert result["model"] == "arma11"
    p = result["parameters"]
    assert p["phi"] == pytest.approx(0.95, abs=0.02)
    assert p["ar_sd"] == pytest.approx(SD, rel=0.25)
    assert p["white_sd"] == pytest.approx(SD, rel=0.15)
    assert p["theta"] < 0


def test_arma11_is_not_tried_on_log_spaced_times():
    t = np.geomspace(0.1, 1000.0, 300)
    e = _arma(t.size, 0.9, SD, SD, np.random.default_rng(4))
    assert "arma11" not in noise.estimate_noise(e, t)["bic"]


def test_proportional_recovered():
    rng = np.random.default_rng(5)
    e = RELATIVE * SIGNAL * rng.normal(0.0, 1.0, N)
    result = noise.estimate_noise(e, T, signal=SIGNAL)
    assert result["model"] == "proportional"
    assert result["parameters"]["relative_sd"] == pytest.approx(RELATIVE, rel=0.05)


def test_proportional_absolute_recovered():
    rng = np.random.default_rng(6)
    e = (ABSOLUTE + RELATIVE * SIGNAL) * rng.normal(0.0, 1.0, N)
    result = noise.estimate_noise(e, T, signal=SIGNAL)
    assert result["model"] == "proportional-absolute"
    assert result["parameters"]["relative_sd"] == pytest.approx(RELATIVE, rel=0.1)
    assert result["parameters"]["absolute_sd"] == pytest.approx(ABSOLUTE, rel=0.25)


def test_proportional_models_need_the_signal():
    e = (ABSOLUTE + RELATIVE * SIGNAL) * np.random.default_rng(7).normal(0.0, 1.0, N)
    assert "proportional" not in noise.estimate_noise(e, T)["bic"]


def test_standardized_noise_is_white_under_each_model():
    rng = np.random.default_rng(8)
    cases = [(_arma(N, 0.95, SD, SD, rng), None),
             ((ABSOLUTE + RELATIVE * SIGNAL) * rng.normal(0.0, 1.0, N), SIGNAL)]
    for e, signal in cases:
        model = noise.estimate_noise(e, T, signal=signal)
        u = noise.standardize(e, model, T, signal)
        assert abs(np.corrcoef(u[1:], u[:-1])[0, 1]) < 0.06
        third = N // 3  # one variance over the curve
        assert np.std(u[-third:]) / np.std(u[1:third]) == pytest.approx(1.0, abs=0.15)


# --- the chooser's false alarms and the structure test's size ----------------------------

@pytest.mark.slow
def test_white_noise_stays_white():
    """Target <= 1 % of white-noise residuals given another model (400 replicates)."""
    rng = np.random.default_rng(9)
    other = [noise.estimate_noise(rng.normal(0.0, SD, N), T, signal=SIGNAL)["model"]
             for _ in range(400)]
    assert np.mean([m != "white" for m in other]) <= 0.01


@pytest.mark.slow
def test_structure_test_holds_its_size_under_arma11_noise():
    """AR(1) + white noise is not structure: whitened by arma11 rather than called case
    (i) of the module docstring (which calls most such curves structured). Measured 0.015
    over 200 replicates (3 curves: twice the whitened Ljung–Box test, once the trend
    test); asserted <= 4 % so that five more curves whose p-values sit at the threshold
    may flip on another CPU's floating point without a verdict on the test."""
    rng = np.random.default_rng(10)
    calls = [residual_structure(_arma(N, 0.95, SD, SD, rng), T)["structured"]
             for _ in range(200)]
    assert np.mean(calls) <= 0.04


@functools.cache
def _proportional_fits():
    rows = []
    for seed in range(N_REPLICATES):
        fit = _fit(_proportional_test(60_000 + seed))
        k = fit.parameters["k"]
        white = fit.statistics["noise"].get("ols_stderr", {"k": k.stderr})["k"]
        rows.append((k.value, k.stderr, white, bool(fit.residual_tests["structured"]),
                     fit.statistics["noise"]["model"] in ("proportional",
                                                         "proportional-absolute")))
    return np.array(rows, dtype=float)


@pytest.mark.slow
def test_proportional_noise_is_not_structure_for_the_true_model():
    """Target <= 1 %: the KV fit of a KV curve under proportional + absolute noise is
    not called structured (the white tests on the raw residual call most of them so)."""
    rows = _proportional_fits()
    assert np.mean(rows[:, 3]) <= 0.02
    assert np.mean(rows[:, 4]) >= 0.9  # the noise is seen as proportional


@pytest.mark.slow
def test_wls_standard_errors_cover_under_proportional_noise():
    rows = _proportional_fits()
    coverage = np.mean(np.abs(rows[:, 0] - 1044.0) <= 1.96 * rows[:, 1])
    assert 0.88 <= coverage <= 0.99


def test_fit_records_the_proportional_noise_and_wls():
    fit = _fit(_proportional_test(61_000))
    block = fit.statistics["noise"]
    assert block["model"] == "proportional-absolute"
    assert block["stderr"] == "wls"
    assert block["parameters"]["relative_sd"] == pytest.approx(RELATIVE, rel=0.2)
    assert block["bic"] < fit.statistics["bic"]  # the likelihood under the noise is higher
    assert fit.residual_tests["test"] == "standardized"
    assert not fit.residual_tests["structured"]
    json.dumps(block)  # finite numbers and plain types only


# --- a misfit is not noise ---------------------------------------------------------------

def test_a_smooth_misfit_is_not_absorbed_by_the_bounded_ar1():
    """The issue's case: a KV fit missing a second, slow element of a creep-recovery
    curve on 260 log-spaced samples. Unbounded, the AR(1) took a correlation time of
    the whole test and called the misfit noise; bounded at 1/10 of the span it cannot,
    and the residual is structured."""
    t = np.geomspace(0.1, 600.0, 260)
    x = 1e-3 * ((1 - np.exp(-t / 5.0)) + 0.15 * (1 - np.exp(-t / 200.0)))
    kv = lmfit.Model(lambda t, a, tau: a * (1 - np.exp(-t / tau)))
    rng = np.random.default_rng(11)
    data = x + ar1_noise(t.size, 0.0, SD, rng)
    ols = kv.fit(data, t=t, a=1e-3, tau=5.0)
    residual = data - ols.best_fit
    result = residual_structure(residual, t)
    assert result["noise"]["tau_s"] <= noise.AR1_TAU_SHARE * (t[-1] - t[0]) * (1 + 1e-9)
    assert result["structured"]


def test_kv_fit_to_a_two_element_curve_is_structured_under_correlated_noise():
    test = creep_test({"k": 1044.0, "b": 38750.0, "k2": 5000.0, "b2": 5000.0 * 150.0},
                      model="kv2", seed=12, phi=0.8)
    fit = _fit(test)
    assert fit.residual_tests["structured"]
    assert fit.statistics["noise"]["stderr"] == "ols"  # a misfit: no GLS on it


# --- curves too short to test ------------------------------------------------------------

def _short_test():
    """The paper's KV curve sampled 20 times over 300 s (synthetic.creep_test), AR(1)
    noise phi 0.8, seed 13."""
    return creep_test(rate=19 / 300, seed=13, phi=0.8, noise=5e-6)


def test_a_short_curve_is_untested_everywhere_and_fitted_by_least_squares():
    test = _short_test()
    assert test.t.size == 20
    fit = _fit(test)
    tests = fit.residual_tests
    assert tests["structured"] is None
    assert tests["structured" + REASON_SUFFIX] == (
        "too short to test: 20 samples, the tests need at least 30")
    assert fit.statistics["noise"]["model"] == "white"
    assert fit.statistics["noise"]["stderr"] == "ols"
    assert "too short" in fit.statistics["noise"]["stderr" + REASON_SUFFIX]
    # plain least squares: the R^2 of lmfit's own KV fit of the same samples
    kv = lmfit.Model(lambda t, k, b: 2.5 / k * (1 - np.exp(-t * k / b)))
    ols = kv.fit(test.x, t=test.t, k=1000.0, b=40000.0)
    r2 = 1 - np.sum(ols.residual**2) / np.sum((test.x - test.x.mean()) ** 2)
    assert fit.statistics["r2"] == pytest.approx(r2, abs=1e-3)
    diagnosis, best = diagnose_creep(test, fit)
    assert diagnosis["structured"] is None
    assert diagnosis["structured" + REASON_SUFFIX] == tests["structured" + REASON_SUFFIX]
    assert diagnosis["effects"] == []
    assert best is fit


def test_a_short_curve_document_holds_null():
    from peachcal.lab.documents import creep_document

    fit = _fit(_short_test())
    fit.diagnosis, _ = diagnose_creep(fit.test, fit)
    doc = creep_document([fit])
    entry = doc if "diagnosis" in doc else doc["specimens"][0]
    assert entry["diagnosis"]["structured"] is None
    assert entry["diagnosis"]["effects"] == []
    json.dumps(doc, allow_nan=False, default=str)
