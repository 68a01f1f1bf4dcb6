r"""Starting points for the creep fits by variable projection.

Every creep model of :mod:`lab.creep`, with the extra terms of the diagnosis, is linear
in its compliances once its times are fixed:

.. math::

    x(t) = \frac{F(t)}{k_{inst}} + \sum_j \frac{1}{k_j} y_j(t; t_{rel,j})
           + \frac{1}{b_{flow}} \int_0^t F\,ds + x_0 + v_{drift} (t - t_0)

where :math:`y_j` is the response of a unit-compliance Kelvin–Voigt element of
retardation time :math:`t_{rel,j}` to the load history (:mod:`lab.superposition`; the
closed form for a declared step). The times (:math:`t_{rel,j}`, the ramp's rise time,
the load onset) are the only nonlinear parameters. For given times the compliances
follow from a bounded linear least-squares problem (compliances >= 0, offset and drift
free; scipy's ``lsq_linear``), so the search runs over one to four times instead of up
to eight parameters (Golub & Pereyra 1973, variable projection). A coarse grid of
retardation times finds the basin, ``scipy.optimize.least_squares`` refines the times
on the projected residual, and the result is handed to the full fit (lab/fit.py) as
its start, which then converges in a few iterations and gives the standard errors.

Why. The full least-squares fit of a two-element chain from fixed seeds crawls along
the degenerate valleys of the chain (a second element as fast as a spring or as slow
as a dashpot) and took 5-30 s on a 10 Hz, 630 s creep-recovery curve; the diagnosis
fits a dozen such chains per curve.

An element the data do not support gets compliance 0 here; its start is then a stiff
element (:data:`ABSENT`) that the full fit may keep or revive.
"""

import numpy as np
from scipy.linalg import qr
from scipy.optimize import least_squares, lsq_linear

from peachcal.lab.catalogue import TERMS

__all__ = ["ABSENT", "linear_terms", "load_path", "projected_start"]

#: compliance of an element the data do not support, relative to the plain KV's
ABSENT = 1e-2
#: ridge of the linear solve, relative to the data's norm (a bias of ~1e-8 of the RSS)
RIDGE = 1e-4
#: retardation times on the coarse grid
_GRID = 16


def load_path(test, times, extras):
    """(t, force, step, inserted indices) of the load a chain with the extra terms
    ``extras`` feels, for the load times in ``times`` (``t_ramp``, ``t_on``): the load
    of the first load-time term of the catalogue (lab/catalogue.TERMS) among ``extras``
    that applies to the test (a declared step ramped over t_ramp; a force history whose
    load lands at t_on, two knots inserted at ``inserted``, to be deleted from the
    response); else the test's own. lab/fit.model_curve and the projection both build
    the load here."""
    for term in TERMS.values():
        if (term.load is not None and term.name in extras and term.parameter.name in times
                and term.applies(test)):
            return term.load(test, times[term.parameter.name])
    return test.t, test.force, test.step_load, None


def linear_terms(extras):
    """The linear terms (offset, drift) among ``extras``, in the catalogue's order."""
    return [term for term in TERMS.values() if term.column is not None and term.name in extras]


def _columns(model, test, extras, taus, times):
    """Design matrix: one column per compliance (the chain's elements: spring, KV
    elements at the retardation times ``taus``, dashpot), then the linear terms; and the
    lower bounds (0 for compliances, -inf otherwise)."""
    t, force, step, inserted = load_path(test, times, extras)
    taus = iter(taus)
    columns = [element.column(t, force, step, next(taus) if element.kind == "kv" else None)
               for element in model.parts]
    if inserted is not None:
        columns = [np.delete(c, inserted) for c in columns]
    n_compliance = len(columns)
    columns += [term.column(test) for term in linear_terms(extras)]
    lower = np.r_[np.zeros(n_compliance), np.full(len(columns) - n_compliance, -np.inf)]
    return np.column_stack(columns), lower


def _solve(a, y, lower, reduced=False):
    """Bounded linear least squares on unit-norm columns: (coefficients, residual).

    A small ridge (:data:`RIDGE` on the unit-norm columns) keeps the solution finite
    where two columns coincide on the protocol (a flow dashpot and a drift under a
    declared step: F t and t): the unregularised solver splits such a pair into two
    huge opposite coefficients, whose cancellation the full fit then loses.
    ``reduced``: solve the same problem on its m x m triangular factor (QR of the
    augmented matrix; the same minimum, in O(n m^2) once instead of the bounded
    solver's iterations over n rows: lab/spectrum.py's searches over long curves)."""
    norm = np.linalg.norm(a, axis=0)
    norm[norm == 0] = 1.0
    scaled = a / norm
    m = scaled.shape[1]
    augmented = np.vstack([scaled, RIDGE * np.linalg.norm(y) * np.eye(m)])
    target = np.r_[y, np.zeros(m)]
    if reduced:
        # R of [A | y] holds A's factor and the first m entries of Q^T y: Q is never
        # formed (numpy's qr forms it: 4x slower on one thread, and 50x when a busy
        # machine's BLAS threads fight over the cores)
        r = qr(np.column_stack([augmented, target]), mode="r", check_finite=False)[0]
        augmented, target = r[:m, :m], r[:m, m]
    if np.all(np.isinf(lower)):
        c = np.linalg.lstsq(augmented, target, rcond=None)[0]
    else:
        c = lsq_linear(augmented, target, bounds=(lower, np.inf), method="bvls").x
    return c / norm, scaled @ c - y


def projected_start(model, test, extras, kv, taus=None):
    """Start values of ``model`` (+ ``extras``) for lab/fit._minimize, from the plain KV
    fit ``kv`` (``{"k", "b", "duration"}``); ``taus``: the retardation times [s] to
    refine from (a Prony series's, lab/spectrum.py) in place of the coarse grid's.

    Returns a dict of every fitted parameter and extra term, or None when the projected
    problem is degenerate (the full fit then starts from its fixed seeds).
    """
    rows = np.ones(test.t.size, dtype=bool)
    if test.zero_sample is not None:
        rows[test.zero_sample] = False  # before or after the jump: the full fit decides
    y = test.x[rows]
    n_kv = len(model.kv_pairs)
    duration = kv["duration"]
    dt = float(np.median(np.diff(test.t)))
    tau_lo, tau_hi = max(dt / 2, duration * 1e-4), 10 * duration
    # the nonlinear times, as (name, start, lower, upper), searched in these variables;
    # a held one is fixed at its start
    load, fixed = [], {}
    for term in TERMS.values():
        if term.load is None or term.name not in extras or not term.applies(test):
            continue
        name, start = term.parameter.name, term.start(test)
        if term.held is not None and term.held(model, test):
            fixed[name] = start
        else:
            load.append((name, start, *term.bounds(test)))

    def unpack(z):
        taus = np.sort(np.exp(z[:n_kv]))
        times = dict(fixed)
        times.update({name: float(v) for (name, *_), v in zip(load, z[n_kv:], strict=True)})
        return taus, times

    def projected(z):
        taus, times = unpack(z)
        a, lower = _columns(model, test, extras, taus, times)
        return _solve(a[rows], y, lower)

    grid = np.log(np.geomspace(tau_lo, tau_hi, _GRID))
    load_start = [start for _, start, _, _ in load]
    if taus is not None:
        candidates = [np.r_[np.log(np.sort(taus)), load_start]]
    elif n_kv == 1:
        candidates = [np.r_[g, load_start] for g in grid]
    else:
        candidates = [np.r_[g1, g2, load_start] for i, g1 in enumerate(grid)
                      for g2 in grid[i + 1:]]
    scores = [float(np.sum(projected(z)[1] ** 2)) for z in candidates]
    z0 = candidates[int(np.argmin(scores))]
    low, high = grid[0] - 1.0, grid[-1] + 1.0
    if taus is not None:
        low, high = min(low, float(z0[:n_kv].min()) - 1.0), max(high, float(z0[:n_kv].max()) + 1.0)
    lower = np.r_[np.full(n_kv, low), [lo for _, _, lo, _ in load]]
    upper = np.r_[np.full(n_kv, high), [hi for _, _, _, hi in load]]
    refined = least_squares(lambda z: projected(z)[1], np.clip(z0, lower, upper),
                            bounds=(lower, upper), x_scale="jac", max_nfev=200)
    taus, times = unpack(refined.x)
    c, _ = projected(refined.x)
    if not np.all(np.isfinite(c)):
        return None
    absent = ABSENT / kv["k"]
    c = list(c)
    start = {}
    taus = iter(taus)
    for element in model.parts:
        start.update(element.from_compliance(
            c.pop(0), next(taus) if element.kind == "kv" else None, absent, duration))
    for term in linear_terms(extras):
        start[term.parameter.name] = float(c.pop(0))
    start.update(times)
    return start
