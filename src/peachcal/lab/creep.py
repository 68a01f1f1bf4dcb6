r"""Creep models of fruit flesh, as springs and dashpots in series.

Every model is a series chain of at most three kinds of element, and its creep
compliance J(t) [m/N] (displacement per unit step load) is their sum:

- an instantaneous spring ``k_inst`` [N/m]: :math:`1/k_{inst}`
- Kelvin–Voigt elements, spring ``k`` [N/m] parallel to dashpot ``b`` [N s/m]:
  :math:`\frac{1}{k}\left(1 - e^{-t/t_{rel}}\right)`, :math:`t_{rel} = b/k` [s]
- a free dashpot ``b_flow`` [N s/m] (viscous flow, irrecoverable): :math:`t / b_{flow}`

The chains, their names and their elements are the catalogue's (lab/catalogue.py); a
chain holds at most one spring and one dashpot (two in series act as one). A Prony
series (``prony``, ``prony-flow``: lab/catalogue.SPECTRA) is the same chain with any
number N of Kelvin–Voigt modes, ``k, b``, ``k2, b2``, ``k3, b3``, ...
(:func:`prony_model`; lab/spectrum.py chooses N); the fractional models are
lab/fractional.py's, whose compliance and response :func:`creep_compliance` and
:func:`creep_response` hand over to them.
``kv`` is the paper's model (Mohsenin 1986, eq. 3 of Pinto & Ferraz 2018).
Under a load history F(t) the displacement is the Boltzmann superposition
:math:`x(t) = \int J(t-s)\,dF(s)`, computed exactly for a piecewise-linear load.
"""

from dataclasses import dataclass, field

import numpy as np
from scipy.integrate import cumulative_trapezoid

from peachcal.lab.catalogue import CHAINS, ELEMENTS, SPECTRA, ParameterSpec, chain_of, prony_element
from peachcal.lab.fractional import FRACTIONAL_MODELS
from peachcal.lab.superposition import kv_history

__all__ = ["CREEP_MODELS", "CreepModel", "ParameterSpec", "chain_elements", "chain_model",
           "creep_compliance", "creep_response", "model_for", "prony_model"]


@dataclass(frozen=True, slots=True)
class CreepModel:
    """A series chain of elements (lab/catalogue.py's :class:`Chain`, as the fits use it).

    fitted : parameters the fit varies; derived : ``(spec, numerator, denominator)``
    ratios computed from them (the retardation times); parts : the chain's
    :class:`~peachcal.lab.catalogue.Element` records, spring, KV elements, dashpot.
    """

    name: str
    description: str
    fitted: tuple
    derived: tuple = ()
    kv_pairs: tuple = (("k", "b"),)
    instant: str | None = None
    flow: str | None = None
    parts: tuple = ()
    #: ``{parameter: (lower, upper)}`` of a fit where not (0, inf)
    bounds: dict = field(default_factory=dict)

    @classmethod
    def of(cls, chain):
        """The model of a catalogue :class:`~peachcal.lab.catalogue.Chain`."""
        return cls.of_parts(chain.name, chain.description, chain.parts)

    @classmethod
    def of_parts(cls, name, description, parts):
        """The model of the elements ``parts`` in series (spring, KV elements, dashpot)."""
        one = {kind: next((e.parameters[0].name for e in parts if e.kind == kind), None)
               for kind in ("spring", "dashpot")}
        return cls(name, description,
                   tuple(p for e in parts for p in e.parameters),
                   tuple(e.derived for e in parts if e.kind == "kv"),
                   tuple((e.parameters[0].name, e.parameters[1].name)
                         for e in parts if e.kind == "kv"),
                   one["spring"], one["dashpot"], parts)

    @property
    def parameters(self):
        return self.fitted + tuple(spec for spec, _, _ in self.derived)

    def elements(self, p):
        """``(instant compliance [m/N], [(k, t_rel), ...], b_flow or None)``."""
        instant = 1.0 / p[self.instant] if self.instant else 0.0
        kvs = [(p[k], p[b] / p[k]) for k, b in self.kv_pairs]
        flow = p[self.flow] if self.flow else None
        return instant, kvs, flow


def prony_model(n_modes, instant=False, flow=False, name=None):
    """The Prony series of ``n_modes`` Kelvin–Voigt modes (lab/catalogue.prony_element:
    k, b; k2, b2; k3, b3; ...), with a free spring and/or a free dashpot in series;
    named ``name`` (default ``prony`` or ``prony-flow``)."""
    if int(n_modes) < 1:
        raise ValueError(f"a Prony series has at least one mode, got {n_modes}")
    name = name or ("prony-flow" if flow else "prony")
    parts = (*([ELEMENTS["instant"]] if instant else []),
             *(prony_element(i) for i in range(1, int(n_modes) + 1)),
             *([ELEMENTS["flow"]] if flow else []))
    return CreepModel.of_parts(name, SPECTRA[name].description if name in SPECTRA else name,
                               parts)


#: the creep models by name: one per chain of the catalogue, then the broad spectra
#: (a Prony series as its one-mode model: the parameters every fit of it has; a fit's
#: own model holds its N modes, :func:`model_for`)
CREEP_MODELS = {name: CreepModel.of(chain) for name, chain in CHAINS.items()} | {
    name: (prony_model(1, flow=spectrum.flow, name=name) if spectrum.kind == "prony"
           else FRACTIONAL_MODELS[name]) for name, spectrum in SPECTRA.items()}


def model_for(name, p):
    """The model ``name`` of :data:`CREEP_MODELS` that the parameters ``p`` (names) are
    of: a Prony series with as many modes as ``p`` has (k, k2, k3, ...) and a free
    spring where ``p`` has k_inst; every other model as it is."""
    if name not in SPECTRA or SPECTRA[name].kind != "prony":
        return CREEP_MODELS[name]
    n = 1
    while f"k{n + 1}" in p:
        n += 1
    return prony_model(n, instant="k_inst" in p, flow=SPECTRA[name].flow, name=name)


def chain_model(instant=False, n_kv=1, flow=False):
    """The name in :data:`CREEP_MODELS` of the series chain with a free spring (or not),
    ``n_kv`` Kelvin–Voigt elements (1 or 2) and a free dashpot (or not)."""
    if int(n_kv) not in (1, 2):
        raise ValueError(f"no creep model with instant={instant}, {n_kv} KV elements, "
                         f"flow={flow}")
    present = {"instant": instant, "kv2": int(n_kv) == 2, "flow": flow}
    return chain_of(name for name, there in present.items() if there)


def chain_elements(name):
    """``(instant, n_kv, flow)`` of the chain ``name``: the inverse of :func:`chain_model`."""
    model = CREEP_MODELS[name]
    return bool(model.instant), len(model.kv_pairs), bool(model.flow)


def creep_compliance(model, p, t):
    """Creep compliance J(t) [m/N] of ``model`` with parameters ``p`` at times t >= 0 [s]."""
    if hasattr(model, "compliance"):  # a fractional model (lab/fractional.py)
        return model.compliance(p, t)
    t = np.asarray(t, dtype=float)
    instant, kvs, flow = model.elements(p)
    j = np.full_like(t, instant)
    for k, tau in kvs:
        j -= np.expm1(-t / tau) / k
    if flow is not None:
        j += t / flow
    return j


def creep_response(model, p, t, force, step_load):
    """Displacement [m] under ``force`` [N] sampled at ``t`` [s].

    ``step_load``: the force is a step applied at t = 0 (closed form F*J(t));
    otherwise the sampled history is superposed (see :mod:`superposition`).
    """
    if hasattr(model, "response"):  # a fractional model (lab/fractional.py)
        return model.response(p, t, force, step_load)
    if step_load:
        return force * creep_compliance(model, p, t)
    instant, kvs, flow = model.elements(p)
    x = instant * force
    for k, tau in kvs:
        x = x + kv_history(t, force, tau) / k
    if flow is not None:
        x = x + cumulative_trapezoid(force, t, initial=0.0) / flow
    return x
