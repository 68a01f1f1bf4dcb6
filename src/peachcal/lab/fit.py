"""Fits of the lab tests: creep (lmfit, any model of :mod:`peachcal.lab.catalogue`) and
shear-box friction (statsmodels OLS).

Standard errors come from the covariance of the least-squares fit scaled by the
residual variance; the coverage tests in tests/test_20_fit.py check on seeded
synthetic data that they are honest. Non-convergence is reported
(``converged: False`` plus a :class:`PeachcalWarning`), never raised.
"""

import importlib
import warnings
from dataclasses import dataclass, field

import lmfit
import numpy as np
import statsmodels.api as sm

from peachcal.errors import FitError, InputError, PeachcalWarning
from peachcal.files import REASON_SUFFIX
from peachcal.lab import noise as _noise
from peachcal.lab.catalogue import CHAINS, SPECTRA, TERMS, chain_of
from peachcal.lab.creep import CREEP_MODELS, creep_response
from peachcal.lab.projection import linear_terms, load_path, projected_start
from peachcal.lab.threads import one_blas_thread

__all__ = [
    "CreepFit",
    "FrictionFit",
    "Param",
    "fit_creep",
    "fit_friction",
    "population_summary",
    "residual_structure",
]

#: size of the structure verdict: the share of clean curves called structured, at most
#: (Bonferroni over the tests that decide). 0.005, so that the diagnosis's false alarms
#: on clean curves stay under 1 % (benchmarks/bench_diagnosis.py measures them)
STRUCTURE_ALPHA = 0.005
#: lag of the Ljung–Box test
LJUNG_BOX_LAG = 10


@dataclass(frozen=True, slots=True)
class Param:
    """A fitted value in SI with its standard error (None when not estimable)."""

    value: float
    stderr: float | None
    unit: str

    def to_dict(self):
        return {"value": float(self.value),
                "stderr": None if self.stderr is None else float(self.stderr),
                "unit": self.unit}

    def scaled(self, factor, unit):
        return Param(self.value * factor,
                     None if self.stderr is None else self.stderr * factor, unit)


@dataclass(eq=False)
class CreepFit:
    """Result of fitting one creep test; ``curve`` (the fit) and ``residual`` (data - fit)
    are [m] at test.t."""

    test: object
    model: object
    parameters: dict
    correlations: dict
    statistics: dict
    converged: bool
    message: str
    curve: np.ndarray
    residual: np.ndarray
    residual_tests: dict
    moduli: dict | None = None
    warnings: list = field(default_factory=list)
    extras: tuple = ()
    diagnosis: dict | None = None  # set by diagnose.diagnose_creep
    #: why some correlations are null (undefined), or None
    correlations_reason: str | None = None


@dataclass(eq=False)
class FrictionFit:
    """Result of a friction fit; ``mu_ci95`` is the 95 % confidence interval of mu."""

    tests: list
    model: str
    mu: Param
    mu_ci95: tuple
    offset: Param | None
    statistics: dict
    residual_tests: dict
    normal: np.ndarray
    shear: np.ndarray
    curve: np.ndarray
    warnings: list = field(default_factory=list)
    slope: Param | None = None  # beta of the load-dependent model [1/N]
    ols: object = None  # the statsmodels result (for nested-model tests)
    diagnosis: dict | None = None  # set by diagnose.diagnose_friction

    @property
    def residual(self):
        return self.shear - self.curve


def _warn(messages, text):
    messages.append(text)
    warnings.warn(text, PeachcalWarning, stacklevel=3)


def information_criteria(rss, n, n_params, log_det=0.0):
    """AIC and BIC of a Gaussian least-squares fit, lmfit's convention:
    n ln(RSS/n) + 2p and n ln(RSS/n) + p ln n.

    Under correlated (OU / AR(1)) noise ``rss`` is the sum of squares of the whitened
    residual and ``log_det`` the log-determinant of the noise correlation matrix
    (:func:`noise.ar1_log_det`), added to the base: the exact Gaussian likelihood, equal
    to the white formula when the correlation is zero.
    """
    base = n * np.log(max(rss, np.finfo(float).tiny) / n) + log_det
    return float(base + 2 * n_params), float(base + np.log(n) * n_params)


def residual_structure(residual, t=None, noise=None, signal=None):
    """Does the residual (at times ``t``; sample order when None) hold more than its
    noise? :func:`peachcal.lab.noise.residual_structure` at :data:`STRUCTURE_ALPHA` and
    :data:`LJUNG_BOX_LAG`: the runs and Ljung–Box tests of the raw residual decide when
    the noise is white, those of the prewhitened residual when it is
    OU / AR(1), Bonferroni over the tests that decide. ``structured`` is False in at
    least 99 % of clean cases under either noise.
    ``noise``: the residual's noise model when already estimated (noise.estimate_noise);
    ``signal``: the fitted curve, which the sd of proportional noise follows.
    """
    return _noise.residual_structure(residual, t, alpha=STRUCTURE_ALPHA, lag=LJUNG_BOX_LAG,
                                     noise=noise, signal=signal)


# --- creep ------------------------------------------------------------------------------


def _kv_guess(test):
    """k from the end displacement, t_rel from the time to 63 % of it."""
    loaded = test.loaded
    t, x = test.t[loaded], test.x[loaded]
    tail = max(3, len(x) // 20)
    x_end = float(np.median(x[-tail:]))
    if not x_end > 0:
        raise InputError(f"the displacement under load ends at {x_end:.3g} m: it must grow "
                         "positive (compression) under load", file=test.source,
                         key="displacement")
    k = test.nominal_force / x_end
    t0 = 0.0 if test.step_load else t[0]
    reached = np.flatnonzero(x >= 0.632 * x_end)
    tau = max(float(t[reached[0]] - t0) if reached.size else test.load_duration / 3,
              test.load_duration / 1000)
    return k, k * tau


#: the paper's chain, the KV element alone
PLAIN = chain_of(())

#: function evaluations per varied parameter (plus one) of the polish from a projected
#: start: from the projected optimum leastsq converges in a few iterations (5-30
#: evaluations per parameter measured on the diagnosis benchmark's curves)
POLISH_EVALUATIONS = 60


#: terms beyond the constitutive model that a diagnosis may add (lab/catalogue.TERMS):
#: extra name -> its parameter
EXTRA_TERMS = {name: term.parameter for name, term in TERMS.items()}


def model_curve(model, p, test, extras=()):
    """Displacement [m] of ``model`` with parameters ``p`` (and the extra terms) at the
    test's samples.

    ``onset`` (a force history with ``test.onset_window``): the load is 0 up to
    ``t_on`` and steps there to the first loaded sample's value, in place of the linear
    rise between the last unloaded and the first loaded sample. A declared step's
    sample at t = 0 (``test.zero_sample``) is taken on the side of the jump it lies
    nearer: the baseline level (0, or x0 with ``offset``: the linear terms there) or
    F*J(0+).
    """
    t, force, step, inserted = load_path(test, p, extras)
    x = creep_response(model, p, t, force, step)
    if inserted is not None:
        x = np.delete(x, inserted)
    linear = [(p[term.parameter.name], term.column(test)) for term in linear_terms(extras)]
    if test.zero_sample is not None and x[0] != 0.0:
        level = sum(value * column[0] for value, column in linear)
        if abs(test.x[0] - level) < abs(test.x[0] - level - x[0]):
            x = x.copy()
            x[0] = 0.0  # recorded before the load landed
    for value, column in linear:
        x = x + value * column
    return x


def _minimize(model, test, start, extras=(), max_nfev=None):
    params = lmfit.Parameters()
    for spec in model.fitted:  # positive; a fractional order within its bounds
        lo, hi = model.bounds.get(spec.name, (0.0, np.inf))
        params.add(spec.name, value=start[spec.name], min=lo, max=hi)
    for spec, num, den in model.derived:
        params.add(spec.name, expr=f"{num}/{den}")
    located = []  # the automatic terms fitted: a value at a bound is fixed there
    for term in (t for t in TERMS.values() if t.name in extras):
        name = term.parameter.name
        held = term.held is not None and term.held(model, test)
        value = term.start(test) if held else start.get(name, term.start(test))
        lo, hi = term.bounds(test) if term.bounds is not None else (-np.inf, np.inf)
        if term.bounds is not None and not term.automatic:
            # strictly inside its bounds: leastsq's bound transform cannot leave a bound
            value = float(np.clip(value, 1.01 * lo, 0.99 * hi))
        params.add(name, value=value, min=lo, max=hi, vary=not held)
        if term.automatic and not held:
            located.append((name, lo, hi))

    def residual(p):
        return model_curve(model, p.valuesdict(), test, extras) - test.x

    if not np.all(np.isfinite(residual(params))):
        raise FitError(f"{test.source}: the {model.name} model is not finite at its start")
    if located:
        # without a projected start (lab/projection.py), the trust-region least squares
        # finds the onset's region first (it handles the bounds natively; leastsq's
        # transformed bound crawls towards an onset at a bound, slowly); an onset at a
        # bound is then fixed there (no standard error: singular covariance), and
        # leastsq refits from that point
        if any(name not in start for name, _, _ in located):
            params = lmfit.minimize(residual, params, method="least_squares").params
        for name, lo, hi in located:
            value = params[name].value
            side = lo if value - lo < hi - value else hi
            if abs(value - side) < 1e-3 * (hi - lo):
                params[name].set(value=side, vary=False)
    nvarys = sum(p.vary and p.expr is None for p in params.values())
    result = lmfit.minimize(residual, params, method="leastsq",
                            max_nfev=None if max_nfev is None else max_nfev * (nvarys + 1))
    for term in (t for t in TERMS.values() if t.name in extras and t.automatic):
        if not result.params[term.parameter.name].vary:
            result.params[term.parameter.name].stderr = None  # not fitted
    return result


#: the module that fits the broad spectra of lab/catalogue.SPECTRA. It builds on this
#: one (fit_creep, the report, the criteria), so this one reaches it by name, at the
#: first fit of a spectrum, rather than by an import that would close a circle
BROAD_SPECTRA_MODULE = "peachcal.lab.spectrum"


def _broad_fitter():
    """lab/spectrum.fit_broad(test, model, extras), loaded by name."""
    return importlib.import_module(BROAD_SPECTRA_MODULE).fit_broad


@one_blas_thread
def fit_creep(test, model="kv", extras=(), locate_onset=True, seeds=True):
    """Fit ``model`` (a name of :data:`CREEP_MODELS`) to a :class:`CreepTest`, with the
    extra terms of :data:`EXTRA_TERMS` named in ``extras`` (the diagnosis adds those).

    A force history whose load lands between two samples (``test.onset_window``) gets
    the ``onset`` term added unless ``locate_onset`` is False: the fit locates t_on.

    The fit starts from the variable-projection optimum (lab/projection.py); when that
    start's polish fails and ``seeds`` is True, it is retried from fixed seeds around
    the plain KV fit (slow where an element is degenerate: the diagnosis, which tries
    a dozen chains per curve, passes False and takes the failure as non-convergence).

    Parameters
    ----------
    test : CreepTest
        The test, in SI: t [s], x [m], force [N].
    model : str
        The constitutive model, a name of :data:`CREEP_MODELS` (``"kv"``, the paper's
        Kelvin–Voigt element, by default; ``"burgers"``, ``"kv2"``, ...; a broad
        spectrum, ``"prony"``, ``"fractional-kv"``, ..., is fitted by
        lab/spectrum.fit_broad).
    extras : iterable of str
        Extra terms, names of :data:`EXTRA_TERMS` (``"offset"`` x0 [m], ``"drift"``
        [m/s], ``"ramp"``, ``"onset"`` t_on [s]).
    locate_onset : bool
        Add the ``onset`` term where the test's load lands between two samples.
    seeds : bool
        Retry from fixed seeds around the plain KV fit when the projected start's
        polish fails.

    Returns
    -------
    CreepFit
        The fitted parameters (:class:`Param`, SI: stiffnesses k [N/m], dampings b
        [N s/m], times [s]) with standard errors, their correlations, statistics (rmse
        [m], r2, aic, bic, the residual's noise), ``converged`` and the message, the
        fit ``curve`` and ``residual`` [m] at test.t, the residual tests and, with the
        specimen's height and diameter, the moduli E [Pa] and viscosities eta [Pa s].
        Non-convergence is reported (``converged`` False, a PeachcalWarning), not
        raised.

    Raises
    ------
    InputError
        ``model`` is unknown, the test has too few samples for the model, an extra term
        needs what the test lacks, or the displacement under load does not end
        positive.
    FitError
        The model is not finite at its start.
    """
    if model not in CREEP_MODELS:
        raise InputError(f"unknown creep model {model!r}: choose one of "
                         f"{', '.join(CREEP_MODELS)}", key="model")
    spec = CREEP_MODELS[model]
    n = len(test.t)
    if n <= 2 * len(spec.fitted) + 2:
        raise InputError(f"{n} samples are too few to fit the {model} model",
                         file=test.source)
    extras = tuple(extras)
    for term in TERMS.values():
        if term.name in extras and term.requires and not term.applies(test):
            reason, key = term.requires
            raise InputError(f"the {term.name} term needs {reason}", file=test.source, key=key)
    if locate_onset:  # the automatic terms: the load's onset
        extras += tuple(term.name for term in TERMS.values()
                        if term.automatic and term.name not in extras and term.applies(test))
    load_terms = tuple(name for name in extras if TERMS[name].automatic)
    if model in SPECTRA:  # a broad spectrum: its modes or its order (lab/spectrum.py)
        return _broad_fitter()(test, model, extras)
    k0, b0 = _kv_guess(test)
    if model == PLAIN and extras == load_terms:
        result = _minimize(spec, test, {"k": k0, "b": b0}, load_terms)
    else:
        # the variable-projection start (lab/projection.py), polished by a short
        # leastsq; the fixed seeds around the plain KV fit only when the projection is
        # degenerate or its polish fails (an element the data do not hold, crawling
        # towards an infinite stiffness)
        duration = test.load_duration
        guess = projected_start(spec, test, extras, {"k": k0, "duration": duration})
        tries = [] if guess is None else [_minimize(spec, test, guess, extras,
                                                    max_nfev=POLISH_EVALUATIONS)]
        if not tries or (seeds and not tries[0].success):
            kv = _minimize(CREEP_MODELS[PLAIN], test, {"k": k0, "b": b0}, load_terms)
            tries += [_minimize(spec, test, s, extras) for s in CHAINS[model].seeds(
                kv.params["k"].value, kv.params["b"].value, duration)]
        result = min(tries, key=lambda r: (not r.success, r.chisqr))
        if CHAINS[model].ordered:
            result = _in_order(spec, test, result, extras)
    return _creep_report(test, spec, result, extras)


def _in_order(spec, test, result, extras):
    """``result``, or the refit with the KV elements in order of their retardation
    times where the fit left them out of it."""
    kvs = [e for e in spec.parts if e.kind == "kv"]
    times = [result.params[e.time.name].value for e in kvs]
    order = sorted(range(len(kvs)), key=times.__getitem__)
    if order == list(range(len(kvs))):
        return result
    start = {p.name: result.params[p.name].value for p in spec.fitted}
    for element, source in zip(kvs, (kvs[i] for i in order), strict=True):
        for p, q in zip(element.parameters, source.parameters, strict=True):
            start[p.name] = result.params[q.name].value
    return _minimize(spec, test, start, extras)


def _creep_report(test, spec, result, extras=()):
    notes = []
    curve = test.x + np.asarray(result.residual, dtype=float)  # lmfit's residual: fit - data
    residual = test.x - curve
    n = len(residual)
    # the noise (lab/noise.py), chosen by likelihood among white, ar1, arma11 and the
    # proportional models (their sd follows the fitted curve): white keeps the
    # least-squares fit as it is; correlated noise (ar1, arma11) around an adequate
    # model gets the GLS refit (prewhitened residual), proportional noise the WLS refit
    # (weights from the fitted curve), whose covariance is honest under it. A model that
    # misses something (a structured residual even under the noise model) keeps its
    # least-squares values: its misfit, not the instrument, made the noise, and the
    # diagnosis replaces it. A curve too short to test (structured None) keeps plain
    # least squares: nothing says that its noise model holds
    noise = _noise.estimate_noise(residual, test.t, signal=curve)
    reported = spec.parameters + tuple(EXTRA_TERMS[e] for e in extras)
    refit_noise = None
    structure = residual_structure(residual, test.t, noise, signal=curve)
    if noise["model"] != "white" and structure["structured"] is False:
        ols = result

        def raw(p):
            return model_curve(spec, p.valuesdict(), test, extras) - test.x

        for _ in range(2):  # noise from the OLS residual, then once more from the refit's
            # from the least-squares optimum: a short polish, as from a projected start
            refit = _noise.noise_minimize(raw, result.params, noise, test.t, curve,
                                          POLISH_EVALUATIONS * (result.nvarys + 1))
            if not refit.success:
                break
            result, refit_noise = refit, noise
            residual = -raw(result.params)
            curve = test.x - residual
            noise = _noise.estimate_noise(residual, test.t, signal=curve)
            if noise["model"] != refit_noise["model"] or _same_noise(noise, refit_noise):
                break
        if refit_noise is None:
            _warn(notes, f"{test.source}: the refit under the {noise['model']} noise "
                         "failed; the standard errors assume white noise and are too small")
            noise = _noise.estimate_noise(residual, test.t, signal=curve)
        else:  # the refit's residual under the noise it was weighted by: tested again
            noise = refit_noise if noise["model"] != refit_noise["model"] else noise
            structure = residual_structure(residual, test.t, noise, signal=curve)
    if structure["structured"] is None:  # untested: the noise is not modelled either
        noise = _noise.estimate_noise(residual, test.t, models=("white",))
    rss = float(residual @ residual)
    tss = float(np.sum((test.x - test.x.mean()) ** 2))
    converged = bool(result.success and result.errorbars)
    parameters = {}
    for p in reported:
        lp = result.params[p.name]
        parameters[p.name] = Param(float(lp.value), _stderr(lp.stderr), p.unit)
    correlations, undefined, why = {}, [], None
    names = [p.name for p in spec.fitted]
    for i, a in enumerate(names):
        for b in names[i + 1:]:
            r = (result.params[a].correl or {}).get(b)
            correlations[f"{a},{b}"] = None if r is None or not np.isfinite(r) else float(r)
            if r is not None and not np.isfinite(r):
                undefined.append(f"{a},{b}")
    if undefined:  # lmfit divides by a zero (or undefined) standard error
        why = (f"{'; '.join(undefined)} undefined: a standard error is zero or not finite "
               "(singular covariance)")
    # AIC and BIC of the least-squares criterion, the same for every model, so that the
    # diagnosis compares candidates on one footing: each fit estimates its own noise, and
    # a misfit that an AR(1) with phi -> 1 absorbs would otherwise score as well as the
    # physics. The likelihood under the estimated noise is recorded beside them.
    aic, bic = information_criteria(rss, n, result.nvarys)
    statistics = {"rmse": float(np.sqrt(rss / n)), "r2": float(1 - rss / tss) if tss else None,
                  "aic": aic, "bic": bic, "n": int(n), "n_varied": int(result.nvarys),
                  "noise": _noise_block(noise, residual, test.t, curve, result.nvarys)}
    statistics["noise"]["stderr"] = {None: "ols", "ar1": "gls", "arma11": "gls"}.get(
        None if refit_noise is None else refit_noise["model"], "wls")
    if structure["structured"] is None:
        statistics["noise"]["stderr" + REASON_SUFFIX] = (
            f"{structure['structured' + REASON_SUFFIX]}: plain least squares")
    if refit_noise is not None:  # what the white-noise covariance said, for comparison
        if refit_noise["model"] == "ar1":
            statistics["noise"]["gls_phi"] = float(refit_noise["phi"])
        statistics["noise"]["ols_stderr"] = {
            p.name: _stderr(ols.params[p.name].stderr) for p in reported}
    if not result.success:
        _warn(notes, f"{test.source}: the {spec.name} fit did not converge "
                     f"({result.message}); its values are unreliable")
    elif not result.errorbars:
        _warn(notes, f"{test.source}: the {spec.name} fit found no standard errors "
                     "(singular covariance): some parameters are not identifiable")
    for p in spec.parameters:
        if p.kind == "time" and parameters[p.name].value > test.load_duration:
            _warn(notes, f"{test.source}: {p.name} = {parameters[p.name].value:.4g} s is longer "
                         f"than the {test.load_duration:.4g} s under load, so the stiffness "
                         "and damping are not separately identifiable: lengthen the test")
    moduli = None
    if test.specimen_height is not None and test.area is not None:
        factor = test.specimen_height / test.area
        moduli = {}
        for p in spec.fitted:
            if p.kind == "stiffness":
                moduli[p.name.replace("k", "E", 1)] = parameters[p.name].scaled(factor, "Pa")
            elif p.kind == "damping":
                moduli[p.name.replace("b", "eta", 1)] = parameters[p.name].scaled(factor, "Pa s")
    return CreepFit(test=test, model=spec, parameters=parameters, correlations=correlations,
                    statistics=statistics, converged=converged, message=str(result.message),
                    curve=curve, residual=residual, residual_tests=structure,
                    moduli=moduli, warnings=notes, extras=tuple(extras),
                    correlations_reason=why)


def _same_noise(a, b):
    """Two estimates of one noise model close enough to stop refitting."""
    if a["model"] == "ar1":
        return abs(a["phi"] - b["phi"]) < 0.02
    pa, pb = a.get("parameters", {}), b.get("parameters", {})
    return all(abs(pa[k] - pb.get(k, np.inf)) <= 0.02 * max(abs(pa[k]), 1e-300)
               or (k in ("phi", "theta") and abs(pa[k] - pb.get(k, np.inf)) < 0.02)
               for k in ("phi", "theta", "absolute_share") if k in pa)


def _noise_block(noise, residual, t, curve, n_varied):
    """The statistics' ``noise``: the chosen model, its parameters, and the AIC and BIC
    of the fit under it (the exact Gaussian likelihood, the noise parameters counted)."""
    block = {key: noise[key] for key in ("model", "phi", "tau_s", "sigma", "p_value")}
    block["parameters"] = dict(noise.get("parameters", {}))
    block["tau_max_s"] = noise.get("tau_max_s")
    if noise["model"] != "white":
        n = residual.size
        base = _noise.noise_neg2ll(residual, noise, t, curve)
        k = n_varied + _noise.NOISE_MODELS[noise["model"]] - 1
        block["aic"], block["bic"] = float(base + 2 * k), float(base + np.log(n) * k)
    return block


def _stderr(stderr):
    """A standard error for the document: None where lmfit found none or one that is not
    finite (a negative variance of a singular covariance)."""
    return None if stderr is None or not np.isfinite(stderr) else float(stderr)


def population_summary(fits):
    """Mean, sd (n-1), cv = sd / |mean| of each parameter over specimens, and their
    correlation (over the parameters all specimens share, when their models differ).
    A cv of a zero mean, and a correlation with a parameter that does not vary across
    the specimens, are undefined: null, with a ``_reason`` beside them."""
    names = [name for name in fits[0].parameters if all(name in f.parameters for f in fits)]
    values = np.array([[f.parameters[name].value for name in names] for f in fits])
    n = len(fits)
    mean = values.mean(axis=0)
    sd = values.std(axis=0, ddof=1) if n > 1 else np.full(len(names), np.nan)
    summary = {"n_specimens": n, "parameters": {}}
    for i, name in enumerate(names):
        entry = summary["parameters"][name] = {
            "mean": float(mean[i]), "sd": None if n < 2 else float(sd[i]), "cv": None,
            "unit": fits[0].parameters[name].unit}
        if n >= 2 and mean[i] != 0:
            entry["cv"] = float(sd[i] / abs(mean[i]))
        elif n >= 2:
            entry["cv" + REASON_SUFFIX] = "undefined: the mean is zero"
    if n >= 3:
        constant = [name for i, name in enumerate(names) if not np.ptp(values[:, i]) > 0]
        with np.errstate(divide="ignore", invalid="ignore"):
            corr = np.corrcoef(values, rowvar=False)
        summary["correlation"] = {
            a: {b: float(corr[i, j]) if np.isfinite(corr[i, j]) else None
                for j, b in enumerate(names)} for i, a in enumerate(names)}
        if constant:
            summary["correlation" + REASON_SUFFIX] = (
                f"undefined for {', '.join(constant)}: the same value in every specimen")
    return summary


# --- friction ---------------------------------------------------------------------------

FRICTION_FIT_MODELS = ("coulomb", "offset", "load-dependent")


@one_blas_thread
def fit_friction(tests, model="coulomb"):
    """Fit the pooled trials of ``tests``: ``coulomb`` F = mu N through the origin,
    ``offset`` F = c + mu N, ``load-dependent`` F = (mu + beta N) N.

    Ordinary least squares (statsmodels) of the shear force on the normal force over
    every trial of every test.

    Parameters
    ----------
    tests : iterable of FrictionTest
        The shear-box tests: normal force N [N] and shear force F [N] per trial.
    model : str
        One of :data:`FRICTION_FIT_MODELS`: ``"coulomb"`` (default), ``"offset"`` or
        ``"load-dependent"``.

    Returns
    -------
    FrictionFit
        The friction coefficient mu [1] with its standard error and 95 % confidence
        interval, the offset c [N] (``offset``) or the slope beta [1/N]
        (``load-dependent``), statistics (rmse [N], r2, aic, bic, n), the residual
        tests, the pooled normal and shear forces and the fit curve [N]. A mu outside
        0-2 gives a PeachcalWarning.

    Raises
    ------
    InputError
        ``model`` is unknown, or there are too few trials for it.
    """
    if model not in FRICTION_FIT_MODELS:
        raise InputError(f"unknown friction model {model!r}: choose "
                         f"{', '.join(FRICTION_FIT_MODELS)}", key="model")
    tests = list(tests)
    normal = np.concatenate([t.normal for t in tests])
    shear = np.concatenate([t.shear for t in tests])
    n = len(normal)
    n_params = 1 if model == "coulomb" else 2
    if n <= n_params + 1:
        raise InputError(f"{n} trials are too few to fit the {model} model",
                         file=tests[0].source)
    design = {"coulomb": normal[:, None],
              "offset": sm.add_constant(normal, prepend=True),
              "load-dependent": np.column_stack([normal, normal**2])}[model]
    result = sm.OLS(shear, design).fit()
    mu_index = 1 if model == "offset" else 0
    ci = result.conf_int(alpha=0.05)[mu_index]
    mu = Param(float(result.params[mu_index]), float(result.bse[mu_index]), "1")
    offset = slope = None
    if model == "offset":
        offset = Param(float(result.params[0]), float(result.bse[0]), "N")
    if model == "load-dependent":
        slope = Param(float(result.params[1]), float(result.bse[1]), "1/N")
    curve = design @ result.params
    residual = shear - curve
    rss = float(residual @ residual)
    tss = float(np.sum((shear - shear.mean()) ** 2))
    aic, bic = information_criteria(rss, n, n_params)
    statistics = {"rmse": float(np.sqrt(rss / n)), "r2": float(1 - rss / tss) if tss else None,
                  "aic": aic, "bic": bic, "n": int(n)}
    notes = []
    if not 0 < mu.value < 2:
        _warn(notes, f"mu = {mu.value:.3g} is outside 0-2, implausible for fruit on fruit")
    return FrictionFit(tests=tests, model=model, mu=mu, mu_ci95=(float(ci[0]), float(ci[1])),
                       offset=offset, slope=slope, ols=result, statistics=statistics,
                       # ordered by load, so that a trend against load shows as runs
                       residual_tests=residual_structure(residual[np.argsort(normal)]),
                       normal=normal, shear=shear, curve=curve, warnings=notes)
