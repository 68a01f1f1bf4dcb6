r"""Stress relaxation of fruit flesh: the test record, its reader, the relaxation models
and their fits (docs/relaxation.md).

A relaxation test holds a displacement d(t) [m] on the specimen and records the force
F(t) [N]. For a deformation held at d0 from t = 0, F(t) = d0 G(t), with G(t) the
relaxation stiffness [N/m]; for a ramp and hold (a ``displacement_mm`` column) the
force is the Boltzmann superposition :math:`F(t) = \int_0^t G(t-s)\,\dot d(s)\,ds`,
exact for the sampled displacement taken as piecewise linear.

Models (:data:`RELAXATION_MODELS`):

- ``maxwell``: the standard linear solid, an equilibrium spring k_e parallel to one
  Maxwell arm (spring k_1, relaxation time tau_1): :math:`G = k_e + k_1 e^{-t/\tau_1}`;
- ``maxwell2``: two arms; ``prony``: N arms, N (1-4) chosen by BIC;
- ``peleg``: Peleg's normalized relaxation (Peleg 1979, 1980), held tests only,
  :math:`F_0 t / (F_0 - F(t)) = k_1 + k_2 t`, fitted on F itself (F0 [N], k1 [s], k2
  [1]; the residual force share 1 - 1/k2). A different parameterization, not a
  Prony series: ``auto`` chooses among the Prony series only.

The record and its reader are in :mod:`peachcal.lab.relaxation_load` (re-exported
here). The fits are nonlinear least squares (scipy ``least_squares`` on the logarithms of
the stiffnesses and times), started from the variable-projection optimum over a grid
of relaxation times; standard errors from the covariance scaled by the residual
variance. The diagnosis and the interconversion to creep are in
:mod:`peachcal.lab.relaxation_creep`.
"""

from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import least_squares, lsq_linear

from peachcal.errors import InputError
from peachcal.lab.fit import Param, information_criteria, residual_structure
from peachcal.lab.relaxation_load import RelaxationTest, read_relaxation_csv
from peachcal.lab.superposition import kv_history
from peachcal.lab.threads import one_blas_thread

__all__ = ["MAX_ARMS", "RELAXATION_MODELS", "RelaxationFit", "RelaxationTest",
           "fit_relaxation", "read_relaxation_csv", "relaxation_force"]

#: the models of fit-relaxation (``auto``: the Prony series BIC prefers)
RELAXATION_MODELS = ("maxwell", "maxwell2", "prony", "peleg")
#: most Maxwell arms a Prony fit tries
MAX_ARMS = 4
#: extra terms of the diagnosis: name -> (parameter, unit)
EXTRA_TERMS = {"offset": ("F_offset", "N"), "drift": ("v_drift", "N/s"),
               "ramp": ("t_ramp", "s")}


# --- models -----------------------------------------------------------------------------


def _path(test, t_ramp=None):
    """(times, displacement, held closed form?) of the test; a ramp of a held test
    inserted as the history d0 min(t/t_ramp, 1)."""
    if t_ramp is None:
        return test.displacement, test.held
    return test.d0 * np.clip(test.t / t_ramp, 0.0, 1.0), False


def _arm(test, tau, t_ramp=None):
    """Force per unit arm stiffness [m] of a Maxwell arm with relaxation time tau."""
    with np.errstate(divide="ignore", over="ignore", invalid="ignore"):
        return np.nan_to_num(_arm_force(test, tau, t_ramp), nan=0.0, posinf=0.0)


def _arm_force(test, tau, t_ramp):
    t = test.t
    if test.held and t_ramp is not None:  # closed form of a linear ramp from t = 0
        rate = test.d0 / t_ramp
        rising = rate * tau * -np.expm1(-np.maximum(t, 0.0) / tau)
        after = rate * tau * (np.exp(-(t - t_ramp) / tau) - np.exp(-t / tau))
        return np.where(t <= t_ramp, rising, after)
    if test.held:
        return test.d0 * np.exp(-t / tau)
    # tau m' + m = tau d': m = d - y with tau y' + y = d (the KV recursion)
    return test.displacement - kv_history(t, test.displacement, tau)


def _columns(test, taus, extras, t_ramp):
    d = test.d0 * np.clip(test.t / t_ramp, 0.0, 1.0) if t_ramp is not None else \
        test.displacement
    cols = [d] + [_arm(test, tau, t_ramp) for tau in taus]
    if "offset" in extras:
        cols.append(np.ones_like(test.t))
    if "drift" in extras:
        cols.append(test.t - test.t[0])
    return np.column_stack(cols)


def relaxation_force(test, stiffnesses, taus, extras=None, t_ramp=None):
    """Force [N] at the test's samples of the Prony series k_e = stiffnesses[0], arms
    (stiffnesses[i], taus[i - 1]) [N/m, s]; ``extras``: {"offset": F [N], "drift":
    [N/s]}; ``t_ramp`` [s]: the held deformation applied as a linear ramp."""
    extras = extras or {}
    cols = _columns(test, taus, extras, t_ramp)
    coef = list(stiffnesses) + [extras[k] for k in ("offset", "drift") if k in extras]
    return cols @ np.asarray(coef, dtype=float)


def peleg_force(t, f0, k1, k2):
    """Peleg's relaxation F(t) = F0 (1 - t / (k1 + k2 t)) [N]."""
    return f0 * (1.0 - t / (k1 + k2 * t))


# --- fits -------------------------------------------------------------------------------


@dataclass(eq=False)
class RelaxationFit:
    """One relaxation fit: parameters (:class:`Param`, SI), their covariance in the
    order of ``names``, statistics, the fit ``curve`` and ``residual`` [N] at test.t."""

    test: RelaxationTest
    model: str
    n_arms: int
    names: list
    parameters: dict
    covariance: np.ndarray | None
    statistics: dict
    converged: bool
    curve: np.ndarray
    residual: np.ndarray
    residual_tests: dict
    extras: tuple = ()
    diagnosis: dict | None = None
    warnings: list = field(default_factory=list)

    @property
    def correlations(self):
        out = {}
        cov = self.covariance
        for i, a in enumerate(self.names):
            for j in range(i + 1, len(self.names)):
                r = None
                if cov is not None and cov[i, i] > 0 and cov[j, j] > 0:
                    r = float(cov[i, j] / np.sqrt(cov[i, i] * cov[j, j]))
                out[f"{a},{self.names[j]}"] = r
        return out

    def value(self, name):
        return self.parameters[name].value


def arm_names(n_arms):
    return ["k_e"] + [f"k_{i}" for i in range(1, n_arms + 1)] + \
        [f"tau_{i}" for i in range(1, n_arms + 1)]


def _tau_grid(test, size=48):
    positive = test.t[test.t > test.hold_start]
    dt = float(np.median(np.diff(test.t)))
    lo = max(dt, float(positive[0] - test.hold_start) if positive.size else dt, 1e-4)
    return np.geomspace(lo, 2.0 * (test.t[-1] - test.t[0]), size)


def _projected(test, taus, extras, t_ramp):
    """RSS and coefficients of the linear least squares at fixed relaxation times
    (stiffnesses >= 0, offset and drift free)."""
    a = _columns(test, taus, extras, t_ramp)
    scale = np.maximum(np.abs(a).max(axis=0), 1e-300)
    n_k = 1 + len(taus)
    lower = np.r_[np.zeros(n_k), np.full(a.shape[1] - n_k, -np.inf)]
    sol = lsq_linear(a / scale, test.force, bounds=(lower, np.inf), method="bvls")
    coef = sol.x / scale
    r = a @ coef - test.force
    return float(r @ r), coef


def _start(test, n_arms, extras, t_ramp, previous=None):
    """Relaxation times to start from: the grid's best one (one arm), pair (two), or
    the previous fit's times plus the grid's best new one."""
    grid = _tau_grid(test)
    if n_arms == 1 or (n_arms == 2 and previous is None):
        if n_arms == 1:
            candidates = [(tau,) for tau in grid]
        else:
            coarse = grid[::2]
            candidates = [(a, b) for i, a in enumerate(coarse) for b in coarse[i + 1:]]
    else:
        candidates = [tuple(sorted((*previous, tau))) for tau in grid]
    best = min(candidates, key=lambda taus: _projected(test, taus, extras, t_ramp)[0])
    return np.array(best)


def _fit_prony(test, n_arms, extras=(), previous=None):
    """Least-squares Prony fit with ``n_arms`` arms (and the extra terms)."""
    extras = tuple(extras)
    dt = float(np.median(np.diff(test.t)))
    t_ramp0, ramp_bounds = None, (1.0, 1.0)
    taus0 = _start(test, n_arms, tuple(e for e in extras if e != "ramp"), None, previous)
    if "ramp" in extras:  # the ramp's time on a grid, at the relaxation times without it
        ramp_bounds = (0.01 * dt, 0.5 * test.hold_duration)
        ramps = np.geomspace(0.05 * dt, 0.2 * test.hold_duration, 24)
        t_ramp0 = min(ramps, key=lambda tr: _projected(test, taus0, extras, tr)[0])
        taus0 = _start(test, n_arms, extras, t_ramp0, previous)
    _, coef0 = _projected(test, taus0, extras, t_ramp0)
    n_k = n_arms + 1
    floor = 1e-6 * max(float(np.max(np.abs(test.force))) / test.d0, 1e-12)
    k0 = np.maximum(coef0[:n_k], 10 * floor)
    linear0 = coef0[n_k:]
    force_scale = max(float(np.std(test.force)), 1e-12)
    time_scale = float(test.t[-1] - test.t[0])
    x0 = np.r_[np.log(k0), np.log(taus0),
               linear0 / np.r_[[force_scale] * ("offset" in extras),
                               [force_scale / time_scale] * ("drift" in extras)],
               [np.log(t_ramp0)] if t_ramp0 is not None else []]

    def unpack(x):
        k = np.exp(x[:n_k])
        taus = np.exp(x[n_k:n_k + n_arms])
        rest, i = {}, n_k + n_arms
        if "offset" in extras:
            rest["offset"], i = x[i] * force_scale, i + 1
        if "drift" in extras:
            rest["drift"], i = x[i] * force_scale / time_scale, i + 1
        t_ramp = float(np.exp(x[i])) if "ramp" in extras else None
        return k, taus, rest, t_ramp

    def residual(x):
        k, taus, rest, t_ramp = unpack(x)
        return relaxation_force(test, k, taus, rest, t_ramp) - test.force

    grid = _tau_grid(test)
    k_hi = 1e3 * max(float(np.max(np.abs(test.force))) / test.d0, floor)
    lower = np.r_[[np.log(floor)] * n_k, [np.log(0.05 * grid[0])] * n_arms,
                  [-np.inf] * (len(x0) - n_k - n_arms - (t_ramp0 is not None)),
                  [np.log(ramp_bounds[0])] * (t_ramp0 is not None)]
    upper = np.r_[[np.log(k_hi)] * n_k, [np.log(10 * grid[-1])] * n_arms,
                  [np.inf] * (len(x0) - n_k - n_arms - (t_ramp0 is not None)),
                  [np.log(ramp_bounds[1])] * (t_ramp0 is not None)]
    x0 = np.clip(x0, lower + 1e-9, upper - 1e-9)
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        result = least_squares(residual, x0, method="trf", bounds=(lower, upper),
                               xtol=1e-12, ftol=1e-12, gtol=1e-12,
                               max_nfev=60 * (len(x0) + 1))
    k, taus, rest, t_ramp = unpack(result.x)
    order = np.argsort(taus)
    x = result.x.copy()
    x[1:n_k], x[n_k:n_k + n_arms] = x[1:n_k][order], x[n_k:n_k + n_arms][order]
    k, taus, rest, t_ramp = unpack(x)
    # d(natural)/d(x): the stiffnesses, times and the ramp are exp(x), the rest linear
    derivative = np.r_[k, taus, [force_scale] * ("offset" in extras),
                       [force_scale / time_scale] * ("drift" in extras),
                       [t_ramp] * (t_ramp is not None)]
    values = np.r_[k, taus, [rest[e] for e in ("offset", "drift") if e in rest],
                   [t_ramp] * (t_ramp is not None)]
    names = arm_names(n_arms) + [EXTRA_TERMS[e][0] for e in ("offset", "drift", "ramp")
                                 if e in extras]
    units = ["N/m"] * n_k + ["s"] * n_arms + [EXTRA_TERMS[e][1] for e in
                                              ("offset", "drift", "ramp") if e in extras]
    jac = _jacobian(residual, x)
    model = {1: "maxwell", 2: "maxwell2"}.get(n_arms, "prony")
    return _report(test, model, n_arms, names, units, values, jac / derivative,
                   residual(x), bool(result.success), extras)


def _jacobian(residual, x):
    """Central-difference Jacobian of ``residual`` at ``x``."""
    r0 = residual(x)
    jac = np.empty((r0.size, x.size))
    for i in range(x.size):
        h = 1e-6 * max(abs(x[i]), 1.0)
        e = np.zeros_like(x)
        e[i] = h
        jac[:, i] = (residual(x + e) - residual(x - e)) / (2 * h)
    return jac


def _report(test, model, n_arms, names, units, values, jac, residual_fit_minus_data,
            success, extras=()):
    """A :class:`RelaxationFit` from the optimum: covariance s^2 (J'J)^-1 with J the
    Jacobian in the natural parameters."""
    residual = -np.asarray(residual_fit_minus_data, dtype=float)
    n, p = residual.size, len(values)
    rss = float(residual @ residual)
    dof = max(n - p, 1)
    cov = None
    jtj = jac.T @ jac
    try:
        if np.linalg.cond(jtj) < 1e15:
            cov = np.linalg.inv(jtj) * rss / dof
    except np.linalg.LinAlgError:
        cov = None
    if cov is not None and not np.all(np.diag(cov) >= 0):
        cov = None
    parameters = {}
    for i, (name, unit) in enumerate(zip(names, units, strict=True)):
        se = None if cov is None else float(np.sqrt(cov[i, i]))
        parameters[name] = Param(float(values[i]), se, unit)
    aic, bic = information_criteria(rss, n, p)
    tss = float(np.sum((test.force - test.force.mean()) ** 2))
    statistics = {"rmse": float(np.sqrt(rss / n)), "r2": float(1 - rss / tss) if tss else None,
                  "aic": aic, "bic": bic, "n": int(n), "n_varied": int(p)}
    structure = residual_structure(residual, test.t)
    return RelaxationFit(test=test, model=model, n_arms=n_arms, names=list(names),
                         parameters=parameters, covariance=cov, statistics=statistics,
                         converged=bool(success and cov is not None),
                         curve=test.force - residual, residual=residual,
                         residual_tests=structure, extras=tuple(extras))


def _fit_peleg(test):
    """Peleg's model fitted on the hold (a ramp's hold re-timed from its start)."""
    hold = test.t >= test.hold_start
    t, f = test.t[hold] - test.hold_start, test.force[hold]
    f0 = float(f[0]) if t[0] == 0 else float(np.max(f))
    # the linearized Y = F0 t / (F0 - F) = k1 + k2 t for the start
    ok = (t > 0) & (f < 0.99 * f0)
    if ok.sum() >= 3:
        y = f0 * t[ok] / (f0 - f[ok])
        k2, k1 = np.polyfit(t[ok], y, 1)
    else:
        k1, k2 = 1.0, 1.5
    x0 = np.log([f0, max(k1, 1e-3 * t[-1]), max(k2, 1.0001)])

    def residual(x):
        return peleg_force(t, *np.exp(x)) - f

    result = least_squares(residual, x0, method="lm", x_scale="jac", xtol=1e-12, ftol=1e-12)
    values = np.exp(result.x)
    jac = _jacobian(residual, result.x) / values
    held = RelaxationTest(t=t, force=f, displacement=np.full_like(t, test.d0), held=True,
                          source=test.source, sha256=test.sha256, metadata=test.metadata)
    fit = _report(held, "peleg", 0, ["F0", "k1", "k2"], ["N", "s", "1"], values, jac,
                  residual(result.x), bool(result.success))
    fit.test = test if test.held else held
    k2p = fit.parameters["k2"]
    fit.parameters["residual_fraction"] = Param(
        1.0 - 1.0 / k2p.value, None if k2p.stderr is None else k2p.stderr / k2p.value**2, "1")
    return fit


@one_blas_thread
def fit_relaxation(test, model="maxwell", extras=()):
    """Fit ``model`` to a :class:`RelaxationTest`.

    Parameters
    ----------
    test : RelaxationTest
        The test in SI: t [s], force [N], displacement [m].
    model : str
        ``"maxwell"`` (the standard linear solid: k_e, k_1 [N/m], tau_1 [s]),
        ``"maxwell2"`` (two arms), ``"prony"`` (1-4 arms, the number chosen by BIC),
        ``"peleg"`` (F0 [N], k1 [s], k2 [1], residual_fraction [1]) or ``"auto"``
        (the Prony series BIC chooses, named maxwell / maxwell2 / prony by its arms).
    extras : iterable of str
        Extra terms of :data:`EXTRA_TERMS` (the diagnosis adds them): ``"offset"``
        F_offset [N], ``"drift"`` v_drift [N/s], ``"ramp"`` t_ramp [s] (a held test's
        deformation applied as a linear ramp from t = 0).

    Returns
    -------
    RelaxationFit
        Parameters ± standard errors (SI), covariance, statistics (rmse [N], r2, aic,
        bic, n), the residual tests, the curve and residual [N]; non-convergence is
        reported (``converged`` False), not raised.

    Raises
    ------
    InputError
        Unknown model or term, Peleg or a ramp on a displacement history, or too few
        samples for the model.
    """
    extras = tuple(extras)
    if model not in (*RELAXATION_MODELS, "auto"):
        raise InputError(f"unknown relaxation model {model!r}: choose one of "
                         f"{', '.join((*RELAXATION_MODELS, 'auto'))}", key="model")
    unknown = [e for e in extras if e not in EXTRA_TERMS]
    if unknown:
        raise InputError(f"unknown extra term {unknown[0]!r}", key="extras")
    if "ramp" in extras and not test.held:
        raise InputError("the ramp term is for a held test; a displacement column already "
                         "holds the ramp", file=test.source, key="ramp")
    if model == "peleg":
        if extras:
            raise InputError("Peleg's model takes no extra terms", key="extras")
        return _fit_peleg(test)
    arms = {"maxwell": (1,), "maxwell2": (2,)}.get(model, range(1, MAX_ARMS + 1))
    fits, previous = [], None
    for n_arms in arms:
        if len(test.t) <= 2 * (2 * n_arms + 1 + len(extras)) + 2:
            if fits:
                break
            raise InputError(f"{len(test.t)} samples are too few to fit {n_arms} arms",
                             file=test.source)
        fit = _fit_prony(test, n_arms, extras, previous)
        fits.append(fit)
        if len(fits) > 1 and fit.statistics["bic"] >= fits[-2].statistics["bic"]:
            break  # an arm more no longer lowers the BIC: stop adding arms
        previous = [fit.value(f"tau_{i}") for i in range(1, n_arms + 1)]
    if model == "prony" or model == "auto":
        best = min(fits, key=lambda f: (not f.converged, f.statistics["bic"]))
        best.statistics["bic_by_arms"] = {f.n_arms: f.statistics["bic"] for f in fits}
        if model == "prony":
            best.model = "prony"
        return best
    return fits[0]
