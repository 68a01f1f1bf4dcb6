r"""Creep models of fruit flesh, as springs and dashpots in series.

Every model is a series chain of at most three kinds of element, and its creep
compliance J(t) [m/N] (displacement per unit step load) is their sum:

- an instantaneous spring ``k_inst`` [N/m]: :math:`1/k_{inst}`
- Kelvin–Voigt elements, spring ``k`` [N/m] parallel to dashpot ``b`` [N s/m]:
  :math:`\frac{1}{k}\left(1 - e^{-t/t_{rel}}\right)`, :math:`t_{rel} = b/k` [s]
- a free dashpot ``b_flow`` [N s/m] (viscous flow, irrecoverable): :math:`t / b_{flow}`

``kv`` is the paper's model (Mohsenin 1986, eq. 3 of Pinto & Ferraz 2018).
Under a load history F(t) the displacement is the Boltzmann superposition
:math:`x(t) = \int J(t-s)\,dF(s)`, computed exactly for a piecewise-linear load.
"""

from dataclasses import dataclass

import numpy as np
from scipy.integrate import cumulative_trapezoid

from peachcal.lab.superposition import kv_history

__all__ = ["CREEP_MODELS", "CreepModel", "ParameterSpec", "chain_elements", "chain_model",
           "creep_compliance", "creep_response"]


@dataclass(frozen=True, slots=True)
class ParameterSpec:
    """A model parameter: name, SI unit, kind (stiffness, damping, time), meaning."""

    name: str
    unit: str
    kind: str
    meaning: str


_K = ParameterSpec("k", "N/m", "stiffness", "stiffness of the (first) Kelvin–Voigt spring")
_B = ParameterSpec("b", "N s/m", "damping", "damping of the (first) Kelvin–Voigt dashpot")
_T = ParameterSpec("t_rel", "s", "time", "retardation time b/k of the (first) KV element")
_K_INST = ParameterSpec("k_inst", "N/m", "stiffness",
                        "free spring in series: the instantaneous (elastic) response F/k_inst")
_B_FLOW = ParameterSpec("b_flow", "N s/m", "damping",
                        "free dashpot in series: viscous flow at rate F/b_flow, irrecoverable")
_K2 = ParameterSpec("k2", "N/m", "stiffness", "stiffness of the second (slower) KV element")
_B2 = ParameterSpec("b2", "N s/m", "damping", "damping of the second (slower) KV element")
_T2 = ParameterSpec("t_rel2", "s", "time", "retardation time b2/k2 of the second KV element")


@dataclass(frozen=True, slots=True)
class CreepModel:
    """A series chain of elements.

    fitted : parameters the fit varies; derived : ``name -> (numerator, denominator)``
    ratios computed from them (the retardation times).
    """

    name: str
    description: str
    fitted: tuple
    derived: tuple = ()
    kv_pairs: tuple = (("k", "b"),)
    instant: str | None = None
    flow: str | None = None

    @property
    def parameters(self):
        return self.fitted + tuple(spec for spec, _, _ in self.derived)

    def elements(self, p):
        """``(instant compliance [m/N], [(k, t_rel), ...], b_flow or None)``."""
        instant = 1.0 / p[self.instant] if self.instant else 0.0
        kvs = [(p[k], p[b] / p[k]) for k, b in self.kv_pairs]
        flow = p[self.flow] if self.flow else None
        return instant, kvs, flow


CREEP_MODELS = {
    "kv": CreepModel("kv", "Kelvin–Voigt (the paper's model)", (_K, _B), ((_T, "b", "k"),)),
    "kv-instant": CreepModel("kv-instant", "free spring in series with Kelvin–Voigt",
                             (_K_INST, _K, _B), ((_T, "b", "k"),), instant="k_inst"),
    "burgers": CreepModel("burgers", "Kelvin–Voigt with a series dashpot (viscous flow)",
                          (_K, _B, _B_FLOW), ((_T, "b", "k"),), flow="b_flow"),
    "kv2": CreepModel("kv2", "two Kelvin–Voigt elements in series",
                      (_K, _B, _K2, _B2), ((_T, "b", "k"), (_T2, "b2", "k2")),
                      kv_pairs=(("k", "b"), ("k2", "b2"))),
    # the combinations the diagnosis tries (diagnose.py): Mohsenin's four-element Burgers
    # body and the two-element chains with a free spring and/or a free dashpot
    "burgers4": CreepModel("burgers4", "four-element Burgers body: free spring, Kelvin–Voigt "
                           "and free dashpot in series", (_K_INST, _K, _B, _B_FLOW),
                           ((_T, "b", "k"),), instant="k_inst", flow="b_flow"),
    "kv2-instant": CreepModel("kv2-instant", "free spring and two Kelvin–Voigt elements in "
                              "series", (_K_INST, _K, _B, _K2, _B2),
                              ((_T, "b", "k"), (_T2, "b2", "k2")),
                              kv_pairs=(("k", "b"), ("k2", "b2")), instant="k_inst"),
    "kv2-flow": CreepModel("kv2-flow", "two Kelvin–Voigt elements and a free dashpot in series",
                           (_K, _B, _K2, _B2, _B_FLOW), ((_T, "b", "k"), (_T2, "b2", "k2")),
                           kv_pairs=(("k", "b"), ("k2", "b2")), flow="b_flow"),
    "kv2-burgers4": CreepModel("kv2-burgers4", "free spring, two Kelvin–Voigt elements and a "
                               "free dashpot in series", (_K_INST, _K, _B, _K2, _B2, _B_FLOW),
                               ((_T, "b", "k"), (_T2, "b2", "k2")),
                               kv_pairs=(("k", "b"), ("k2", "b2")), instant="k_inst",
                               flow="b_flow"),
}


def chain_model(instant=False, n_kv=1, flow=False):
    """The name in :data:`CREEP_MODELS` of the series chain with a free spring (or not),
    ``n_kv`` Kelvin–Voigt elements (1 or 2) and a free dashpot (or not)."""
    for name, model in CREEP_MODELS.items():
        if (bool(model.instant), len(model.kv_pairs), bool(model.flow)) == (
                bool(instant), int(n_kv), bool(flow)):
            return name
    raise ValueError(f"no creep model with instant={instant}, {n_kv} KV elements, flow={flow}")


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
