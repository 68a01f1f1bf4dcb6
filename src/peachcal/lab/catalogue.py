r"""The catalogue of creep elements, terms and effects: one record each.

Everything the lab stage knows about a piece of a creep model is in its record here,
and the modules that use it walk these tables instead of keeping their own lists:

- :data:`ELEMENTS`: the elements of a series chain (lab/creep.py): a spring, a
  Kelvin–Voigt element or a dashpot; their parameters, their column of the variable
  projection (lab/projection.py; the model curve is the sum of the columns times the
  compliances), the DEM input each parameter becomes (calibrate.py) and the
  measurement that tells the element from another part (``separate_by``).
- :data:`TERMS`: the terms beyond the chain that a fit may add (lab/fit.py): a sensor's
  (linear in its parameter, a column of the curve) or the load's (a time that changes
  the load the chain feels); their start values, bounds and how a synthetic curve gets
  them (lab/synthetic.py).
- :data:`CHAINS`: the creep models, one per set of elements, with their names (the
  interface: ``--model``, params.yaml's ``creep.model``; :data:`MODEL_NAMES`) and the
  fixed starting points of their fits around the plain KV fit.
- :data:`EFFECTS`: the creep effects of the diagnosis (lab/diagnose.py; names and
  meanings as docs/formats.md §5 lists them): the elements and terms each adds to the
  plain KV fit, and its size in the diagnosis benchmark's synthetic curves.

- :data:`SPECTRA`: the broad retardation spectra, creep models beyond the chains
  (lab/spectrum.py fits them, lab/fractional.py computes the fractional ones): the
  Prony series (``prony``, ``prony-flow``: N Kelvin–Voigt elements in series, N chosen
  by the evidence) and the fractional models (``springpot``, ``fractional-kv``,
  ``fractional-maxwell``, ``fractional-burgers``); their names follow the chains' in
  :data:`MODEL_NAMES`. The i-th mode of a Prony series is the Kelvin–Voigt element
  :func:`prony_element` (``k``, ``b``, ``t_rel``; ``k2``, ``b2``, ``t_rel2``; then
  ``k3``, ``b3``, ``t_rel3``, ...), fastest first, as kv2 keeps its second element the
  slower. DEM mapping (lab/spectrum.dem_approximation): a Prony series of at most two
  modes is the chain of the same elements (exact); a longer one, and a fractional
  model (a continuous spectrum), is mapped onto a two-element chain fitted to its J(t)
  over the test (the DEM holds at most two Kelvin–Voigt elements), with a warning
  and the dem section's ``approximates`` giving the error.

The order of each table is part of the interface: it is the order of the fitted
parameters (elements by kind: spring, Kelvin–Voigt elements, dashpot), of the model
names, of the effects in a diagnosis and of the ``separate_by`` sentences when several
apply. A test (tests/test_21_catalogue.py) walks every record.
"""

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from scipy.integrate import cumulative_trapezoid

from peachcal import paper
from peachcal.lab.superposition import kv_history

__all__ = ["BASE", "CHAINS", "EFFECTS", "ELEMENTS", "KINDS", "MODEL_NAMES", "PARAMETERS",
           "PARTS", "SPECTRA", "SPECTRUM_PARAMETERS", "TERMS", "Chain", "Effect", "Element",
           "ParameterSpec", "Spectrum", "Term", "chain_of", "effect_parts", "prony_element"]


@dataclass(frozen=True, slots=True)
class ParameterSpec:
    """A model parameter: name, SI unit, kind (stiffness, damping, time, sensor, load),
    meaning (what a diagnosis that adds it reports)."""

    name: str
    unit: str
    kind: str
    meaning: str


# --- elements ---------------------------------------------------------------------------

#: the kinds of element, in the order a chain lists them (creep.py's J(t): the spring's
#: constant, the Kelvin–Voigt elements' rises, the dashpot's flow)
KINDS = ("spring", "kv", "dashpot")


@dataclass(frozen=True, slots=True)
class Element:
    """An element of a series chain.

    parameters : the fitted parameters (a Kelvin–Voigt element: spring, then dashpot);
    time : a Kelvin–Voigt element's retardation time b/k (derived, reported);
    dem : ``(DEM input, parameter)`` pairs, the DEM inputs the fitted parameters start
    (calibrate.py; a chain's Kelvin–Voigt elements take the DEM's KV pairs slowest
    first); empty when the DEM has no counterpart;
    separate_by : ``{other part: the measurement that tells the two apart}`` where they
    coincide on a protocol (each pair declared on one of its two records).
    """

    name: str
    kind: str
    description: str
    parameters: tuple
    time: ParameterSpec | None = None
    dem: tuple = ()
    separate_by: dict = field(default_factory=dict)

    @property
    def derived(self):
        """``(time spec, numerator, denominator)`` of a Kelvin–Voigt element, else None."""
        if self.time is None:
            return None
        k, b = self.parameters
        return self.time, b.name, k.name

    def column(self, t, force, step, tau=None):
        """The element's displacement per unit compliance under the load ``force`` [N] at
        ``t`` [s] (``step``: a step at t = 0, closed form; else the sampled history,
        first-order hold): F for a spring, the unit KV response of retardation time
        ``tau`` [s], the integral of F for a dashpot. The creep curve is the sum of the
        columns times the compliances (1/k, 1/k, 1/b_flow): variable projection's design
        matrix (lab/projection.py)."""
        if self.kind == "spring":
            return force
        if self.kind == "kv":
            return -force * np.expm1(-t / tau) if step else kv_history(t, force, tau)
        return force * t if step else cumulative_trapezoid(force, t, initial=0.0)

    def from_compliance(self, compliance, tau, absent, duration):
        """The element's parameters from its projected compliance (floored at ``absent``
        [m/N], a stiff element, where the data hold none; a dashpot's at
        ``absent``/``duration``) and, for a KV element, its retardation time ``tau``."""
        if self.kind == "kv":
            k = 1.0 / max(compliance, absent)
            return {self.parameters[0].name: k, self.parameters[1].name: k * float(tau)}
        floor = absent / duration if self.kind == "dashpot" else absent
        return {self.parameters[0].name: 1.0 / max(compliance, floor)}


#: the paper's element, in every chain
BASE = "kv"

ELEMENTS = {element.name: element for element in (
    Element("kv", "kv", "Kelvin–Voigt element (the paper's)",
            (ParameterSpec("k", "N/m", "stiffness",
                           "stiffness of the (first) Kelvin–Voigt spring"),
             ParameterSpec("b", "N s/m", "damping",
                           "damping of the (first) Kelvin–Voigt dashpot")),
            time=ParameterSpec("t_rel", "s", "time",
                               "retardation time b/k of the (first) KV element"),
            dem=(("kn", "k"), ("cn", "b"))),
    Element("instant", "spring", "free spring in series",
            (ParameterSpec("k_inst", "N/m", "stiffness", "instantaneous (elastic) spring in "
                           "series: F/k_inst appears at once"),),
            dem=(("k_inst", "k_inst"),),
            separate_by={"offset": "an unloaded baseline before the load"}),
    Element("flow", "dashpot", "free dashpot in series",
            (ParameterSpec("b_flow", "N s/m", "damping",
                           "series dashpot: viscous flow at F/b_flow, irrecoverable"),),
            dem=(("c_flow", "b_flow"),),
            separate_by={"drift": "a recovery phase after unloading"}),
    Element("kv2", "kv", "second (slower) Kelvin–Voigt element",
            (ParameterSpec("k2", "N/m", "stiffness", "second Kelvin–Voigt element (stiffness)"),
             ParameterSpec("b2", "N s/m", "damping", "second Kelvin–Voigt element (damping)")),
            time=ParameterSpec("t_rel2", "s", "time", "retardation time of the second element"),
            dem=(("kn2", "k2"), ("cn2", "b2")),
            separate_by={"flow": "a longer test or a recovery phase",
                         "drift": "a longer test or a recovery phase",
                         "instant": "a faster sampling of the load onset",
                         "offset": "an unloaded baseline before the load"}),
)}


# --- terms ------------------------------------------------------------------------------


def _always(test):
    return True


@dataclass(frozen=True, slots=True)
class Term:
    """A term beyond the chain that a fit may add (``fit_creep``'s ``extras``).

    parameter : the term's parameter; start(test) : its start value where the fit's
    start gives none; bounds(test) : ``(lower, upper)``, or None (free);
    column(test) : a linear term's column (the curve adds value x column), or None;
    load(test, value) : a load-time term's load, ``(t, force, step, inserted)``
    (lab/projection.load_path), or None; applies(test) : whether it changes the curve
    of ``test`` (a load term: whether the test's load is one it reshapes);
    requires : ``(what a test must hold for the term, the key of the test file that
    holds it)``, the error where it does not; None: the term is then idle where it does
    not apply;
    held(model, test) : True where the term is not fitted on ``test`` with ``model`` (a
    lab.creep.CreepModel) but held at its start;
    automatic : the fit adds it by itself wherever it applies, and it is a nuisance of
    the load timing (left out of a joint model's name and its Fisher information); a
    value at a bound is then fixed there (no standard error), and a start without it
    is located first by the trust-region least squares (which handles bounds natively);
    other bounded terms start strictly inside their bounds (leastsq's bound transform
    cannot leave a bound);
    synthetic : the keyword of lab/synthetic.creep_test that puts the term in a curve;
    separate_by : as :class:`Element`'s.
    """

    name: str
    parameter: ParameterSpec
    start: Callable
    bounds: Callable | None = None
    column: Callable | None = None
    load: Callable | None = None
    applies: Callable = _always
    requires: tuple | None = None
    held: Callable | None = None
    automatic: bool = False
    synthetic: str | None = None
    separate_by: dict = field(default_factory=dict)


def _ramp_bounds(test):
    return 1e-3 * test.load_duration, 0.2 * test.load_duration


def _ramp_load(test, t_ramp):
    return test.t, test.force * np.clip(test.t / t_ramp, 0.0, 1.0), False, None


def _onset_load(test, t_on):
    i = test.onset_index
    t = np.insert(test.t, i, [t_on, t_on])
    return t, np.insert(test.force, i, [0.0, test.force[i]]), False, [i, i + 1]


def _onset_held(model, test):
    # with an instant spring and no unloading, the onset trades exactly against k_inst
    # and k (a later onset reads as a larger jump and a smaller creep amplitude): it is
    # then held in the middle of its window
    return bool(model.instant) and not test.recovery.any()


TERMS = {term.name: term for term in (
    Term("offset", ParameterSpec("x0", "m", "sensor", "displacement offset of the sensor zero"),
         start=lambda test: float(test.x[0]) if not test.step_load else 0.0,
         column=lambda test: np.ones_like(test.t), synthetic="offset"),
    Term("drift", ParameterSpec("v_drift", "m/s", "sensor", "sensor drift, linear in time"),
         start=lambda test: 0.0, column=lambda test: test.t - test.t[0], synthetic="drift"),
    Term("ramp", ParameterSpec("t_ramp", "s", "load",
                               "rise time of a load declared as a step (linear ramp)"),
         start=lambda test: 0.02 * test.load_duration, bounds=_ramp_bounds, load=_ramp_load,
         applies=lambda test: test.step_load, synthetic="ramp",
         separate_by={"instant": "a measured load history (a force_N column)",
                      "kv2": "a measured load history (a force_N column)"}),
    Term("onset", ParameterSpec("t_on", "s", "load",
                                "time the load landed, between the last unloaded and the "
                                "first loaded sample of a force history "
                                "(CreepTest.onset_window)"),
         start=lambda test: 0.5 * (test.onset_window[0] + test.onset_window[1]),
         bounds=lambda test: test.onset_window, load=_onset_load,
         applies=lambda test: test.onset_window is not None,
         requires=("a force history whose load lands between an unloaded and a loaded "
                   "sample", "force_N"),
         held=_onset_held, automatic=True, synthetic="onset"),
)}

#: the elements and terms by name (the parts of a chain with its terms)
PARTS = {**ELEMENTS, **TERMS}
#: every parameter of the catalogue by name
PARAMETERS = {p.name: p for part in ELEMENTS.values()
              for p in (*part.parameters, *([part.time] if part.time else []))} | {
    term.parameter.name: term.parameter for term in TERMS.values()}


# --- chains -----------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class Chain:
    """A creep model: the paper's KV element and the ``elements`` in series.

    seeds(k, b, duration) : the fixed starting points of its fit, from the plain KV
    fit's k [N/m], b [N s/m] and the time under load [s] (lab/fit.py falls back on
    them when the projected start fails); ordered : the fit keeps its KV elements in
    the order of their retardation times (refit swapped where it ends the other way).
    """

    name: str
    description: str
    elements: tuple
    seeds: Callable
    ordered: bool = False

    @property
    def parts(self):
        """Its :class:`Element` records, in the order of :data:`KINDS`."""
        names = {BASE, *self.elements}
        return tuple(e for kind in KINDS for e in ELEMENTS.values()
                     if e.kind == kind and e.name in names)


def _kv_seeds(k, b, duration):
    return [{"k": k, "b": b}]


def _instant_seeds(k, b, duration):
    return [{"k_inst": 10 * k, "k": 1.1 * k, "b": 1.1 * b},
            {"k_inst": 3 * k, "k": 1.5 * k, "b": 1.5 * b}]


def _flow_seeds(k, b, duration):
    return [{"k": 1.1 * k, "b": b, "b_flow": 20 * k * duration},
            {"k": 1.5 * k, "b": b, "b_flow": 3 * k * duration}]


def _kv2_seeds(k, b, duration):
    tau = b / k
    return [{"k": 2 * k, "b": 2 * k * tau / 3, "k2": 2 * k, "b2": 2 * k * 3 * tau},
            {"k": 1.2 * k, "b": 1.2 * k * tau / 2, "k2": 6 * k, "b2": 6 * k * 5 * tau},
            {"k": 6 * k, "b": 6 * k * tau / 5, "k2": 1.2 * k, "b2": 1.2 * k * 1.5 * tau}]


def _burgers4_seeds(k, b, duration):
    # the KV fit takes the free spring and the flow in its k
    return [{"k_inst": 5 * k, "k": 1.5 * k, "b": 1.5 * b, "b_flow": 5 * k * duration},
            {"k_inst": 10 * k, "k": 1.2 * k, "b": 1.2 * b, "b_flow": 20 * k * duration}]


def _kv2_with(instant, flow):
    """The two-KV chain's seeds, scaled, with a free spring and/or a free dashpot."""

    def seeds(k, b, duration):
        scale = (1.25 if instant else 1.0) * (1.1 if flow else 1.0)
        out = []
        for seed in _kv2_seeds(k, b, duration):
            seed = {name: scale * value for name, value in seed.items()}
            if instant:
                seed["k_inst"] = 5 * k
            if flow:
                seed["b_flow"] = 10 * k * duration
            out.append(seed)
        return out

    return seeds


#: every set of the optional elements, once (the combinations the diagnosis tries:
#: Mohsenin's four-element Burgers body and the two-element chains with a free spring
#: and/or a free dashpot)
CHAINS = {chain.name: chain for chain in (
    Chain("kv", "Kelvin–Voigt (the paper's model)", (), _kv_seeds),
    Chain("kv-instant", "free spring in series with Kelvin–Voigt", ("instant",),
          _instant_seeds),
    Chain("burgers", "Kelvin–Voigt with a series dashpot (viscous flow)", ("flow",),
          _flow_seeds),
    Chain("kv2", "two Kelvin–Voigt elements in series", ("kv2",), _kv2_seeds, ordered=True),
    Chain("burgers4", "four-element Burgers body: free spring, Kelvin–Voigt and free "
          "dashpot in series", ("instant", "flow"), _burgers4_seeds),
    Chain("kv2-instant", "free spring and two Kelvin–Voigt elements in series",
          ("instant", "kv2"), _kv2_with(instant=True, flow=False)),
    Chain("kv2-flow", "two Kelvin–Voigt elements and a free dashpot in series",
          ("flow", "kv2"), _kv2_with(instant=False, flow=True)),
    Chain("kv2-burgers4", "free spring, two Kelvin–Voigt elements and a free dashpot in "
          "series", ("instant", "flow", "kv2"), _kv2_with(instant=True, flow=True)),
)}



# --- broad spectra ----------------------------------------------------------------------


def prony_element(i):
    """The i-th (i >= 1) Kelvin–Voigt mode of a Prony series: the catalogue's ``kv``
    (k, b, t_rel) and ``kv2`` (k2, b2, t_rel2) for the first two, then ``kv3`` (k3, b3,
    t_rel3), ... named the same way (no DEM counterpart of their own)."""
    if i < 1:
        raise ValueError(f"a Prony mode is numbered from 1, got {i}")
    if i <= 2:
        return ELEMENTS[("kv", "kv2")[i - 1]]
    return Element(f"kv{i}", "kv", f"Kelvin–Voigt mode {i} of a Prony series",
                   (ParameterSpec(f"k{i}", "N/m", "stiffness",
                                  f"Kelvin–Voigt mode {i} of the Prony series (stiffness)"),
                    ParameterSpec(f"b{i}", "N s/m", "damping",
                                  f"Kelvin–Voigt mode {i} of the Prony series (damping)")),
                   time=ParameterSpec(f"t_rel{i}", "s", "time",
                                      f"retardation time of Prony mode {i}"))


#: the parameters of the fractional models (lab/fractional.py)
SPECTRUM_PARAMETERS = {p.name: p for p in (
    ParameterSpec("alpha", "1", "exponent", "order of the springpot, 0 < alpha < 1 (0: a "
                  "spring, 1: a dashpot); the breadth of the spectrum"),
    ParameterSpec("c_alpha", "N s^alpha/m", "springpot",
                  "springpot coefficient: F = c_alpha d^alpha x / dt^alpha"),
    ParameterSpec("tau_alpha", "s", "time", "characteristic time of a fractional element: "
                  "c_alpha = k tau_alpha^alpha"),
)}


@dataclass(frozen=True, slots=True)
class Spectrum:
    """A creep model of a broad retardation spectrum (beyond :data:`CHAINS`).

    kind : ``prony`` (a Prony series, its modes chosen by the evidence) or
    ``fractional`` (a springpot's continuous spectrum, lab/fractional.py);
    parameters : the parameter names every fit of it reports (a Prony series adds
    ``k_inst`` where the evidence keeps a free spring, and its modes' k_i, b_i,
    t_rel_i); flow : a free dashpot in series; dem : what calibrate-dem maps it onto;
    example : parameter values of a synthetic curve (lab/synthetic.creep_test), 2.5 N
    over 300 s.
    """

    name: str
    description: str
    kind: str
    parameters: tuple
    flow: bool = False
    dem: str = ""
    example: dict = field(default_factory=dict)


_PRONY_DEM = ("the chain of the same elements when it has one or two modes (exact); with "
              "more, the two-element chain fitted to its J(t) over the test (a warning "
              "gives the error)")
_FRACTIONAL_DEM = ("no exact counterpart (a continuous spectrum; the DEM contact holds at "
                   "most two Kelvin–Voigt elements, a spring and a dashpot): the two-element "
                   "chain fitted to its J(t) over the test (a warning and the dem section's "
                   "'approximates' give the error)")

SPECTRA = {spectrum.name: spectrum for spectrum in (
    Spectrum("prony", "Prony series: N Kelvin–Voigt elements in series (and a free spring "
             "where the evidence keeps one), N chosen by the BIC", "prony",
             ("k", "b", "t_rel"), dem=_PRONY_DEM,
             example={"k": 3000.0, "b": 3000.0 * 2.0, "k2": 2500.0, "b2": 2500.0 * 20.0,
                      "k3": 2000.0, "b3": 2000.0 * 200.0}),
    Spectrum("prony-flow", "Prony series with a free dashpot in series (viscous flow)",
             "prony", ("k", "b", "b_flow", "t_rel"), flow=True, dem=_PRONY_DEM,
             example={"k": 3000.0, "b": 3000.0 * 2.0, "k2": 2500.0, "b2": 2500.0 * 20.0,
                      "k3": 2000.0, "b3": 2000.0 * 200.0, "b_flow": 3.0e6}),
    Spectrum("springpot", "springpot (Scott Blair element): J = t^alpha / (c_alpha "
             "Gamma(1 + alpha))", "fractional", ("c_alpha", "alpha"), dem=_FRACTIONAL_DEM,
             example={"c_alpha": 5000.0, "alpha": 0.4}),
    Spectrum("fractional-kv", "fractional Kelvin–Voigt: spring k parallel to a springpot, "
             "J = (1 - E_alpha(-(t/tau_alpha)^alpha)) / k", "fractional",
             ("k", "tau_alpha", "alpha"), dem=_FRACTIONAL_DEM,
             example={"k": 1044.0, "tau_alpha": 40.0, "alpha": 0.5}),
    Spectrum("fractional-maxwell", "fractional Maxwell: spring k_inst in series with a "
             "springpot, J = (1 + (t/tau_alpha)^alpha / Gamma(1 + alpha)) / k_inst",
             "fractional", ("k_inst", "tau_alpha", "alpha"), dem=_FRACTIONAL_DEM,
             example={"k_inst": 3000.0, "tau_alpha": 20.0, "alpha": 0.3}),
    Spectrum("fractional-burgers", "fractional Burgers: free spring, fractional "
             "Kelvin–Voigt and free dashpot in series", "fractional",
             ("k_inst", "k", "tau_alpha", "alpha", "b_flow"), flow=True, dem=_FRACTIONAL_DEM,
             example={"k_inst": 5000.0, "k": 1044.0, "tau_alpha": 30.0, "alpha": 0.6,
                      "b_flow": 3.0e6}),
)}

#: the creep model names (``fit-creep --model``, ``creep.model`` in params.yaml): the
#: chains, then the broad spectra
MODEL_NAMES = tuple(CHAINS) + tuple(SPECTRA)


def chain_of(elements):
    """The name of the chain of the KV element and ``elements`` (element names; the base
    KV element may be among them)."""
    wanted = frozenset(elements) - {BASE}
    for chain in CHAINS.values():
        if frozenset(chain.elements) == wanted:
            return chain.name
    raise ValueError(f"no creep model with the elements {sorted(wanted)}")


# --- effects ----------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class Effect:
    """A creep effect of the diagnosis (docs/formats.md §5).

    parts : the elements and terms it adds to the plain KV fit (none: an effect found
    across specimens, not in one curve); material : of the flesh, named before the
    sensor's and the load protocol's when the two cannot be told apart;
    step_load_only : tried on declared steps only (a measured load history holds it);
    degenerate_with_material : not joined to another material effect that whitens the
    residual alone (the pair's only freedom would be a degenerate limit: a second KV
    element as fast as a spring or as slow as a dashpot);
    size : ``{parameter: value}`` of the effect in the diagnosis benchmark's curves
    (lab/synthetic.diagnosis_case), or None.
    """

    name: str
    meaning: str
    parts: tuple = ()
    material: bool = True
    step_load_only: bool = False
    degenerate_with_material: bool = False
    size: dict | None = None


EFFECTS = {effect.name: effect for effect in (
    Effect("instantaneous-elasticity", "a free spring in series: part of the deformation "
           "appears at once", ("instant",), size={"k_inst": 5 * paper.K}),
    # flow over the 300 s hold: 10 % of F/k
    Effect("viscous-flow", "a dashpot in series: flow at F/b_flow, irrecoverable",
           ("flow",), size={"b_flow": 300.0 * paper.K / 0.10}),
    Effect("second-retardation", "a second Kelvin–Voigt element", ("kv2",),
           degenerate_with_material=True,
           size={"k2": 3 * paper.K, "b2": 3 * paper.K * 150.0}),
    Effect("load-ramp", "a load declared as a step but applied over a time t_ramp",
           ("ramp",), material=False, step_load_only=True, size={"t_ramp": 10.0}),
    Effect("baseline-offset", "a displacement offset x0 of the sensor zero", ("offset",),
           material=False, size={"x0": 5e-5}),
    Effect("sensor-drift", "an offset plus a drift linear in time, v_drift",
           ("offset", "drift"), material=False, size={"v_drift": 5e-5 / 300.0}),
    Effect("nonlinear-stiffness", "across specimens at two or more load levels: k changes "
           "with the load"),
)}


def effect_parts(effects):
    """The elements and terms a set of effects adds to the plain KV chain."""
    return frozenset(part for effect in effects for part in EFFECTS[effect].parts)

