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
from scipy.integrate import cumulative_trapezoid
from scipy.optimize import least_squares, lsq_linear

from peachcal.lab.superposition import kv_history

__all__ = ["ABSENT", "load_path", "projected_start"]

#: compliance of an element the data do not support, relative to the plain KV's
ABSENT = 1e-2
#: ridge of the linear solve, relative to the data's norm (a bias of ~1e-8 of the RSS)
RIDGE = 1e-4
#: retardation times on the coarse grid
_GRID = 16


def load_path(test, times, extras):
    """(t, force, step, inserted indices) of the load a chain with the extra terms
    ``extras`` feels, for the load times in ``times`` (``t_ramp``, ``t_on``): a declared
    step ramped over t_ramp; a force history whose load lands at t_on (two knots
    inserted at ``inserted``, to be deleted from the response); else the test's own.
    lab/fit.model_curve and the projection both build the load here."""
    if "ramp" in extras and test.step_load:
        return test.t, test.force * np.clip(test.t / times["t_ramp"], 0.0, 1.0), False, None
    if "onset" in extras and "t_on" in times:
        i = test.onset_index
        t = np.insert(test.t, i, [times["t_on"], times["t_on"]])
        return t, np.insert(test.force, i, [0.0, test.force[i]]), False, [i, i + 1]
    return test.t, test.force, test.step_load, None


def _columns(model, test, extras, taus, times):
    """Design matrix: one column per compliance (instant, KV elements, flow), then the
    offset and the drift; and the lower bounds (0 for compliances, -inf otherwise)."""
    t, force, step, inserted = load_path(test, times, extras)
    columns = []
    if model.instant:
        columns.append(force)
    for tau in taus:
        columns.append(-force * np.expm1(-t / tau) if step else kv_history(t, force, tau))
    if model.flow:
        columns.append(force * t if step else cumulative_trapezoid(force, t, initial=0.0))
    if inserted is not None:
        columns = [np.delete(c, inserted) for c in columns]
    n_compliance = len(columns)
    if "offset" in extras:
        columns.append(np.ones_like(test.t))
    if "drift" in extras:
        columns.append(test.t - test.t[0])
    lower = np.r_[np.zeros(n_compliance), np.full(len(columns) - n_compliance, -np.inf)]
    return np.column_stack(columns), lower


def _solve(a, y, lower):
    """Bounded linear least squares on unit-norm columns: (coefficients, residual).

    A small ridge (:data:`RIDGE` on the unit-norm columns) keeps the solution finite
    where two columns coincide on the protocol (a flow dashpot and a drift under a
    declared step: F t and t): the unregularised solver splits such a pair into two
    huge opposite coefficients, whose cancellation the full fit then loses."""
    norm = np.linalg.norm(a, axis=0)
    norm[norm == 0] = 1.0
    scaled = a / norm
    m = scaled.shape[1]
    augmented = np.vstack([scaled, RIDGE * np.linalg.norm(y) * np.eye(m)])
    target = np.r_[y, np.zeros(m)]
    if np.all(np.isinf(lower)):
        c = np.linalg.lstsq(augmented, target, rcond=None)[0]
    else:
        c = lsq_linear(augmented, target, bounds=(lower, np.inf), method="bvls").x
    return c / norm, scaled @ c - y


def projected_start(model, test, extras, kv):
    """Start values of ``model`` (+ ``extras``) for lab/fit._minimize, from the plain KV
    fit ``kv`` (``{"k", "b", "duration"}``).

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
    # the nonlinear times, as (name, start, lower, upper), searched in these variables
    load = []
    if "ramp" in extras and test.step_load:
        load.append(("t_ramp", 0.02 * duration, 1e-3 * duration, 0.2 * duration))
    if "onset" in extras and test.onset_window is not None and (
            not model.instant or test.recovery.any()):
        lo, hi = test.onset_window
        load.append(("t_on", 0.5 * (lo + hi), lo, hi))
    fixed = {}
    if "onset" in extras and test.onset_window is not None and not any(
            name == "t_on" for name, *_ in load):
        fixed["t_on"] = 0.5 * sum(test.onset_window)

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
    if n_kv == 1:
        candidates = [np.r_[g, load_start] for g in grid]
    else:
        candidates = [np.r_[g1, g2, load_start] for i, g1 in enumerate(grid)
                      for g2 in grid[i + 1:]]
    scores = [float(np.sum(projected(z)[1] ** 2)) for z in candidates]
    z0 = candidates[int(np.argmin(scores))]
    lower = np.r_[np.full(n_kv, grid[0] - 1.0), [lo for _, _, lo, _ in load]]
    upper = np.r_[np.full(n_kv, grid[-1] + 1.0), [hi for _, _, _, hi in load]]
    refined = least_squares(lambda z: projected(z)[1], np.clip(z0, lower, upper),
                            bounds=(lower, upper), x_scale="jac", max_nfev=200)
    taus, times = unpack(refined.x)
    c, _ = projected(refined.x)
    if not np.all(np.isfinite(c)):
        return None
    absent = ABSENT / kv["k"]
    c = list(c)
    start = {}
    if model.instant:
        start[model.instant] = 1.0 / max(c.pop(0), absent)
    for (k_name, b_name), tau in zip(model.kv_pairs, taus, strict=True):
        k = 1.0 / max(c.pop(0), absent)
        start[k_name], start[b_name] = k, k * float(tau)
    if model.flow:
        start[model.flow] = 1.0 / max(c.pop(0), absent / duration)
    if "offset" in extras:
        start["x0"] = float(c.pop(0))
    if "drift" in extras:
        start["v_drift"] = float(c.pop(0))
    start.update(times)
    return start
