"""Creep and friction laws: closed forms, limits and the superposition kernel."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from peachcal.lab.creep import CREEP_MODELS, creep_compliance, creep_response
from peachcal.lab.fit import FRICTION_FIT_MODELS
from peachcal.lab.fractional import FRACTIONAL_MODELS
from peachcal.lab.superposition import kv_history
from peachcal.lab.synthetic import load_history
from tests.reference import kv_history_ode

PAPER = {"k": 1044.0, "b": 38750.0}


def test_the_command_line_offers_every_creep_model():
    from peachcal.cli import main

    model = next(p for p in main.commands["fit-creep"].params if p.name == "model")
    assert model.type.choices == (*CREEP_MODELS, "auto")


def test_model_names_are_the_interface():
    assert list(CREEP_MODELS) == ["kv", "kv-instant", "burgers", "kv2", "burgers4",
                                  "kv2-instant", "kv2-flow", "kv2-burgers4", "prony",
                                  "prony-flow", "springpot", "fractional-kv",
                                  "fractional-maxwell", "fractional-burgers"]
    assert FRICTION_FIT_MODELS == ("coulomb", "offset", "load-dependent")
    assert [p.name for p in CREEP_MODELS["kv2"].parameters] == [
        "k", "b", "k2", "b2", "t_rel", "t_rel2"]


def test_kv_is_the_mohsenin_curve():
    t = np.linspace(0, 300, 301)
    x = creep_response(CREEP_MODELS["kv"], PAPER, t, np.full_like(t, 2.5), True)
    np.testing.assert_allclose(x, 2.5 / 1044 * (1 - np.exp(-t * 1044 / 38750)), rtol=1e-13)


@given(k=st.floats(1e1, 1e5), b=st.floats(1e0, 1e6))
def test_kv_creep_rises_to_f_over_k(k, b):
    x = creep_response(CREEP_MODELS["kv"], {"k": k, "b": b},
                       np.linspace(0, 20 * b / k, 400), np.ones(400), True)
    assert np.all(np.diff(x) >= 0) and x[-1] <= 1.0 / k * (1 + 1e-12)


def test_richer_models_reduce_to_their_parts():
    t = np.linspace(0, 300, 3001)
    j_kv = creep_compliance(CREEP_MODELS["kv"], PAPER, t)
    j_inst = creep_compliance(CREEP_MODELS["kv-instant"], {**PAPER, "k_inst": 5000.0}, t)
    np.testing.assert_allclose(j_inst - j_kv, 1 / 5000.0, rtol=1e-12)
    j_flow = creep_compliance(CREEP_MODELS["burgers"], {**PAPER, "b_flow": 1e6}, t)
    np.testing.assert_allclose(j_flow - j_kv, t / 1e6, atol=1e-18)
    j2 = creep_compliance(CREEP_MODELS["kv2"], {**PAPER, "k2": 3000.0, "b2": 3e5}, t)
    np.testing.assert_allclose(j2 - j_kv, (1 - np.exp(-t / 100.0)) / 3000.0, atol=1e-16)


@pytest.mark.parametrize("name", list(CREEP_MODELS))
def test_history_of_a_step_equals_the_closed_form(name):
    p = {"k": 1044.0, "b": 38750.0, "k_inst": 6000.0, "b_flow": 4e6, "k2": 2500.0, "b2": 2e5,
         "c_alpha": 5000.0, "alpha": 0.4, "tau_alpha": 30.0}
    t = np.linspace(0, 300, 3001)
    f = np.full_like(t, 2.5)
    model = CREEP_MODELS[name]
    # a fractional model's history runs over its discretized spectrum (lab/fractional.py)
    rtol = 1e-8 if name in FRACTIONAL_MODELS else 1e-10
    np.testing.assert_allclose(creep_response(model, p, t, f, False),
                               creep_response(model, p, t, f, True), rtol=rtol, atol=1e-15)


def test_superposition_matches_an_ode_solve_for_a_ramp_hold_unload():
    t = np.linspace(-5, 120, 1251)
    f = load_history(t, 2.5, ramp=3.0, unload_at=80.0, unload_ramp=1.0)
    for tau in (0.05, 2.0, 37.0, 1e4):
        np.testing.assert_allclose(kv_history(t, f, tau), kv_history_ode(t, f, tau),
                                   atol=2e-8 * 2.5)


def test_superposition_is_linear_and_time_invariant():
    rng = np.random.default_rng(1)
    t = np.cumsum(rng.uniform(0.05, 0.2, 500))  # an uneven sampling grid
    f1, f2 = rng.uniform(0, 3, 500), rng.uniform(0, 3, 500)
    y = kv_history(t, 2 * f1 + 3 * f2, 7.0)
    np.testing.assert_allclose(y, 2 * kv_history(t, f1, 7.0) + 3 * kv_history(t, f2, 7.0),
                               rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(kv_history(t + 1000.0, f1, 7.0), kv_history(t, f1, 7.0),
                               rtol=1e-9, atol=1e-12)


def test_recovery_of_kv_is_complete_and_burgers_keeps_its_flow():
    t = np.linspace(0, 1000, 10001)
    f = load_history(t, 2.5, unload_at=300.0)
    x_kv = creep_response(CREEP_MODELS["kv"], PAPER, t, f, False)
    assert abs(x_kv[-1]) < 1e-7 * x_kv.max()
    p = {**PAPER, "b_flow": 4e6}
    x_b = creep_response(CREEP_MODELS["burgers"], p, t, f, False)
    assert x_b[-1] == pytest.approx(2.5 * 300.0 / 4e6, rel=1e-3)


@settings(max_examples=50)
@given(h=st.floats(1e-6, 1e3), tau=st.floats(1e-3, 1e5))
def test_superposition_stays_bounded_for_any_step(h, tau):
    t = np.arange(50) * h
    y = kv_history(t, np.full(50, 2.5), tau)
    assert np.all(np.isfinite(y)) and np.all(y <= 2.5 * (1 + 1e-12)) and np.all(y >= 0)
