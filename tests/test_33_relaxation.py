"""Stress relaxation (lab/relaxation.py, relaxation_creep.py, relaxation_diagnosis.py,
cli/relaxation.py): recovery of seeded synthetic parameters, honest standard errors,
the exact SLS -> kv-instant interconversion against a direct creep fit, the reader's
errors and the command line. Every curve here is synthetic
(lab/synthetic_relaxation.py, seeds in the tests)."""

import json

import numpy as np
import pytest
from click.testing import CliRunner

from peachcal.cli import main
from peachcal.errors import InputError, PeachcalWarning
from peachcal.lab.creep import CREEP_MODELS, creep_response
from peachcal.lab.fit import fit_creep
from peachcal.lab.records import CreepTest
from peachcal.lab.relaxation import fit_relaxation, read_relaxation_csv
from peachcal.lab.relaxation_creep import retardation_spectrum, to_creep
from peachcal.lab.relaxation_diagnosis import diagnose_relaxation
from peachcal.lab.synthetic_relaxation import (
    PEACH_SLS,
    relaxation_test,
    write_relaxation_csv,
)
from peachcal.params import load_params

TWO_MODES = {"k_e": 600.0, "k_1": 1500.0, "tau_1": 3.0, "k_2": 900.0, "tau_2": 40.0}
PELEG = {"F0": 3.0, "k1": 15.0, "k2": 1.4}


def _within(fit, truth, rel=0.02):
    for name, value in truth.items():
        assert fit.parameters[name].value == pytest.approx(value, rel=rel), name
        assert fit.parameters[name].stderr is not None and fit.parameters[name].stderr > 0


@pytest.mark.parametrize("model, truth, kwargs", [
    ("maxwell", PEACH_SLS, {}),
    ("maxwell2", TWO_MODES, {"duration": 400.0}),
    ("peleg", PELEG, {"model": "peleg"}),
])
def test_recovers_seeded_parameters_within_2_percent(model, truth, kwargs):
    test = relaxation_test(truth, seed=11, **kwargs)
    fit = fit_relaxation(test, model)
    assert fit.converged
    _within(fit, truth)


def test_peleg_reports_the_residual_force_share():
    fit = fit_relaxation(relaxation_test(PELEG, model="peleg", seed=2), "peleg")
    share = fit.parameters["residual_fraction"]
    assert share.value == pytest.approx(1 - 1 / 1.4, rel=0.01)
    assert share.stderr == pytest.approx(fit.parameters["k2"].stderr / 1.4**2, rel=0.05)


def test_ramp_and_hold_is_fitted_by_superposition():
    """A 5 s ramp after a 10 s undeformed baseline, the displacement in a column: the
    SLS is recovered; fitted as if held, it would not be."""
    test = relaxation_test(PEACH_SLS, ramp=5.0, baseline=10.0, seed=5)
    assert not test.held and test.baseline.any()
    fit = fit_relaxation(test, "maxwell")
    _within(fit, PEACH_SLS)
    assert not fit.residual_tests["structured"]


def test_auto_and_prony_choose_the_arms_by_bic():
    two = relaxation_test(TWO_MODES, duration=400.0, seed=3)
    assert fit_relaxation(two, "auto").n_arms == 2
    one = relaxation_test(PEACH_SLS, seed=3)
    fit = fit_relaxation(one, "prony")
    assert fit.model == "prony" and fit.n_arms == 1


def test_standard_errors_cover_at_the_nominal_level():
    """100 seeded replicates of the SLS: the share of fits whose ±1.96 se interval holds
    the truth is near 0.95 (binomial sd 0.022 at n = 100), and that of ±1 se near 0.68."""
    inside95 = {name: 0 for name in PEACH_SLS}
    inside68 = dict(inside95)
    n = 100
    for seed in range(n):
        test = relaxation_test(PEACH_SLS, duration=120.0, rate=2.0, noise=0.01, seed=seed)
        fit = fit_relaxation(test, "maxwell")
        for name, truth in PEACH_SLS.items():
            p = fit.parameters[name]
            inside95[name] += abs(p.value - truth) <= 1.96 * p.stderr
            inside68[name] += abs(p.value - truth) <= p.stderr
    for name in PEACH_SLS:
        assert 0.89 <= inside95[name] / n <= 1.0, (name, inside95[name])
        assert 0.56 <= inside68[name] / n <= 0.80, (name, inside68[name])


def test_sls_interconversion_is_exact():
    """k_inst = k_e + k_1, k = k_e (k_e + k_1) / k_1, t_rel = tau_1 (k_e + k_1) / k_e."""
    k_e, k_1, tau = PEACH_SLS["k_e"], PEACH_SLS["k_1"], PEACH_SLS["tau_1"]
    k_inst, [(k, b)] = retardation_spectrum(k_e, [(k_1, tau)])
    assert k_inst == pytest.approx(k_e + k_1)
    assert k == pytest.approx(k_e * (k_e + k_1) / k_1, rel=1e-10)
    assert b / k == pytest.approx(tau * (k_e + k_1) / k_e, rel=1e-10)
    assert k_inst * k / (k_inst + k) == pytest.approx(k_e, rel=1e-10)


def test_two_arm_interconversion_satisfies_the_volterra_identity():
    """For the exact creep chain of two arms, on a fine grid:
    int_0^t G(t - s) dJ(s) = 1 (the jump J(0) included) and int_0^t G(t - s) J(s) ds = t,
    the two forms of s^2 G(s) J(s) = 1."""
    k_inst, elements = retardation_spectrum(600.0, [(1500.0, 3.0), (900.0, 40.0)])
    t = np.linspace(0.0, 200.0, 20001)
    h = t[1] - t[0]
    g = 600 + 1500 * np.exp(-t / 3) + 900 * np.exp(-t / 40)
    j = 1 / k_inst + sum((1 / k) * -np.expm1(-t * k / b) for k, b in elements)
    dj = np.diff(j)
    n = len(t) - 1
    lags = n - np.arange(n)
    stieltjes = g[n] * j[0] + np.sum(0.5 * (g[lags] + g[lags - 1]) * dj)
    assert stieltjes == pytest.approx(1.0, rel=1e-6)
    convolution = h * (np.sum(g[::-1] * j) - 0.5 * (g[-1] * j[0] + g[0] * j[-1]))
    assert convolution == pytest.approx(t[-1], rel=1e-6)


def test_interconversion_agrees_with_a_direct_creep_fit():
    """A material measured both ways: the SLS's relaxation test, and its exact creep
    curve (peachcal's kv-instant model at 2.5 N, white noise) fitted by fit_creep. The
    converted and the fitted creep parameters agree within 2 %."""
    relaxation = fit_relaxation(relaxation_test(PEACH_SLS, seed=21), "maxwell")
    converted = to_creep(relaxation)
    assert converted["model"] == "kv-instant" and converted["exact"]
    k_e, k_1, tau = PEACH_SLS["k_e"], PEACH_SLS["k_1"], PEACH_SLS["tau_1"]
    truth = {"k_inst": k_e + k_1, "k": k_e * (k_e + k_1) / k_1,
             "b": tau * (k_e + k_1) ** 2 / k_1}
    rng = np.random.default_rng(22)
    t = np.arange(0.0, 300.0 + 0.05, 0.1)
    force = np.full_like(t, 2.5)
    x = creep_response(CREEP_MODELS["kv-instant"], truth, t, force, True)
    creep = CreepTest(t=t, x=x + rng.normal(0, 2e-6, t.size), force=force, step_load=True,
                      source="synthetic_creep.csv", sha256="")
    direct = fit_creep(creep, "kv-instant")
    for name in ("k_inst", "k", "b", "t_rel"):
        assert converted["parameters"][name].value == pytest.approx(
            direct.parameters[name].value, rel=0.02), name
        assert converted["parameters"][name].stderr > 0


def test_interconverted_standard_errors_cover():
    """The delta-method standard errors of the converted k and t_rel hold the exact
    values in about 95 % of 60 seeded replicates at ±1.96 se."""
    k_e, k_1, tau = PEACH_SLS["k_e"], PEACH_SLS["k_1"], PEACH_SLS["tau_1"]
    truth = {"k": k_e * (k_e + k_1) / k_1, "t_rel": tau * (k_e + k_1) / k_e,
             "k_inst": k_e + k_1}
    hits = {name: 0 for name in truth}
    n = 60
    for seed in range(n):
        fit = fit_relaxation(relaxation_test(PEACH_SLS, duration=120.0, rate=2.0,
                                             noise=0.01, seed=100 + seed), "maxwell")
        creep = to_creep(fit)["parameters"]
        for name, value in truth.items():
            hits[name] += abs(creep[name].value - value) <= 1.96 * creep[name].stderr
    for name in truth:
        assert hits[name] / n >= 0.85, (name, hits[name])


def test_peleg_has_no_creep_interconversion():
    fit = fit_relaxation(relaxation_test(PELEG, model="peleg", seed=1), "peleg")
    with pytest.raises(InputError, match="Prony"):
        to_creep(fit)


@pytest.mark.parametrize("kwargs, effect", [
    ({}, None),
    ({"params": TWO_MODES, "duration": 400.0}, "second-relaxation"),
    ({"ramp": 4.0}, "load-ramp"),
    ({"drift": 2e-4}, "sensor-drift"),
    ({"baseline": 10.0, "offset": 0.05}, "baseline-offset"),
])
def test_diagnosis_names_the_missing_effect(kwargs, effect):
    test = relaxation_test(**{"params": PEACH_SLS, **kwargs}, seed=4)
    diagnosis, _ = diagnose_relaxation(test, fit_relaxation(test, "maxwell"))
    assert diagnosis["effects"] == ([] if effect is None else [effect])
    if test.held:  # under a held deformation an offset is the equilibrium spring
        assert diagnosis["indistinguishable_with"][0]["effects"] == ["baseline-offset"]


# --- the reader -------------------------------------------------------------------------


def _write(tmp_path, text, name="r.csv"):
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


ROWS = "\n".join(f"{0.5 * i:.1f},{3.0 - 0.01 * i:.3f}" for i in range(20))


def test_reader_reads_a_held_test_in_si(tmp_path):
    test = read_relaxation_csv(_write(tmp_path, "# displacement_mm: 1.5\ntime_s,force_N\n"
                                                + ROWS))
    assert test.held and test.d0 == pytest.approx(1.5e-3)
    assert test.force[0] == pytest.approx(3.0)


def test_reader_error_without_displacement(tmp_path):
    with pytest.raises(InputError, match="no displacement") as info:
        read_relaxation_csv(_write(tmp_path, "time_s,force_N\n" + ROWS))
    assert info.value.key == "displacement_mm"


def test_reader_error_names_a_bad_row(tmp_path):
    rows = ROWS.split("\n")
    rows[4] = "2.0,abc"
    with pytest.raises(InputError, match="not a finite number") as info:
        read_relaxation_csv(_write(tmp_path, "# displacement_mm: 1\ntime_s,force_N\n"
                                             + "\n".join(rows)))
    assert info.value.row == 7


@pytest.mark.parametrize("header, rows, message", [
    ("# displacement_mm: -1\ntime_s,force_N\n", ROWS, "positive"),
    ("# displacement_mm: 1\ntime_s,force_N\n", "\n".join(ROWS.split("\n")[:5]), "too few"),
    ("# displacement_mm: 1\ntime_s,force_N\n", ROWS.replace("1.0,", "0.5,", 1),
     "increase strictly"),
    ("# displacement_mm: 1\ntime_s,force_N,displacement_mm\n",
     ROWS.replace("\n", ",1\n") + ",1", "keep one"),
    ("time_s\n", "\n".join(str(i) for i in range(20)), "force"),
    ("# displacement_mm: 1\ntime_s,force_N\n", ROWS.replace(",3.", ",-3.").replace(",2.", ",-2."),
     "compression"),
])
def test_reader_errors(tmp_path, header, rows, message):
    with pytest.raises(InputError, match=message):
        read_relaxation_csv(_write(tmp_path, header + rows))


# --- the command line -------------------------------------------------------------------


def test_cli_json_and_params(tmp_path):
    path = tmp_path / "R.csv"
    write_relaxation_csv(relaxation_test(PEACH_SLS, seed=8, sample_id="R"), path)
    out = tmp_path / "params.yaml"
    result = CliRunner().invoke(main, ["fit-relaxation", str(path), "--json", "--out",
                                       str(out), "--plot", str(tmp_path / "r.png")])
    assert result.exit_code == 0, result.output
    doc = json.loads(result.stdout)
    assert doc["model"] == "maxwell"
    assert doc["parameters"]["tau_1"]["value"] == pytest.approx(9.6, rel=0.02)
    assert doc["creep_equivalent"]["model"] == "kv-instant"
    params = load_params(out)
    assert params["relaxation"]["model"] == "maxwell"
    # no measured creep section: the creep equivalent, marked, for calibrate-dem
    assert params["creep"]["source"] == "relaxation"
    assert params["creep"]["parameters"]["k"]["value"] == pytest.approx(1044.9, rel=0.02)
    assert (tmp_path / "r.png").stat().st_size > 0


def test_cli_keeps_a_measured_creep_section(tmp_path):
    path = tmp_path / "R.csv"
    write_relaxation_csv(relaxation_test(PEACH_SLS, seed=9), path)
    out = tmp_path / "params.yaml"
    out.write_text("creep:\n  model: kv\n  parameters:\n    k: {value: 1000.0, stderr: 1.0, "
                   "unit: N/m}\n    b: {value: 37000.0, stderr: 1.0, unit: N s/m}\n"
                   "    t_rel: {value: 37.0, stderr: 0.1, unit: s}\n", encoding="utf-8")
    result = CliRunner().invoke(main, ["fit-relaxation", str(path), "--out", str(out)])
    assert result.exit_code == 0, result.output
    params = load_params(out)
    assert params["creep"]["model"] == "kv" and "source" not in params["creep"]
    assert "relaxation" in params


def test_cli_bad_file_exits_2(tmp_path):
    bad = _write(tmp_path, "time_s,force_N\n" + ROWS)
    result = CliRunner().invoke(main, ["fit-relaxation", str(bad), "--json"])
    assert result.exit_code == 2
    assert "no displacement" in result.output and "Traceback" not in result.output
    assert result.stdout == ""


def test_cli_reads_an_instrument_export_with_a_column_map(tmp_path):
    """Semicolons, decimal commas and instrument headers, mapped by --columns."""
    test = relaxation_test(PEACH_SLS, seed=12)
    rows = "\n".join(f"{a:.2f};{f:.5f}".replace(".", ",") for a, f in
                     zip(test.t, test.force, strict=True))
    path = _write(tmp_path, "# displacement_mm: 1\nZeit;Kraft\n" + rows, "export.txt")
    result = CliRunner().invoke(main, ["fit-relaxation", str(path), "--json",
                                       "--columns", "time_s=Zeit,force_N=Kraft"])
    assert result.exit_code == 0, result.output
    assert json.loads(result.stdout)["parameters"]["k_e"]["value"] == pytest.approx(
        775.0, rel=0.02)


def test_several_files_give_a_population_and_calibrate_dem_runs_from_it(tmp_path):
    """Two specimens: the population of the relaxation fits, and the creep section of
    their creep equivalents, which calibrate-dem reads like a creep fit's."""
    from peachcal.calibrate import calibrate_dem

    files = []
    for i, truth in enumerate((PEACH_SLS, {"k_e": 700.0, "k_1": 2300.0, "tau_1": 11.0})):
        files.append(tmp_path / f"R{i}.csv")
        write_relaxation_csv(relaxation_test(truth, seed=30 + i, sample_id=f"R{i}"), files[-1])
    out = tmp_path / "params.yaml"
    result = CliRunner().invoke(main, ["fit-relaxation", *map(str, files), "--out", str(out)])
    assert result.exit_code == 0, result.output
    params = load_params(out)
    relaxation, creep = params["relaxation"], params["creep"]
    assert relaxation["population"]["n_specimens"] == 2
    assert relaxation["parameters"]["k_e"]["value"] == pytest.approx(737.5, rel=0.01)
    assert creep["source"] == "relaxation" and len(creep["specimens"]) == 2
    with pytest.warns(PeachcalWarning, match="calibrate-dem assumes"):  # the density
        calibration = calibrate_dem(params)
    assert calibration.model == "kv-instant" and calibration.converged


def test_params_schema_checks_the_relaxation_section(tmp_path):
    from peachcal.params import parse_params

    doc = {"relaxation": {"model": "burgers", "parameters": {}}}
    with pytest.raises(InputError, match="unknown relaxation model") as info:
        parse_params(doc)
    assert info.value.key == "relaxation.model"
    doc = {"relaxation": {"model": "maxwell", "parameters": {"k_e": {"value": "1",
                                                                    "unit": "N/m"}}}}
    with pytest.raises(InputError) as info:
        parse_params(doc)
    assert info.value.key == "relaxation.parameters.k_e.value"
