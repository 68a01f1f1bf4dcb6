"""Fits recover known truth, and their standard errors are honest (coverage)."""

import warnings

import numpy as np
import pytest

from peachcal.errors import PeachcalWarning
from peachcal.lab.fit import fit_creep, fit_friction
from peachcal.lab.load import read_creep_csv
from peachcal.lab.synthetic import creep_test, friction_test

PAPER = {"k": 1044.0, "b": 38750.0}
N_REPLICATES = 200


def _quiet(fn, *args, **kwargs):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", PeachcalWarning)
        return fn(*args, **kwargs)


def test_kv_recovers_k_and_b_within_one_percent():
    worst = {"k": 0.0, "b": 0.0}
    for seed in range(20):
        fit = fit_creep(creep_test(PAPER, noise=2e-6, seed=seed), "kv")
        for name in worst:
            worst[name] = max(worst[name], abs(fit.parameters[name].value / PAPER[name] - 1))
        assert fit.converged
    assert worst["k"] < 0.01 and worst["b"] < 0.01


def _coverage(estimates, errors, truth):
    inside = np.abs(np.asarray(estimates) - truth) <= 1.96 * np.asarray(errors)
    return inside.mean()


def test_kv_standard_errors_are_honest_over_200_replicates():
    k, b, sk, sb = [], [], [], []
    for seed in range(N_REPLICATES):
        fit = fit_creep(creep_test(PAPER, noise=2e-6, seed=10_000 + seed), "kv")
        k.append(fit.parameters["k"].value)
        b.append(fit.parameters["b"].value)
        sk.append(fit.parameters["k"].stderr)
        sb.append(fit.parameters["b"].stderr)
    cov_k, cov_b = _coverage(k, sk, PAPER["k"]), _coverage(b, sb, PAPER["b"])
    assert 0.90 <= cov_k <= 0.98, cov_k
    assert 0.90 <= cov_b <= 0.98, cov_b
    # the reported stderr also matches the spread of the estimates
    assert np.std(k, ddof=1) / np.mean(sk) == pytest.approx(1.0, abs=0.15)


def test_mu_standard_error_is_honest_over_200_replicates():
    mu, s, inside_ci = [], [], 0
    for seed in range(N_REPLICATES):
        fit = fit_friction([friction_test(mu=0.512, noise=0.05, seed=20_000 + seed)])
        mu.append(fit.mu.value)
        s.append(fit.mu.stderr)
        lo, hi = fit.mu_ci95
        inside_ci += lo <= 0.512 <= hi
    assert 0.90 <= _coverage(mu, s, 0.512) <= 0.98
    assert 0.90 <= inside_ci / N_REPLICATES <= 0.98


@pytest.mark.parametrize(("model", "truth"), [
    ("kv-instant", {"k_inst": 6000.0, "k": 1044.0, "b": 38750.0}),
    ("burgers", {"k": 1044.0, "b": 38750.0, "b_flow": 3.9e6}),
    ("kv2", {"k": 2000.0, "b": 16000.0, "k2": 2000.0, "b2": 160000.0}),
])
def test_richer_models_recover_their_own_parameters(model, truth):
    for seed in range(5):
        fit = fit_creep(creep_test(truth, model=model, noise=2e-6, seed=seed), model)
        assert fit.converged
        for name, value in truth.items():
            p = fit.parameters[name]
            assert p.value == pytest.approx(value, rel=0.02), name
            assert abs(p.value - value) < 5 * p.stderr, name
        assert not fit.residual_tests["structured"]


def test_kv2_orders_its_elements_by_retardation_time():
    truth = {"k": 2000.0, "b": 160000.0, "k2": 2000.0, "b2": 16000.0}  # slow one first
    fit = fit_creep(creep_test(truth, model="kv2", seed=3), "kv2")
    assert fit.parameters["t_rel"].value == pytest.approx(8.0, rel=0.02)
    assert fit.parameters["t_rel2"].value == pytest.approx(80.0, rel=0.02)


def test_history_fit_uses_baseline_and_recovery():
    test = creep_test(PAPER, baseline=10.0, recovery=120.0, ramp=2.0, seed=4)
    assert not test.step_load
    fit = fit_creep(test, "kv")
    assert fit.parameters["k"].value == pytest.approx(1044.0, rel=0.002)
    assert fit.parameters["b"].value == pytest.approx(38750.0, rel=0.002)
    assert not fit.residual_tests["structured"]


def test_undeclared_ramp_leaves_a_structured_residual():
    fit = fit_creep(creep_test(PAPER, ramp=4.0, declare_step=True, seed=5), "kv")
    assert fit.residual_tests["structured"]


def test_moduli_from_specimen_geometry():
    fit = fit_creep(creep_test(PAPER, seed=6), "kv")
    area = np.pi * 0.010**2 / 4
    assert fit.moduli["E"].value == pytest.approx(fit.parameters["k"].value * 0.012 / area)
    assert fit.moduli["eta"].unit == "Pa s"
    assert fit.moduli["E"].stderr == pytest.approx(fit.parameters["k"].stderr * 0.012 / area)


def test_long_retardation_time_warns_unidentifiable():
    test = creep_test({"k": 1044.0, "b": 1044.0 * 400}, duration=100.0, seed=7)
    with pytest.warns(PeachcalWarning, match="not separately identifiable"):
        fit = fit_creep(test, "kv")
    assert any("identifiable" in w for w in fit.warnings)


def test_friction_offset_model_recovers_offset():
    test = friction_test(mu=0.5, offset=0.4, noise=0.02, seed=8)
    fit = fit_friction([test], "offset")
    assert fit.offset.value == pytest.approx(0.4, abs=4 * fit.offset.stderr)
    assert fit.mu.value == pytest.approx(0.5, abs=4 * fit.mu.stderr)
    plain = fit_friction([test], "coulomb")
    assert plain.mu.value > 0.5 and plain.statistics["aic"] > fit.statistics["aic"]


def test_shipped_friction_file_gives_the_papers_mu(data_dir):
    from peachcal.lab.load import read_friction_csv

    fit = fit_friction([read_friction_csv(data_dir / "friction" / "shear_box.csv")])
    lo, hi = fit.mu_ci95
    assert lo <= 0.512 <= hi


def test_shipped_creep_specimens_with_effects_leave_structure(data_dir):
    """The generator's truth (tools/make_data.py): the plain KV fit leaves a
    structured residual exactly where an effect was put."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("make_data",
                                                  data_dir.parent / "tools" / "make_data.py")
    make_data = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(make_data)
    for sample, (effect, _) in make_data.SPECIMENS.items():
        fit = _quiet(fit_creep, read_creep_csv(data_dir / "creep" / f"{sample}.csv"), "kv")
        assert fit.residual_tests["structured"] == (effect is not None), sample


def test_fit_converges_on_a_100k_point_curve():
    """Timed by benchmarks/bench_fit.py; here only correctness at that size."""
    test = creep_test(PAPER, duration=300.0, rate=100000 / 300.0, seed=9)
    assert len(test.t) >= 100_000
    assert fit_creep(test, "kv").converged


def test_residual_structure_ljung_box_is_statsmodels():
    from statsmodels.stats.diagnostic import acorr_ljungbox

    from peachcal.lab.fit import residual_structure

    r = np.random.default_rng(0).normal(size=2000)
    r[1:] += 0.08 * r[:-1]
    expected = acorr_ljungbox(r, lags=[10]).lb_pvalue.iloc[0]
    assert residual_structure(r)["ljung_box_p"] == pytest.approx(expected, rel=1e-9)


def test_non_convergence_is_reported_not_raised(monkeypatch):
    import lmfit

    import peachcal.lab.fit as fit_module

    real = lmfit.minimize

    def starved(*args, **kwargs):
        return real(*args, **{**kwargs, "max_nfev": 2})

    monkeypatch.setattr(fit_module.lmfit, "minimize", starved)
    test = creep_test(PAPER, seed=11)
    with pytest.warns(PeachcalWarning, match="did not converge"):
        fit = fit_creep(test, "kv")
    assert not fit.converged
