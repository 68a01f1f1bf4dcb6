"""The catalogue of creep elements, terms, chains and effects (lab/catalogue.py), walked
record by record: every field is there, the tables agree with each other and with
docs/formats.md, each element's and term's projection columns give its model curve, and
each effect's synthetic curve can be made and fitted."""

import dataclasses
import inspect
import re
import warnings
from itertools import combinations

import numpy as np
import pytest

from peachcal.calibrate import DEM_INPUTS, UNITS
from peachcal.dem.contact import Material
from peachcal.errors import PeachcalWarning
from peachcal.lab.catalogue import (
    BASE,
    CHAINS,
    EFFECTS,
    ELEMENTS,
    KINDS,
    MODEL_NAMES,
    PARAMETERS,
    PARTS,
    SPECTRA,
    SPECTRUM_PARAMETERS,
    TERMS,
    ParameterSpec,
    chain_of,
)
from peachcal.lab.creep import CREEP_MODELS
from peachcal.lab.diagnose import CANDIDATES, SEPARATE_BY, combined_model
from peachcal.lab.fit import fit_creep, model_curve
from peachcal.lab.projection import _columns
from peachcal.lab.synthetic import DIAGNOSIS_EFFECTS, creep_test, diagnosis_case
from tests.conftest import ROOT

PAPER = {"k": 1044.0, "b": 38750.0}
#: parameter values for the curve checks: every element present and distinct
VALUES = {"k": 1044.0, "b": 38750.0, "k_inst": 5000.0, "b_flow": 3.1e6, "k2": 3000.0,
          "b2": 4.5e5, "x0": 4e-5, "v_drift": 2e-7, "t_ramp": 8.0}


def _complete(spec):
    return (isinstance(spec, ParameterSpec)
            and all(isinstance(v, str) and v for v in dataclasses.astuple(spec)))


def _formats_effects():
    """The effect names of docs/formats.md §5's tables."""
    text = (ROOT / "docs" / "formats.md").read_text(encoding="utf-8")
    section = text[text.index("## 5. Effect catalogue"):]
    section = section[:section.index("\n## ", 1)] if "\n## " in section[1:] else section
    return set(re.findall(r"^\| `([a-z-]+)` \|", section, flags=re.M))


@pytest.mark.parametrize("name", list(ELEMENTS))
def test_every_element_has_all_its_fields(name):
    element = ELEMENTS[name]
    assert element.name == name and element.kind in KINDS and element.description
    assert element.parameters and all(_complete(p) for p in element.parameters)
    if element.kind == "kv":
        assert len(element.parameters) == 2 and _complete(element.time)
        assert element.derived == (element.time, element.parameters[1].name,
                                   element.parameters[0].name)
    else:
        assert len(element.parameters) == 1 and element.time is None
    names = {p.name for p in element.parameters}
    material = {f.name for f in dataclasses.fields(Material)}
    for dem_input, source in element.dem:
        assert source in names and dem_input in material and dem_input in UNITS
        assert UNITS[dem_input] == PARAMETERS[source].unit
    assert set(element.separate_by) <= set(PARTS) - {name}
    assert all(isinstance(s, str) and s for s in element.separate_by.values())


@pytest.mark.parametrize("name", list(TERMS))
def test_every_term_has_all_its_fields(name):
    term = TERMS[name]
    assert term.name == name and _complete(term.parameter)
    assert (term.column is None) != (term.load is None)  # linear, or a load time
    assert callable(term.start) and callable(term.applies)
    if term.load is not None:
        assert term.bounds is not None
    if term.requires is not None:
        reason, key = term.requires
        assert reason and key
    assert term.synthetic in inspect.signature(creep_test).parameters
    assert set(term.separate_by) <= set(PARTS) - {name}


def test_parts_and_parameters_are_named_once():
    names = [p.name for e in ELEMENTS.values() for p in (*e.parameters, e.time) if p]
    names += [t.parameter.name for t in TERMS.values()]
    assert len(names) == len(set(names)) == len(PARAMETERS)
    assert not set(ELEMENTS) & set(TERMS) and BASE in ELEMENTS


def test_every_pair_that_coincides_is_declared_once():
    pairs = [frozenset({p.name, other}) for p in PARTS.values() for other in p.separate_by]
    assert len(pairs) == len(set(pairs)) == len(SEPARATE_BY)
    assert list(SEPARATE_BY) == pairs


def test_every_set_of_elements_is_one_named_chain():
    optional = [name for name in ELEMENTS if name != BASE]
    sets = {frozenset(c) for n in range(len(optional) + 1) for c in combinations(optional, n)}
    chains = [frozenset(chain.elements) for chain in CHAINS.values()]
    assert len(chains) == len(set(chains)) and set(chains) == sets
    assert MODEL_NAMES == tuple(CHAINS) + tuple(SPECTRA) == tuple(CREEP_MODELS)
    assert not set(CHAINS) & set(SPECTRA)
    for chain in CHAINS.values():
        assert chain.name and chain.description
        assert chain_of(chain.elements) == chain.name


@pytest.mark.parametrize("name", list(SPECTRA))
def test_every_spectrum_has_all_its_fields(name):
    """A broad spectrum: its parameters are the registered model's, each described once,
    its DEM mapping said, its example a full parameter set of its model."""
    spectrum = SPECTRA[name]
    assert spectrum.name == name and spectrum.description and spectrum.dem
    assert spectrum.kind in ("prony", "fractional")
    model = CREEP_MODELS[name]
    assert tuple(p.name for p in model.parameters) == spectrum.parameters
    assert all(_complete(p) for p in model.parameters)
    assert set(spectrum.example) >= {p.name for p in model.fitted}
    assert not set(SPECTRUM_PARAMETERS) & set(PARAMETERS)
    if spectrum.kind == "prony":
        assert spectrum.flow == ("b_flow" in spectrum.parameters)


@pytest.mark.parametrize("name", list(CHAINS))
def test_every_chain_seeds_every_parameter_and_maps_to_the_dem(name):
    model = CREEP_MODELS[name]
    assert [e.kind for e in model.parts] == sorted((e.kind for e in model.parts),
                                                  key=KINDS.index)
    fitted = {p.name for p in model.fitted}
    seeds = CHAINS[name].seeds(1044.0, 38750.0, 300.0)
    assert seeds and all(set(seed) == fitted for seed in seeds)
    assert all(v > 0 for seed in seeds for v in seed.values())
    # every fitted parameter starts one DEM input
    assert sorted(DEM_INPUTS[name].values()) == sorted(fitted)


def test_every_effect_is_in_the_documented_catalogue():
    documented = _formats_effects()
    for name, effect in EFFECTS.items():
        assert name in documented, name
        assert effect.meaning and set(effect.parts) <= set(PARTS)
        if effect.parts:  # tried on one curve, with its size in the benchmark's curves
            assert CANDIDATES[name] == combined_model([name])
            assert effect.size and name in DIAGNOSIS_EFFECTS
            part_parameters = {p.name for part in effect.parts
                               for p in ([PARTS[part].parameter] if part in TERMS
                                         else PARTS[part].parameters)}
            assert set(effect.size) <= part_parameters
        else:
            assert effect.size is None and name not in CANDIDATES


def _tests():
    """A declared step, and a force history with a baseline whose load lands between two
    samples, and a recovery."""
    step = creep_test(PAPER, noise=0.0, duration=60.0)
    history = creep_test(PAPER, noise=0.0, duration=60.0, baseline=5.0, recovery=30.0,
                         onset=0.05, declare_step=False)
    assert step.step_load and history.onset_window is not None
    return {"step": step, "history": history}


@pytest.mark.parametrize("protocol", ["step", "history"])
@pytest.mark.parametrize("name", [*CHAINS, *(n for n, s in SPECTRA.items()
                                            if s.kind == "prony")])
def test_the_projection_columns_give_the_model_curve(name, protocol):
    """At the compliances of the parameters, the projection's design matrix gives the
    model curve, for every chain with every term that applies."""
    test = _tests()[protocol]
    model = CREEP_MODELS[name]
    extras = tuple(t for t in TERMS if TERMS[t].applies(test))
    p = dict(VALUES)
    p["t_on"] = float(np.mean(test.onset_window)) if test.onset_window else 0.0
    for spec, num, den in model.derived:
        p[spec.name] = p[num] / p[den]
    taus = [p[spec.name] for spec, _, _ in model.derived]
    times = {TERMS[t].parameter.name: p[TERMS[t].parameter.name] for t in extras
             if TERMS[t].load is not None}
    a, lower = _columns(model, test, extras, taus, times)
    c = [1.0 / p[e.parameters[0].name] for e in model.parts]
    c += [p[TERMS[t].parameter.name] for t in extras if TERMS[t].column is not None]
    assert a.shape[1] == len(c) == len(lower)
    rows = np.ones(test.t.size, dtype=bool)
    if test.zero_sample is not None:
        rows[test.zero_sample] = False  # the side of the jump is the full fit's
    curve = model_curve(model, p, test, extras)
    np.testing.assert_allclose((a @ c)[rows], curve[rows], rtol=1e-10,
                               atol=1e-12 * np.abs(curve).max())
    # and the compliances give back the parameters
    kv_times = iter(taus)
    for element in model.parts:
        tau = next(kv_times) if element.kind == "kv" else None
        back = element.from_compliance(1.0 / p[element.parameters[0].name], tau, 0.0, 1.0)
        for spec in element.parameters:
            assert back[spec.name] == pytest.approx(p[spec.name], rel=1e-12)


@pytest.mark.parametrize("name", [n for n, e in EFFECTS.items() if e.parts])
def test_every_effect_makes_a_synthetic_curve_that_its_candidate_fits(name):
    effect = EFFECTS[name]
    protocol = "declared-step" if effect.step_load_only else "baseline-step"
    test = diagnosis_case((name,), protocol, 0.0, 1)
    model, extras = CANDIDATES[name]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", PeachcalWarning)
        fit = fit_creep(test, model, extras)
    assert fit.converged and not fit.residual_tests["structured"]
    for parameter, value in effect.size.items():
        assert fit.parameters[parameter].value == pytest.approx(value, rel=0.2), parameter
