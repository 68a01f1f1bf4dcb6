r"""Relaxation to creep: the creep compliance of a fitted Prony series, exactly, as the
series chain of peachcal's creep models (docs/relaxation.md).

The relaxation stiffness G(t) and the creep compliance J(t) of one linear material
satisfy :math:`\int_0^t G(t-s)\,J(s)\,ds = t`, equivalently
:math:`\int_{0^-}^t G(t-s)\,dJ(s) = 1` for t > 0 (the jump J(0) included), in Laplace
:math:`s^2 \hat G \hat J = 1`.
For :math:`G = k_e + \sum_i k_i e^{-a_i t}` (a_i = 1/tau_i),
:math:`s\hat G(s) = f(s) = k_e + \sum_i k_i s / (s + a_i)` and
:math:`s \hat J(s) = 1 / f(s)`: a ratio of two polynomials of degree N whose poles are
the N roots -lambda_j of f, one in each interval between the -a_i (they interlace) and
one in (-a_min, 0). Partial fractions give

.. math:: J(t) = \frac{1}{k_g} + \sum_j \frac{r_j}{\lambda_j}\left(1 - e^{-\lambda_j t}\right),
   \quad k_g = k_e + \sum_i k_i,\ r_j = 1 / f'(-\lambda_j)

a free spring k_inst = k_g (the glassy stiffness) in series with N Kelvin–Voigt
elements k_j = lambda_j / r_j, b_j = 1 / r_j, retardation times 1/lambda_j. One arm
(the SLS) is the ``kv-instant`` chain, two arms ``kv2-instant``, exactly; three or
more are fitted by ``kv2-instant`` on a log grid of times (an approximation, its
largest relative error reported). Standard errors by the delta method: the numerical
Jacobian of the map times the fit's covariance.
"""

import itertools

import numpy as np
from scipy.optimize import brentq, least_squares

from peachcal.errors import InputError
from peachcal.lab.creep import CREEP_MODELS, creep_compliance
from peachcal.lab.fit import Param

__all__ = ["creep_equivalent", "retardation_spectrum", "to_creep"]


def retardation_spectrum(k_e, arms):
    """The exact creep chain of a Prony series.

    Parameters
    ----------
    k_e : float
        Equilibrium stiffness [N/m], > 0.
    arms : sequence of (k_i [N/m], tau_i [s])
        The Maxwell arms.

    Returns
    -------
    k_inst : float
        The free spring [N/m] (glassy stiffness k_e + sum k_i).
    elements : list of (k [N/m], b [N s/m])
        The Kelvin–Voigt elements, fastest first (retardation time b/k [s]).
    """
    k = np.array([a[0] for a in arms], dtype=float)
    rates = 1.0 / np.array([a[1] for a in arms], dtype=float)
    order = np.argsort(rates)[::-1]  # fastest relaxation (largest a) first
    k, rates = k[order], rates[order]

    def f(s):
        return k_e + np.sum(k * s / (s + rates))

    def df(s):
        return np.sum(k * rates / (s + rates) ** 2)

    edges = [*(-rates), 0.0]  # -a_1 < -a_2 < ... < -a_N < 0
    roots = []
    for lo, hi in itertools.pairwise(edges):
        width = hi - lo
        a, b = lo + 1e-12 * width, hi - (1e-12 * width if hi != 0.0 else 0.0)
        roots.append(brentq(f, a, b, xtol=1e-14 * max(abs(lo), 1e-300), rtol=1e-13,
                            maxiter=500))
    elements = []
    for s in roots:
        lam, r = -s, 1.0 / df(s)
        elements.append((lam / r, 1.0 / r))
    elements.sort(key=lambda e: e[1] / e[0])
    return float(k_e + k.sum()), elements


def _arms_of(values, n_arms):
    k_e = values[0]
    return k_e, [(values[i], values[n_arms + i]) for i in range(1, n_arms + 1)]


def _creep_values(values, n_arms, times=None):
    """The creep parameters (model's fitted order) of the relaxation values
    (k_e, k_1..k_N, tau_1..tau_N)."""
    k_inst, elements = retardation_spectrum(*_arms_of(values, n_arms))
    if n_arms <= 2:
        return np.array([k_inst] + [x for e in elements for x in e])
    target = 1.0 / k_inst + sum((1.0 / kk) * -np.expm1(-times * kk / bb)
                                for kk, bb in elements)
    spec = CREEP_MODELS["kv2-instant"]
    first, last = elements[0], elements[-1]
    mid = elements[1:-1]
    k_fast = 1.0 / (1.0 / first[0] + sum(1.0 / e[0] for e in mid[: len(mid) // 2]))
    x0 = np.log([k_inst, k_fast, k_fast * first[1] / first[0], last[0], last[1]])
    names = [p.name for p in spec.fitted]

    def residual(x):
        p = dict(zip(names, np.exp(x), strict=True))
        return creep_compliance(spec, p, times) / target - 1.0

    fit = least_squares(residual, x0, method="lm", xtol=1e-12, ftol=1e-12)
    return np.exp(fit.x)


def _delta_cov(func, values, cov):
    """Covariance of func(values) by the delta method (central differences)."""
    v = np.asarray(values, dtype=float)
    y0 = func(v)
    jac = np.empty((y0.size, v.size))
    for i in range(v.size):
        h = 1e-6 * abs(v[i]) or 1e-9
        e = np.zeros_like(v)
        e[i] = h
        jac[:, i] = (func(v + e) - func(v - e)) / (2 * h)
    return y0, jac @ cov @ jac.T


def to_creep(fit):
    """The creep chain of a relaxation fit (the interconversion of the module doc).

    Parameters
    ----------
    fit : RelaxationFit
        A Prony-series fit (maxwell, maxwell2, prony) with k_e > 0.

    Returns
    -------
    dict
        ``model`` (``kv-instant`` for one arm, ``kv2-instant`` for more), ``parameters``
        {name: :class:`Param`} (k_inst, k [N/m], b [N s/m], t_rel [s], and k2, b2,
        t_rel2 of the slower element), ``exact`` (bool), ``max_rel_error`` (of the
        approximation for three arms or more, else 0), ``spectrum``: the exact
        retardation spectrum [{k, b, t_ret}].

    Raises
    ------
    InputError
        A Peleg fit (not a Prony series), or k_e not positive (the creep compliance
        then grows without bound: a flow element).
    """
    if fit.model == "peleg" or fit.n_arms < 1:
        raise InputError("Peleg's relaxation is not a Prony series and has no exact creep "
                         "compliance: fit maxwell, maxwell2 or prony for the interconversion",
                         key="model")
    n = fit.n_arms
    names = ["k_e"] + [f"k_{i}" for i in range(1, n + 1)] + [f"tau_{i}" for i in
                                                             range(1, n + 1)]
    values = np.array([fit.value(name) for name in names])
    if not values[0] > 0:
        raise InputError("k_e is not positive: the creep compliance of this relaxation "
                         "grows without bound (a free dashpot), not a creep chain of "
                         "peachcal", key="k_e")
    model = "kv-instant" if n == 1 else "kv2-instant"
    spec = CREEP_MODELS[model]
    k_inst, elements = retardation_spectrum(*_arms_of(values, n))
    longest = max(b / k for k, b in elements)
    times = np.geomspace(1e-3 * min(b / k for k, b in elements), 10 * longest, 200)

    def func(v):
        return _creep_values(v, n, times)

    cov = None
    if fit.covariance is not None:
        index = [fit.names.index(name) for name in names]
        cov = fit.covariance[np.ix_(index, index)]
    if cov is None:
        creep, ccov = func(values), None
    else:
        creep, ccov = _delta_cov(func, values, cov)
    parameters = {}
    fitted = [p.name for p in spec.fitted]
    for i, name in enumerate(fitted):
        se = None if ccov is None else float(np.sqrt(max(ccov[i, i], 0.0)))
        parameters[name] = Param(float(creep[i]), se, spec.fitted[i].unit)
    # the retardation times b/k, their standard errors by the delta method too
    for derived, num, den in spec.derived:
        i, j = fitted.index(num), fitted.index(den)
        value = creep[i] / creep[j]
        se = None
        if ccov is not None:
            grad = np.zeros(len(fitted))
            grad[i], grad[j] = 1.0 / creep[j], -creep[i] / creep[j] ** 2
            se = float(np.sqrt(max(grad @ ccov @ grad, 0.0)))
        parameters[derived.name] = Param(float(value), se, derived.unit)
    error = 0.0
    if n > 2:
        exact = 1.0 / k_inst + sum((1.0 / k) * -np.expm1(-times * k / b) for k, b in elements)
        approx = creep_compliance(spec, {p: parameters[p].value for p in fitted}, times)
        error = float(np.max(np.abs(approx / exact - 1.0)))
    return {"model": model, "parameters": parameters, "exact": n <= 2,
            "max_rel_error": error,
            "spectrum": [{"k": float(k), "b": float(b), "t_ret": float(b / k)}
                         for k, b in elements],
            "k_inst": float(k_inst)}


def creep_equivalent(fit):
    """The creep-section entry (docs/formats.md, ``creep``'s shape) of a relaxation fit:
    the :func:`to_creep` chain, marked ``source: relaxation``, with the equivalent
    creep test calibrate-dem runs: load k_e d0 [N] (the force that holds d0 at
    equilibrium) and a duration of the hold stretched by the ratio of the slowest
    retardation to the slowest relaxation time [s]."""
    creep = to_creep(fit)
    test = fit.test
    tau_max = max(fit.value(f"tau_{i}") for i in range(1, fit.n_arms + 1))
    t_ret_max = max(e["t_ret"] for e in creep["spectrum"])
    return {
        "sample_id": test.sample_id,
        "model": creep["model"],
        "source": "relaxation",
        "parameters": {name: p.to_dict() for name, p in creep["parameters"].items()},
        "interconversion": {"exact": creep["exact"], "max_rel_error": creep["max_rel_error"],
                            "from_model": fit.model, "spectrum": creep["spectrum"]},
        "load": {"force_N": float(fit.value("k_e") * test.d0), "step": True,
                 "duration_s": float(test.hold_duration * t_ret_max / tau_max),
                 "equivalent": "k_e * d0 held; the relaxation hold stretched by "
                               "t_ret_max / tau_max"},
        "specimen": {"height_m": test.specimen_height, "diameter_m": test.specimen_diameter},
    }
