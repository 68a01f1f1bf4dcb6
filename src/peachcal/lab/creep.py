r"""Creep models of fruit flesh, as springs and dashpots in series.

Every model is a series chain of at most three kinds of element, and its creep
compliance J(t) [m/N] (displacement per unit step load) is their sum:

- an instantaneous spring ``k_inst`` [N/m]: :math:`1/k_{inst}`
- Kelvin–Voigt elements, spring ``k`` [N/m] parallel to dashpot ``b`` [N s/m]:
  :math:`\frac{1}{k}\left(1 - e^{-t/t_{rel}}\right)`, :math:`t_{rel} = b/k` [s]
- a free dashpot ``b_flow`` [N s/m] (viscous flow, irrecoverable): :math:`t / b_{flow}`

The chains, their names and their elements are the catalogue's (lab/catalogue.py); a
chain holds at most one spring and one dashpot (two in series act as one).
``kv`` is the paper's model (Mohsenin 1986, eq. 3 of Pinto & Ferraz 2018).
Under a load history F(t) the displacement is the Boltzmann superposition
:math:`x(t) = \int J(t-s)\,dF(s)`, computed exactly for a piecewise-linear load.
"""

from dataclasses import dataclass

import numpy as np
from scipy.integrate import cumulative_trapezoid

from peachcal.lab.catalogue import CHAINS, ParameterSpec, chain_of
from peachcal.lab.superposition import kv_history

__all__ = ["CREEP_MODELS", "CreepModel", "ParameterSpec", "chain_elements", "chain_model",
           "creep_compliance", "creep_response"]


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

    @classmethod
    def of(cls, chain):
        """The model of a catalogue :class:`~peachcal.lab.catalogue.Chain`."""
        parts = chain.parts
        one = {kind: next((e.parameters[0].name for e in parts if e.kind == kind), None)
               for kind in ("spring", "dashpot")}
        return cls(chain.name, chain.description,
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


#: the creep models by name, one per chain of the catalogue
CREEP_MODELS = {name: CreepModel.of(chain) for name, chain in CHAINS.items()}


def chain_model(instant=False, n_kv=1, flow=False):
    """The name in :data:`CREEP_MODELS` of the series chain with a free spring (or not),
    ``n_kv`` Kelvin–Voigt elements (1 or 2) and a free dashpot (or not)."""
    if int(n_kv) not in (1, 2):
        raise ValueError(f"no creep model with instant={instant}, {n_kv} KV elements, "
                         f"flow={flow}")
    present = {"instant": instant, "kv2": int(n_kv) == 2, "flow": flow}
    return chain_of(name for name, there in present.items() if there)


def chain_elements(name):
    """``(instant, n_kv, flow)`` of the model ``name``: the inverse of :func:`chain_model`."""
    model = CREEP_MODELS[name]
    return bool(model.instant), len(model.kv_pairs), bool(model.flow)


def creep_compliance(model, p, t):
    """Creep compliance J(t) [m/N] of ``model`` with parameters ``p`` at times t >= 0 [s]."""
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
    if step_load:
        return force * creep_compliance(model, p, t)
    instant, kvs, flow = model.elements(p)
    x = instant * force
    for k, tau in kvs:
        x = x + kv_history(t, force, tau) / k
    if flow is not None:
        x = x + cumulative_trapezoid(force, t, initial=0.0) / flow
    return x
