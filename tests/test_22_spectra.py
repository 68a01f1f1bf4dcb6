"""Broad retardation spectra (lab/spectrum.py, lab/fractional.py): the Prony series with
its modes chosen by the BIC, the fractional models and their Mittag-Leffler function,
through fit_creep, the command line and the DEM mapping. Every curve is synthetic
(lab/synthetic.creep_test, seeded)."""

import json
import math
import warnings

import mpmath
import numpy as np
import pytest
from click.testing import CliRunner

from peachcal.calibrate import _creep_target, calibrate_dem, dem_sections
from peachcal.cli import main
from peachcal.errors import InputError, PeachcalWarning
from peachcal.lab.catalogue import SPECTRA
from peachcal.lab.creep import CREEP_MODELS, creep_compliance, creep_response, model_for
from peachcal.lab.documents import creep_document
from peachcal.lab.fit import fit_creep
from peachcal.lab.fractional import FRACTIONAL_MODELS, mittag_leffler
from peachcal.lab.spectrum import (
    FRACTIONAL_DEM_CHAINS,
    dem_approximation,
    dem_target,
    fit_fractional,
    fit_spectrum,
)
from peachcal.lab.synthetic import creep_test, write_creep_csv
from peachcal.params import as_params

#: a creep–recovery protocol: 10 s unloaded, 300 s under load, 300 s of recovery
RECOVERY = {"baseline": 10.0, "recovery": 300.0, "declare_step": False}


def _quiet(call, *args, **kwargs):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", PeachcalWarning)
        return call(*args, **kwargs)


def _modes(fit):
    """[(k, t_rel), ...] of a Prony fit, fastest first."""
    p = fit.parameters
    return [(p[k].value, p[b].value / p[k].value) for k, b in fit.model.kv_pairs]


def _truth_modes(params):
    n = sum(1 for name in params if name.startswith("k") and name != "k_inst")
    names = [("k", "b")] + [(f"k{i}", f"b{i}") for i in range(2, n + 1)]
    return [(params[k], params[b] / params[k]) for k, b in names]


def test_prony_recovers_a_seeded_three_mode_curve():
    truth = SPECTRA["prony"].example  # modes of 2, 20 and 200 s
    test = creep_test(truth, model="prony", seed=1, rate=5.0)
    fit = _quiet(fit_spectrum, test, flow=False)
    assert fit.model.name == "prony" and fit.converged
    assert len(fit.model.kv_pairs) == 3 and fit.model.instant is None  # BIC's choice
    assert fit.statistics["modes"] == 3
    bic = fit.statistics["bic_by_modes"]
    assert min(bic, key=bic.get) == "3" and {"1", "2", "4"} <= set(bic)
    for (k, tau), (k_true, tau_true) in zip(_modes(fit), _truth_modes(truth), strict=True):
        assert k == pytest.approx(k_true, rel=0.03) and tau == pytest.approx(tau_true, rel=0.03)
    assert not fit.residual_tests["structured"]


def test_prony_flow_recovers_the_viscosity_on_a_creep_recovery_curve():
    truth = SPECTRA["prony-flow"].example
    test = creep_test(truth, model="prony-flow", seed=2, rate=2.0, **RECOVERY)
    fit = _quiet(fit_spectrum, test, flow=True)
    assert fit.converged and len(fit.model.kv_pairs) == 3
    assert fit.parameters["b_flow"].value == pytest.approx(truth["b_flow"], rel=0.02)
    for (k, tau), (k_true, tau_true) in zip(_modes(fit), _truth_modes(truth), strict=True):
        assert k == pytest.approx(k_true, rel=0.05) and tau == pytest.approx(tau_true, rel=0.05)


def test_the_evidence_keeps_a_free_spring_and_two_modes_where_the_curve_has_them():
    truth = {"k_inst": 4000.0, "k": 2000.0, "b": 2000.0 * 5.0, "k2": 1500.0,
             "b2": 1500.0 * 80.0}
    test = creep_test(truth, model="prony", seed=3, rate=2.0)
    fit = _quiet(fit_spectrum, test)
    assert len(fit.model.kv_pairs) == 2 and fit.model.instant == "k_inst"
    assert fit.parameters["k_inst"].value == pytest.approx(4000.0, rel=0.05)


def test_a_prony_series_with_flow_fits_a_power_law_creep_to_the_noise():
    """A broad spectrum (a fractional Burgers body, alpha = 0.35, over 600 s): the
    two-element chain leaves structure ~10x the noise; the evidence-chosen Prony series
    with flow, and the fractional model itself, fit it to the noise."""
    truth = {"k_inst": 8000.0, "k": 1044.0, "tau_alpha": 30.0, "alpha": 0.35,
             "b_flow": 6.0e6}
    test = creep_test(truth, model="fractional-burgers", seed=11, rate=2.0, duration=600.0,
                      noise=1e-6)
    chain = _quiet(fit_creep, test, "kv2-burgers4")
    prony = _quiet(fit_spectrum, test, flow=True)
    fractional = _quiet(fit_fractional, test, "burgers")
    assert chain.residual_tests["structured"] and chain.statistics["rmse"] > 5e-6
    for fit in (prony, fractional):
        assert fit.converged and not fit.residual_tests["structured"]
        assert fit.statistics["rmse"] < 1.05e-6
    assert prony.statistics["modes"] >= 4 and prony.model.instant == "k_inst"
    assert fractional.parameters["alpha"].value == pytest.approx(0.35, rel=0.02)


def _ml_talbot(alpha, x):
    """E_alpha(-x) by mpmath's Talbot inversion of its Laplace transform."""
    mpmath.mp.dps = 30
    t = mpmath.mpf(x) ** (1 / mpmath.mpf(alpha))
    return float(mpmath.invertlaplace(lambda s: s ** (alpha - 1) / (s ** alpha + 1), t,
                                      method="talbot"))


def _ml_series(alpha, x):
    """E_alpha(-x) by its power series at 60 digits (small x only)."""
    mpmath.mp.dps = 60
    z, total, n = -mpmath.mpf(x), mpmath.mpf(0), 0
    while True:
        term = z ** n / mpmath.gamma(alpha * n + 1)
        total += term
        if n > 5 and abs(term) < mpmath.mpf(10) ** -30:
            return float(total)
        n += 1


@pytest.mark.parametrize("alpha", [0.1, 0.3, 0.5, 0.8, 0.95])
def test_mittag_leffler_of_the_spectrum_matches_mpmath(alpha):
    ratio = np.geomspace(1e-4, 1e4, 9)  # t / tau_alpha
    x = ratio ** alpha
    reference = np.array([_ml_talbot(alpha, v) for v in x])
    small = ratio <= 10.0  # the series' terms grow to about exp(t / tau_alpha)
    series = np.array([_ml_series(alpha, v) for v in x[small]])
    np.testing.assert_allclose(series, reference[small], rtol=1e-9)
    # the fractional KV compliance, 1 - E, to 1e-6 relative
    np.testing.assert_allclose(1 - mittag_leffler(alpha, x), 1 - reference, rtol=1e-6)
    model = FRACTIONAL_MODELS["fractional-kv"]
    j = creep_compliance(model, {"k": 2.0, "tau_alpha": 3.0, "alpha": alpha}, 3.0 * ratio)
    np.testing.assert_allclose(j, (1 - reference) / 2.0, rtol=1e-6)


def test_springpot_models_are_their_closed_forms_under_a_step_and_a_history():
    t = np.linspace(0.0, 300.0, 301)
    p = {"c_alpha": 5000.0, "alpha": 0.35, "k_inst": 3000.0, "tau_alpha": 20.0}
    springpot = creep_compliance(CREEP_MODELS["springpot"], p, t)
    np.testing.assert_allclose(springpot, t ** 0.35 / (5000.0 * math.gamma(1.35)), rtol=1e-12)
    maxwell = creep_compliance(CREEP_MODELS["fractional-maxwell"], p, t)
    np.testing.assert_allclose(maxwell, (1 + (t / 20.0) ** 0.35 / math.gamma(1.35)) / 3000.0,
                               rtol=1e-12)
    # a ramp then hold: the history over the discretized spectrum against the
    # superposition of the closed form, integral of J(t - s) dF(s) over the ramp
    ramp = 5.0
    force = 2.5 * np.clip(t / ramp, 0, 1)
    x = creep_response(CREEP_MODELS["springpot"], p, t, force, False)
    s = np.linspace(0.0, ramp, 4001)[:, None]
    lag = np.clip(t[None, :] - s, 0.0, None)
    exact = np.trapezoid((2.5 / ramp) * lag ** 0.35 / (5000.0 * math.gamma(1.35)),
                         s[:, 0], axis=0)
    late = t > 2 * ramp
    np.testing.assert_allclose(x[late], exact[late], rtol=1e-5)


def test_fractional_kv_curve_recovered():
    truth = SPECTRA["fractional-kv"].example
    test = creep_test(truth, model="fractional-kv", seed=4, rate=2.0)
    fit = _quiet(fit_fractional, test, "kv")
    assert fit.model.name == "fractional-kv" and fit.converged
    assert fit.parameters["alpha"].value == pytest.approx(truth["alpha"], rel=0.02)
    assert fit.parameters["k"].value == pytest.approx(truth["k"], rel=0.02)
    assert fit.parameters["tau_alpha"].value == pytest.approx(truth["tau_alpha"], rel=0.05)
    # the truth within about three standard errors
    se = fit.parameters["alpha"].stderr
    assert se and abs(fit.parameters["alpha"].value - truth["alpha"]) < 4 * se


@pytest.mark.parametrize("name", ["springpot", "fractional-maxwell", "fractional-burgers"])
def test_each_fractional_model_through_fit_creep(name):
    truth = SPECTRA[name].example
    test = creep_test(truth, model=name, seed=5, rate=2.0)
    fit = _quiet(fit_creep, test, name)
    assert fit.model.name == name and fit.converged
    assert not fit.residual_tests["structured"]
    for parameter, value in truth.items():
        assert fit.parameters[parameter].value == pytest.approx(value, rel=0.05), parameter


def test_fit_fractional_refuses_an_unknown_kind():
    test = creep_test(seed=0, rate=1.0)
    with pytest.raises(InputError, match="unknown fractional model"):
        fit_fractional(test, "kv2")


def test_synthetic_spectra_are_seeded():
    a = creep_test(model="fractional-kv", seed=7, rate=1.0)
    b = creep_test(model="fractional-kv", seed=7, rate=1.0)
    c = creep_test(model="fractional-kv", seed=8, rate=1.0)
    assert np.array_equal(a.x, b.x) and not np.array_equal(a.x, c.x)
    assert a.metadata == {"source": "synthetic", "seed": 7}
    assert model_for("prony", SPECTRA["prony"].example).kv_pairs == (
        ("k", "b"), ("k2", "b2"), ("k3", "b3"))


@pytest.mark.parametrize("name", ["prony"])  # the CLI diagnoses every curve: ~8 s each
def test_fit_creep_command_line_for_a_spectrum(tmp_path, name):
    path = tmp_path / "s.csv"
    write_creep_csv(path, creep_test(model=name, seed=6, rate=0.5))
    r = CliRunner().invoke(main, ["fit-creep", str(path), "--model", name, "--json"])
    assert r.exit_code == 0, r.output
    doc = json.loads(r.stdout)
    assert doc["model"] == name
    wanted = {"k3", "t_rel3"} if name == "prony" else {"alpha", "tau_alpha", "k"}
    assert wanted <= set(doc["parameters"])
    assert doc["parameters"]["k"]["unit"] == "N/m"


def _document(name, truth, **protocol):
    fit = _quiet(fit_creep, creep_test(truth, model=name, seed=1, rate=1.0, **protocol), name)
    return {"creep": creep_document([fit])}, fit


def test_dem_mapping_of_a_prony_series():
    # two modes: the kv2 chain, exactly
    two = {"k": 2000.0, "b": 16000.0, "k2": 2000.0, "b2": 160000.0}
    doc, fit = _document("prony", two)
    chain, p = _creep_target(as_params(doc).creep, 300.0)
    assert chain.name == "kv2" and p == {n: fit.parameters[n].value for n in p}
    # three modes: the two-element chain fitted to its J(t), with a warning of the error
    three = SPECTRA["prony-flow"].example
    with pytest.warns(PeachcalWarning, match=r"mapped onto kv2-flow .* RMSE"):
        chain, p = dem_target("prony-flow", three, 300.0)
    assert chain.name == "kv2-flow" and p["b"] / p["k"] < p["b2"] / p["k2"]
    t = np.linspace(0.0, 300.0, 201)[1:]
    j = creep_compliance(model_for("prony-flow", three), three, t)
    error = np.sqrt(np.mean((creep_compliance(chain, p, t) - j) ** 2)) / j[-1]
    assert error < 0.01


@pytest.mark.parametrize("name", ["fractional-kv", "springpot"])
def test_a_fractional_model_maps_onto_a_fitted_two_element_chain(name):
    truth = SPECTRA[name].example
    doc, _ = _document(name, truth)
    with pytest.warns(PeachcalWarning, match=r"continuous spectrum\) is mapped onto"):
        chain, p = _creep_target(as_params(doc).creep, 300.0)
    assert chain.name == FRACTIONAL_DEM_CHAINS[name]
    t = np.linspace(0.0, 300.0, 201)[1:]
    fitted = {n: q["value"] for n, q in doc["creep"]["parameters"].items()}
    j = creep_compliance(CREEP_MODELS[name], fitted, t)
    error = np.abs(creep_compliance(chain, p, t) - j) / j[-1]
    # the error of two KV elements and a spring (and a dashpot) over 2.3 decades
    assert np.sqrt(np.mean(error ** 2)) < 0.005 and error.max() < 0.04
    mapping = dem_approximation(name, fitted, 300.0)
    assert not mapping["exact"] and mapping["rmse_rel"] == pytest.approx(
        np.sqrt(np.mean(error ** 2)), rel=1e-6)


def test_a_prony_series_through_calibrate_dem():
    """A DEM run end to end: a three-mode series with flow onto kv2-flow, the dem
    section saying what it approximates, without standard errors."""
    truth = {name: 2 * value for name, value in SPECTRA["prony-flow"].example.items()}
    doc, _ = _document("prony-flow", truth)
    result = _quiet(calibrate_dem, doc)
    assert result.model == "kv2-flow" and result.converged
    dem = _quiet(dem_sections, result, doc)["dem"]
    assert dem["approximates"]["model"] == "prony-flow"
    assert dem["approximates"]["rmse_rel"] < 0.01
    assert dem["kn"]["stderr"] is None and "correlations" not in dem
