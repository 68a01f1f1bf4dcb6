"""The residual diagnosis under correlated noise (lab/noise.py): OU / AR(1) noise is not
called structure, a missing effect still is, and the standard errors stay honest.

The rate checks (100 seeded replicates each, marked slow) measured, at the seeds below:

==========================  ==========  ===============  =====================  =======
noise, times                coverage k  (white stderr)   structured, clean      power
==========================  ==========  ===============  =====================  =======
white, 10 Hz                0.95        (0.95)           0.04 (old LB: 0.01)    1.00
AR(1) phi 0.8, 10 Hz        0.95        (0.53)           0.02 (old LB: 1.00)    1.00
white, log 0.1-1000 s       0.94        (0.94)           0.03 (old LB: 0.01)    1.00
OU tau 0.448 s, log         0.94        (0.94; b: 0.83)  0.00 (old LB: 1.00)    1.00
==========================  ==========  ===============  =====================  =======

"old LB" is the share of clean curves whose raw residual fails the Ljung–Box test
(p < 0.01): the old verdict. Power is the KV fit of a Burgers curve (flow 20 % of F/k
over 300 s). On log-spaced times most samples lie late, where dt >> tau, so the white
covariance of k is nearly right there; that of b (the rise, where samples are close) is
not (0.83 against 0.91 with GLS). On white noise the verdict is that of the raw runs and
Ljung–Box tests, replicate by replicate. The "structured, clean" column was measured
with each test at 0.01; the tests are now Bonferroni (each at 0.01 / the number of
tests), which halves those shares (benchmarks/bench_diagnosis.py measures the false
alarms at 1000 replicates per protocol).
"""

import functools
import warnings

import numpy as np
import pytest
from scipy.signal import lfilter

from peachcal.errors import PeachcalWarning
from peachcal.lab import noise
from peachcal.lab.creep import CREEP_MODELS, creep_response
from peachcal.lab.fit import fit_creep, information_criteria
from peachcal.lab.records import CreepTest
from peachcal.lab.synthetic import creep_test

PAPER = {"k": 1044.0, "b": 38750.0}
BURGERS = {**PAPER, "b_flow": 300.0 * PAPER["k"] / 0.2}  # flow: 20 % of F/k over 300 s
FORCE = 2.5
SD = 2e-6  # marginal sd of the noise [m]
PHI = 0.8  # lag-1 correlation at 10 Hz
TAU = -0.1 / np.log(PHI)  # the same noise in continuous time: 0.448 s
N_REPLICATES = 100


def _ar1(n, phi, sd, rng):
    """Stationary AR(1), marginal sd ``sd``."""
    z = rng.normal(0.0, sd * np.sqrt(1 - phi**2), n)
    e0 = rng.normal(0.0, sd)
    return lfilter([1.0], [1.0, -phi], z, zi=[phi * e0])[0]


def _ou(t, tau, sd, rng):
    """Ornstein–Uhlenbeck noise at times t (any spacing), marginal sd ``sd``."""
    rho = np.exp(-np.diff(t) / tau)
    z = rng.normal(0.0, 1.0, t.size)
    e = np.empty(t.size)
    e[0] = sd * z[0]
    for i in range(1, t.size):
        e[i] = rho[i - 1] * e[i - 1] + sd * np.sqrt(1 - rho[i - 1] ** 2) * z[i]
    return e


def _curve(params, model, seed, grid, correlated):
    """A step creep test: 300 s at 10 Hz (synthetic.creep_test, noise added here) or
    300 samples log-spaced over 0.1-1000 s; white or correlated noise of sd SD."""
    rng = np.random.default_rng(seed)
    if grid == "even":
        clean = creep_test(params, model=model, noise=0.0, seed=seed)
        t, x = clean.t, clean.x
        e = _ar1(t.size, PHI, SD, rng) if correlated else rng.normal(0.0, SD, t.size)
    else:
        t = np.geomspace(0.1, 1000.0, 300)
        x = FORCE * creep_response(CREEP_MODELS[model], params, t, FORCE, True) / FORCE
        e = _ou(t, TAU, SD, rng) if correlated else rng.normal(0.0, SD, t.size)
    return CreepTest(t=t, x=x + e, force=np.full(t.size, FORCE), step_load=True,
                     source="synthetic.csv", sha256="synthetic")


def _fit(test):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", PeachcalWarning)
        return fit_creep(test, "kv")


@functools.cache
def _clean_fits(grid, correlated):
    """Per replicate: (k, b, stderr k, stderr b, white stderr k, white stderr b,
    structured, raw Ljung–Box p, raw runs p)."""
    rows = []
    for seed in range(N_REPLICATES):
        fit = _fit(_curve(PAPER, "kv", 40_000 + seed, grid, correlated))
        k, b = fit.parameters["k"], fit.parameters["b"]
        white = fit.statistics["noise"].get("ols_stderr", {"k": k.stderr, "b": b.stderr})
        rows.append((k.value, b.value, k.stderr, b.stderr, white["k"], white["b"],
                     fit.residual_tests["structured"], fit.residual_tests["ljung_box_p"],
                     fit.residual_tests["runs_p"]))
    return np.array(rows, dtype=float)


@functools.cache
def _power(grid, correlated):
    return np.mean([bool(_fit(_curve(BURGERS, "burgers", 50_000 + seed, grid, correlated))
                         .residual_tests["structured"]) for seed in range(N_REPLICATES)])


def _coverage(values, errors, truth):
    return float(np.mean(np.abs(values - truth) <= 1.96 * errors))


# --- the rates (slow: 100 replicates each) ------------------------------------------------

@pytest.mark.slow
@pytest.mark.parametrize("grid", ["even", "log"])
def test_stderr_is_honest_under_correlated_noise(grid):
    """GLS coverage of k: 0.95 (10 Hz), 0.94 (log); white stderr 0.53 (10 Hz), b 0.83 (log)."""
    rows = _clean_fits(grid, True)
    coverage = _coverage(rows[:, 0], rows[:, 2], PAPER["k"])
    assert coverage >= 0.90, coverage
    if grid == "even":
        white = _coverage(rows[:, 0], rows[:, 4], PAPER["k"])
        assert white < 0.75, white  # the white-noise covariance would not be honest
    else:  # late samples are nearly independent: k's white stderr is near right, b's not
        gls_b = _coverage(rows[:, 1], rows[:, 3], PAPER["b"])
        white_b = _coverage(rows[:, 1], rows[:, 5], PAPER["b"])
        assert gls_b >= 0.88 and white_b < gls_b, (gls_b, white_b)


@pytest.mark.slow
@pytest.mark.parametrize("grid", ["even", "log"])
def test_correlated_noise_is_not_called_structure(grid):
    """Structured on clean curves: 2 % (10 Hz), 0 % (log); the old test: 100 % both."""
    rows = _clean_fits(grid, True)
    structured = rows[:, 6].astype(bool)
    assert np.sum(~structured) >= 0.95 * N_REPLICATES, structured.sum()
    assert np.mean(rows[:, 7] < 0.01) > 0.9  # the old Ljung–Box test flags them


@pytest.mark.slow
@pytest.mark.parametrize("grid", ["even", "log"])
def test_missing_flow_is_structure_under_correlated_noise(grid):
    """Power (KV fit of a Burgers curve): 1.00 (10 Hz), 1.00 (log)."""
    assert _power(grid, True) >= 0.90


@pytest.mark.slow
@pytest.mark.parametrize("grid", ["even", "log"])
def test_white_noise_rates_stay(grid):
    """White noise: the raw tests' verdicts exactly (Bonferroni); power 1.00; coverage
    of k 0.95 / 0.94, no GLS."""
    rows = _clean_fits(grid, False)
    # the raw runs and Ljung-Box tests decide, Bonferroni (each at STRUCTURE_ALPHA / 2)
    raw = np.minimum(rows[:, 7], rows[:, 8]) < 0.0025
    np.testing.assert_array_equal(rows[:, 6].astype(bool), raw)
    assert np.sum(~rows[:, 6].astype(bool)) >= 0.95 * N_REPLICATES
    assert _power(grid, False) >= 0.90
    assert 0.90 <= _coverage(rows[:, 0], rows[:, 2], PAPER["k"]) <= 0.98
    # white noise keeps the least-squares fit: GLS only where the LR test errs (0.1 %)
    assert np.sum(rows[:, 2] != rows[:, 4]) <= 2


# --- the pieces (fast) --------------------------------------------------------------------

def test_estimate_noise_recovers_phi_and_tau():
    rng = np.random.default_rng(1)
    ar1 = noise.estimate_noise(_ar1(3000, PHI, SD, rng), np.arange(3000) * 0.1)
    assert ar1["model"] == "ar1" and ar1["even"]
    assert ar1["phi"] == pytest.approx(PHI, abs=0.03)
    assert ar1["tau_s"] == pytest.approx(TAU, rel=0.15)
    assert ar1["sigma"] == pytest.approx(SD, rel=0.1)
    t = np.geomspace(0.1, 1000.0, 300)
    ou = noise.estimate_noise(_ou(t, TAU, SD, rng), t)
    assert ou["model"] == "ar1" and not ou["even"]
    assert ou["tau_s"] == pytest.approx(TAU, rel=0.3)
    white = noise.estimate_noise(rng.normal(0.0, SD, 3000), np.arange(3000) * 0.1)
    assert white["model"] == "white" and white["p_value"] > 0.01


def test_prewhitening_gives_white_innovations_on_any_grid():
    rng = np.random.default_rng(2)
    t = np.geomspace(0.1, 1000.0, 2000)
    e = _ou(t, TAU, SD, rng)
    phi = noise.estimate_noise(e, t)["phi"]
    raw = noise.residual_structure(e, t, noise={"model": "white"})
    assert raw["structured"]  # the old test: correlated, so "structured"
    u = noise.prewhiten(e, t, phi)
    assert np.std(u) == pytest.approx(SD, rel=0.1)
    assert not noise.residual_structure(u, t, noise={"model": "white"})["structured"]
    assert noise.prewhiten(e, t, 0.0) is not None
    np.testing.assert_array_equal(noise.prewhiten(e, t, 0.0), e)


def test_repeated_time_stamps_stay_finite():
    rng = np.random.default_rng(3)
    t = np.repeat(np.arange(500) * 0.1, 2)  # every stamp twice
    e = _ar1(t.size, PHI, SD, rng)
    result = noise.residual_structure(e, t)
    assert result["structured"] is not None
    assert np.all(np.isfinite(noise.prewhiten(e, t, result["noise"]["phi"])))


def test_a_smooth_misfit_survives_prewhitening():
    """A smooth bump of 1.5 sd under AR(1) noise: the raw tests say only "correlated",
    the trend test sees the bump."""
    rng = np.random.default_rng(4)
    t = np.arange(3000) * 0.1
    e = _ar1(t.size, PHI, SD, rng)
    bump = 1.5 * SD * np.exp(-(((t - 150.0) / 30.0) ** 2))
    assert not noise.residual_structure(e, t)["structured"]
    found = noise.residual_structure(e + bump, t)
    assert found["structured"] and found["test"] == "prewhitened"
    assert found["trend_p"] < 1e-3


def test_white_noise_keeps_the_old_verdict_and_keys():
    rng = np.random.default_rng(5)
    r = rng.normal(size=2000)
    out = noise.residual_structure(r, None)
    assert out["test"] == "raw" and out["noise"]["model"] == "white"
    assert out["structured"] == (min(out["runs_p"], out["ljung_box_p"]) < 0.0025)
    assert {"structured", "runs_p", "ljung_box_p", "noise", "whitened_runs_p",
            "whitened_ljung_box_p", "trend_p"} <= set(out)
    assert noise.residual_structure(r[:20])["structured"] is None


def test_fit_records_the_noise_and_the_stderr_method():
    correlated = _fit(_curve(PAPER, "kv", 6, "even", True))
    info = correlated.statistics["noise"]
    assert info["model"] == "ar1" and info["stderr"] == "gls"
    assert info["phi"] == pytest.approx(PHI, abs=0.05)
    # GLS stderr of k against the white one: about sqrt((1 + phi) / (1 - phi)) = 3
    assert 2.0 < correlated.parameters["k"].stderr / info["ols_stderr"]["k"] < 4.5
    assert correlated.residual_tests["noise"]["model"] == "ar1"
    white = _fit(creep_test(PAPER, seed=6))
    assert white.statistics["noise"]["model"] == "white"
    assert white.statistics["noise"]["stderr"] == "ols"
    assert "ols_stderr" not in white.statistics["noise"]


def test_information_criteria_reduce_to_the_white_formula():
    assert information_criteria(2.0, 100, 3, 0.0) == information_criteria(2.0, 100, 3)
    aic, _ = information_criteria(2.0, 100, 3, -10.0)
    assert aic == pytest.approx(information_criteria(2.0, 100, 3)[0] - 10.0)
    assert noise.ar1_log_det(np.arange(10.0), 10, 0.0) == 0.0
    assert noise.ar1_log_det(None, 10, 0.5) == pytest.approx(9 * np.log(0.75))


def test_runs_test_is_statsmodels():
    from statsmodels.sandbox.stats.runs import runstest_1samp

    rng = np.random.default_rng(7)
    for n in (30, 49, 50, 3001):
        x = rng.normal(size=n) + 0.2
        x[1:] += 0.5 * x[:-1]
        assert noise._runs_test(x) == pytest.approx(runstest_1samp(x, cutoff=0.0)[1], rel=1e-12)
