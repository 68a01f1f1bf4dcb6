r"""Fits of the broad retardation spectra (lab/catalogue.SPECTRA): the Prony series, its
modes chosen by the evidence, and the fractional models.

Prony series (``prony``, ``prony-flow``):

.. math::

    J(t) = \frac{1}{k_{inst}} + \sum_{i=1}^{N} \frac{1}{k_i}\left(1 - e^{-t/t_{rel,i}}
           \right) + \frac{t}{b_{flow}}

[m/N], the free spring kept where the evidence keeps it, the dashpot in ``prony-flow``;
the modes (k, b; k2, b2; k3, b3; ... [N/m], [N s/m], t_rel_i = b_i/k_i [s]) fastest
first. N runs from 1 to :data:`MODES_PER_DECADE` (2) per decade of retardation times
the test holds (from half a sample interval to the time under load), plus one, at most
:data:`MAX_MODES` (12) and a quarter of the samples; N and the free spring are those of
the least BIC (n ln(RSS/n) + p ln n, lmfit's and lab/fit.py's convention), the search
stopping two modes past the best. Two per decade: one per decade leaves a structured
residual on a smooth power-law spectrum sampled to 1e-6 m (6000 samples, 4 decades:
rmse 1.16x the noise with 5 modes); the BIC stops far sooner on a narrow one.

How, and why. By variable projection (lab/projection.py): for given retardation times
the compliances are the bounded linear least-squares solution (compliances >= 0), so
each N is a search over N log-times only. Each step adds the mode at the point of a log
grid (:data:`GRID_PER_DECADE` per decade) that lowers the projected residual most, then
refines all N log-times together (scipy's least_squares on the projected residual). The
chosen series is then polished by lab/fit's leastsq on k_i, b_i >= 0, which gives the
standard errors, and kept in order of its times. Not NNLS on a fixed dense grid alone:
it gives a sparse spectrum whose modes sit on the grid's times and whose number is the
grid's, not the evidence's, and its compliances have no standard errors.

Fractional models (lab/fractional.py): the same projection over their nonlinear
parameters (the order alpha and the time tau_alpha; the compliances of the free spring,
the springpot term and the free dashpot are linear), from a grid of orders and times,
then the leastsq polish with alpha within lab/fractional.ALPHA_BOUNDS.

For the diagnosis (lab/diagnose.py): :func:`fit_spectrum` (the evidence-chosen Prony
fit) and :func:`fit_fractional`, stable names, both through lab/fit.fit_creep.

DEM mapping (calibrate-dem, :func:`dem_target`): a Prony series of one or two modes is
the chain of the same elements; one of three or more is mapped onto that two-element chain
fitted to its J(t) over the test, a fractional model onto the two-element chain of
:data:`FRACTIONAL_DEM_CHAINS` fitted so (a warning, and the dem section's
``approximates``, give the error). Measured over a 300 s test (200 times), of J at the
end: the catalogue's fractional KV example (k = 1044 N/m, tau_alpha = 40 s, alpha =
0.5) onto kv2-instant 0.41 % RMS, 2.9 % at most (at the first time; with a dashpot too
0.20 % and 1.2 %, but a solid's bounded creep would then flow without end in a longer
simulation); the springpot, fractional Maxwell and Burgers examples onto
kv2-burgers4 0.10-0.14 % RMS, under 0.9 %.
"""

import warnings

import numpy as np
from scipy.optimize import least_squares

from peachcal.errors import InputError, PeachcalWarning
from peachcal.lab.catalogue import SPECTRA, TERMS, chain_of
from peachcal.lab.creep import CREEP_MODELS, creep_compliance, model_for, prony_model
from peachcal.lab.fit import (
    POLISH_EVALUATIONS,
    _creep_report,
    _in_order,
    _kv_guess,
    _minimize,
    fit_creep,
    information_criteria,
)
from peachcal.lab.fractional import ALPHA_BOUNDS, FRACTIONAL_MODELS
from peachcal.lab.projection import (
    ABSENT,
    _columns,
    _solve,
    linear_terms,
    load_path,
)

__all__ = ["FRACTIONAL_DEM_CHAINS", "FRACTIONAL_KINDS", "GRID_PER_DECADE", "MAX_MODES",
           "MODES_PER_DECADE", "SEARCH_EVALUATIONS", "dem_approximation", "dem_target",
           "fit_broad", "fit_fractional", "fit_spectrum", "prony_search"]

#: the most Prony modes a fit tries, and per decade of retardation times the test holds
MAX_MODES, MODES_PER_DECADE = 12, 2
#: points per decade of the grid a new mode is picked from
GRID_PER_DECADE = 6
#: evaluations of the projected residual when refining the N log-times
SEARCH_EVALUATIONS = 40
#: the fractional models by the short kind :func:`fit_fractional` takes, or their names
FRACTIONAL_KINDS = {"springpot": "springpot", "kv": "fractional-kv",
                    "maxwell": "fractional-maxwell", "burgers": "fractional-burgers"}


def fit_spectrum(test, flow=False, extras=(), locate_onset=True):
    """The Prony series fitted to a creep test, its number of modes (and its free
    spring) chosen by the BIC.

    Parameters
    ----------
    test : CreepTest
        The test, in SI: t [s], x [m], force [N].
    flow : bool
        With a free dashpot in series (``prony-flow``), or not (``prony``).
    extras, locate_onset
        As lab/fit.fit_creep's.

    Returns
    -------
    CreepFit
        As lab/fit.fit_creep's; ``fit.model`` the chosen series (``len(kv_pairs)`` its
        modes), its parameters k [N/m], b [N s/m], t_rel [s], k2, b2, t_rel2, ...
        (fastest first), k_inst [N/m] where kept, b_flow [N s/m] with ``flow``.
    """
    return fit_creep(test, "prony-flow" if flow else "prony", extras, locate_onset)


def fit_fractional(test, kind, extras=(), locate_onset=True):
    """A fractional model fitted to a creep test.

    Parameters
    ----------
    test : CreepTest
        The test, in SI.
    kind : str
        ``"springpot"``, ``"kv"``, ``"maxwell"``, ``"burgers"`` (:data:`FRACTIONAL_KINDS`)
        or the model's name (``"fractional-kv"``, ...).
    extras, locate_onset
        As lab/fit.fit_creep's.

    Returns
    -------
    CreepFit
        As lab/fit.fit_creep's: alpha [1], c_alpha [N s^alpha/m] or tau_alpha [s],
        and the springs' k [N/m] and dashpot's b_flow [N s/m] of the model.

    Raises
    ------
    InputError
        ``kind`` is not a fractional model.
    """
    name = FRACTIONAL_KINDS.get(kind, kind)
    if name not in FRACTIONAL_MODELS:
        raise InputError(f"unknown fractional model {kind!r}: choose one of "
                         f"{', '.join(FRACTIONAL_KINDS)}", key="model")
    return fit_creep(test, name, extras, locate_onset)


def fit_broad(test, model, extras):
    """lab/fit.fit_creep of a broad spectrum ``model`` (a name of lab/catalogue.SPECTRA),
    ``extras`` already checked and completed (the load's onset)."""
    if SPECTRA[model].kind == "prony":
        return _fit_prony(test, SPECTRA[model].flow, tuple(extras))
    return _fit_fractional(test, model, tuple(extras))


# --- the projection, shared -------------------------------------------------------------


class _Projection:
    """The projected problem of a test: rows (the declared step's zero sample left to
    the full fit), data, the load times held at their starts, the linear terms."""

    def __init__(self, test, extras):
        self.test, self.extras = test, extras
        self.rows = np.ones(test.t.size, dtype=bool)
        if test.zero_sample is not None:
            self.rows[test.zero_sample] = False
        self.y = test.x[self.rows]
        self.times = {term.parameter.name: term.start(test) for term in TERMS.values()
                      if term.load is not None and term.name in extras and term.applies(test)}
        self.linear = linear_terms(extras)
        self.n = test.t.size
        self.scale = float(np.sqrt(np.mean(self.y ** 2))) or 1.0  # [m]
        # the parameters of the load times and linear terms, for the BIC
        self.n_extra = len(self.linear) + sum(
            1 for term in TERMS.values() if term.load is not None and term.name in extras
            and term.applies(test) and not (term.held and term.held(_NoSpring, test)))

    def zero_residual(self, a, c, n_compliance):
        """The residual at a declared step's zero sample (lab/fit.model_curve's rule:
        on the side of the jump the sample lies nearer), as an array of 0 or 1 values:
        a chain without a free spring pays for a jump recorded there."""
        if self.test.zero_sample is None:
            return np.empty(0)
        row = a[self.test.zero_sample]
        level = float(row[n_compliance:] @ c[n_compliance:])
        jump = float(row[:n_compliance] @ c[:n_compliance])
        y0 = float(self.test.x[self.test.zero_sample])
        return np.array([min(y0 - level, y0 - level - jump, key=abs)])

    def bic(self, rss, n_params):
        return information_criteria(rss, self.n, n_params + self.n_extra)[1]


class _NoSpring:  # a model without a free spring, for a term's ``held``
    instant = None


# --- Prony series -----------------------------------------------------------------------


def _tau_range(test):
    dt = float(np.median(np.diff(test.t)))
    duration = test.load_duration
    return max(dt / 2, duration * 1e-4), duration


def prony_search(test, flow=False, extras=(), max_modes=None):
    """The projected Prony fits of N = 1, 2, ... modes, with and without a free spring:
    ``[(bic, instant, log retardation times, projected coefficients), ...]`` in the
    order tried (the module's docstring says how). A series with a mode of no
    compliance, or two modes at one time, is no better than the one before: not
    listed, and counted towards the stop."""
    problem = _Projection(test, extras)
    tau_lo, tau_hi = _tau_range(test)
    decades = np.log10(tau_hi / tau_lo)
    n_max = min(int(np.ceil(MODES_PER_DECADE * decades)) + 1, MAX_MODES,
                max(1, (problem.n - 10) // 4))
    if max_modes is not None:
        n_max = min(n_max, int(max_modes))
    grid = np.log(np.geomspace(tau_lo, tau_hi, int(np.ceil(decades * GRID_PER_DECADE)) + 1))
    lower, upper = grid[0] - 1.0, grid[-1] + np.log(3.0)
    tried = []
    for instant in (False, True):
        log_taus, best, worse = np.empty(0), np.inf, 0
        for n_modes in range(1, n_max + 1):
            model = prony_model(n_modes, instant, flow)

            def projected(z, model=model):
                a, bounds = _columns(model, test, extras, np.sort(np.exp(z)), problem.times)
                c, residual = _solve(a[problem.rows], problem.y, bounds, reduced=True)
                return c, np.r_[residual, problem.zero_residual(a, c, len(model.parts))]

            scores = [float(np.sum(projected(np.r_[log_taus, g])[1] ** 2)) for g in grid]
            z0 = np.clip(np.r_[log_taus, grid[int(np.argmin(scores))]], lower, upper)
            # the residual over the data's scale: least_squares' tolerances are absolute
            refined = least_squares(lambda z, f=projected: f(z)[1] / problem.scale, z0,
                                    bounds=(lower, upper), max_nfev=SEARCH_EVALUATIONS)
            log_taus = np.sort(refined.x)
            c, residual = projected(log_taus)
            kv = c[int(instant):int(instant) + n_modes]
            degenerate = (np.any(kv <= 1e-6 * np.sum(kv))
                          or np.any(np.diff(log_taus) < 0.05))
            bic = problem.bic(float(residual @ residual), 2 * n_modes + instant + flow)
            if not degenerate:
                tried.append((bic, instant, log_taus, c))
            if bic < best and not degenerate:
                best, worse = bic, 0
            else:
                worse += 1
                if worse >= 2:
                    break
    return tried


def _prony_start(model, test, extras, log_taus, c):
    """Start values of the Prony series ``model`` from its projected solution: each
    element's parameters from its compliance (a dashpot's floored at a flow of 1e-6 of
    the series's compliance over the test), the linear terms' values, the load times at
    their starts."""
    problem = _Projection(test, extras)
    c = list(c)
    taus = iter(np.exp(log_taus))
    start = {}
    n_parts = len(model.parts)
    total = float(np.sum(c[:n_parts]))
    for element in model.parts:
        floor = 1e-6 * total / (test.load_duration if element.kind == "dashpot" else 1.0)
        start.update(element.from_compliance(
            c.pop(0), next(taus) if element.kind == "kv" else None, floor,
            test.load_duration))
    for term in problem.linear:
        start[term.parameter.name] = float(c.pop(0))
    start.update(problem.times)
    return start


def _fit_prony(test, flow, extras):
    tried = prony_search(test, flow, extras)
    if not tried:
        raise InputError("no Prony series fits this test (every mode degenerate)",
                         file=test.source)
    _, instant, log_taus, c = min(tried, key=lambda r: r[0])
    model = prony_model(log_taus.size, instant, flow)
    start = _prony_start(model, test, extras, log_taus, c)
    tries = [_minimize(model, test, start, extras, max_nfev=POLISH_EVALUATIONS)]
    if not tries[0].success:
        tries.append(_minimize(model, test, start, extras))
    result = min(tries, key=lambda r: (not r.success, r.chisqr))
    result = _in_order(model, test, result, extras)
    fit = _creep_report(test, model, result, extras)
    # the evidence: the modes chosen, and the BIC of each projected series tried
    fit.statistics["modes"] = int(log_taus.size)
    fit.statistics["bic_by_modes"] = {f"{z.size}{'+k_inst' if i else ''}": float(b)
                                      for b, i, z, _ in tried}
    return fit


# --- fractional models ------------------------------------------------------------------


def _unit_columns(name, test, extras, tau, alpha, times):
    """The columns of a fractional model at (tau_alpha, alpha), one per compliance: the
    free spring's (F), the springpot term's at unit compliance, the free dashpot's."""
    t, force, step, inserted = load_path(test, times, extras)
    model = FRACTIONAL_MODELS[name]
    if "kv" in model.terms:
        term = FRACTIONAL_MODELS["fractional-kv"].response(
            {"k": 1.0, "tau_alpha": tau, "alpha": alpha}, t, force, step)
    else:
        term = FRACTIONAL_MODELS["springpot"].response(
            {"c_alpha": 1.0, "alpha": alpha}, t, force, step)
    columns = [force] if model.instant else []
    columns.append(term)
    if model.flow:
        flow = CREEP_MODELS["burgers"].parts[-1]
        columns.append(flow.column(t, force, step))
    if inserted is not None:
        columns = [np.delete(c, inserted) for c in columns]
    return columns


def _fractional_start(name, test, extras):
    """Start values of a fractional model by variable projection over (log tau_alpha,
    alpha): a grid of orders (and times), then least_squares on the projected residual."""
    model = FRACTIONAL_MODELS[name]
    problem = _Projection(test, extras)
    tau_lo, tau_hi = _tau_range(test)
    with_tau = "kv" in model.terms
    linear_columns = [term.column(test) for term in problem.linear]

    def solve(z):
        alpha = float(z[-1])
        tau = float(np.exp(z[0])) if with_tau else 1.0
        columns = _unit_columns(name, test, extras, tau, alpha, problem.times)
        n_c = len(columns)
        a = np.column_stack(columns + linear_columns)
        lower = np.r_[np.zeros(n_c), np.full(len(linear_columns), -np.inf)]
        return _solve(a[problem.rows], problem.y, lower, reduced=True)

    alphas = np.linspace(0.1, 0.9, 9)
    taus = np.log(np.geomspace(tau_lo, 10 * tau_hi, 10))
    candidates = ([np.array([g, a]) for g in taus for a in alphas] if with_tau
                  else [np.array([a]) for a in alphas])
    scores = [float(np.sum(solve(z)[1] ** 2)) for z in candidates]
    z0 = candidates[int(np.argmin(scores))]
    lo = np.r_[[taus[0] - 2.0] if with_tau else [], ALPHA_BOUNDS[0]]
    hi = np.r_[[taus[-1] + 2.0] if with_tau else [], ALPHA_BOUNDS[1]]
    z = least_squares(lambda v: solve(v)[1] / problem.scale, z0, bounds=(lo, hi),
                      max_nfev=200).x
    c, _ = solve(z)
    k0, _ = _kv_guess(test)
    absent = ABSENT / k0
    c = list(c)
    alpha = float(np.clip(z[-1], ALPHA_BOUNDS[0] + 1e-3, ALPHA_BOUNDS[1] - 1e-3))
    start = {"alpha": alpha}
    instant = 1.0 / max(c.pop(0), absent) if model.instant else None
    term = max(c.pop(0), absent)
    if model.flow:
        start["b_flow"] = 1.0 / max(c.pop(0), absent / test.load_duration)
    if with_tau:
        start["k"], start["tau_alpha"] = 1.0 / term, float(np.exp(z[0]))
    elif name == "springpot":
        start["c_alpha"] = 1.0 / term
    else:  # fractional Maxwell: c_alpha = 1/term = k_inst tau_alpha^alpha
        start["tau_alpha"] = float((1.0 / (term * instant)) ** (1.0 / alpha))
    if model.instant:
        start["k_inst"] = instant
    for term_spec, value in zip(problem.linear, c, strict=True):
        start[term_spec.parameter.name] = float(value)
    start.update(problem.times)
    return start


def _fit_fractional(test, name, extras):
    model = FRACTIONAL_MODELS[name]
    start = _fractional_start(name, test, extras)
    tries = [_minimize(model, test, start, extras, max_nfev=POLISH_EVALUATIONS)]
    if not tries[0].success:
        tries.append(_minimize(model, test, start, extras))
    result = min(tries, key=lambda r: (not r.success, r.chisqr))
    return _creep_report(test, model, result, extras)


# --- the DEM mapping --------------------------------------------------------------------

#: the chain a fractional model is mapped onto: a solid (bounded compliance) onto a free
#: spring and two KV elements, a fluid (a springpot alone in series) with a dashpot too
FRACTIONAL_DEM_CHAINS = {"springpot": "kv2-burgers4", "fractional-kv": "kv2-instant",
                         "fractional-maxwell": "kv2-burgers4",
                         "fractional-burgers": "kv2-burgers4"}


def _dem_chain(model_name, parameters):
    """(the DEM chain's model, exact): the chain a broad spectrum maps onto."""
    if SPECTRA[model_name].kind != "prony":
        return CREEP_MODELS[FRACTIONAL_DEM_CHAINS[model_name]], False
    series = model_for(model_name, parameters)
    n_modes = len(series.kv_pairs)
    parts = [name for name, there in (("instant", series.instant is not None),
                                      ("kv2", n_modes >= 2),
                                      ("flow", SPECTRA[model_name].flow)) if there]
    return CREEP_MODELS[chain_of(parts)], n_modes <= 2


def _chain_fit(chain, goal, times):
    """The parameters of ``chain`` (a free spring or not, two KV elements, a dashpot or
    not) whose J(t) matches ``goal`` [m/N] at ``times`` [s], by variable projection over
    the two log retardation times (a grid of pairs, then least_squares), the
    compliances >= 0 solved; and the residual over the goal's last value."""
    grid = np.log(np.geomspace(times[0] / 2, 10 * times[-1], 13))

    def solve(z):
        taus = np.sort(np.exp(z))
        columns = ([np.ones_like(times)] if chain.instant else []) + [
            -np.expm1(-times / tau) for tau in taus] + ([times] if chain.flow else [])
        a = np.column_stack(columns)
        c, residual = _solve(a, goal, np.zeros(a.shape[1]), reduced=True)
        return c, residual / goal[-1]

    pairs = [np.array([g1, g2]) for i, g1 in enumerate(grid) for g2 in grid[i + 1:]]
    z0 = min(pairs, key=lambda z: float(np.sum(solve(z)[1] ** 2)))
    z = np.sort(least_squares(lambda v: solve(v)[1], z0,
                              bounds=(grid[0] - 2.0, grid[-1] + 2.0)).x)
    c, residual = solve(z)
    c = np.maximum(c, 1e-6 * np.sum(c))  # an element the curve lacks: a stiff one
    taus = iter(np.exp(z))
    p, c = {}, list(c)
    for element in chain.parts:  # spring, kv (the faster), kv2 (the slower), dashpot
        p.update(element.from_compliance(c.pop(0), next(taus) if element.kind == "kv"
                                         else None, 0.0, 1.0))
    return p, residual


def dem_approximation(model_name, parameters, duration, times=None):
    """How calibrate-dem maps the broad spectrum ``model_name`` with ``parameters``
    (``{name: value}``, SI) over a test of ``duration`` [s] onto a DEM chain.

    Returns
    -------
    dict
        ``model`` (the chain's name), ``parameters`` (its, SI), ``exact`` (a Prony
        series of one or two modes: the chain of the same elements) and, when not
        exact, ``rmse_rel`` and ``max_rel``: the error of the chain's J(t) against
        the model's at ``times`` [s] (default 200 over the test), over its last value.
    """
    chain, exact = _dem_chain(model_name, parameters)
    if exact:
        return {"model": chain.name, "exact": True,
                "parameters": {spec.name: float(parameters[spec.name])
                               for spec in chain.fitted}}
    times = np.linspace(0.0, duration, 201)[1:] if times is None else np.asarray(times)
    goal = creep_compliance(model_for(model_name, parameters), parameters, times)
    p, residual = _chain_fit(chain, goal, times)
    return {"model": chain.name, "exact": False, "parameters": p,
            "rmse_rel": float(np.sqrt(np.mean(residual ** 2))),
            "max_rel": float(np.max(np.abs(residual)))}


def dem_target(model_name, parameters, duration, times=None):
    """The DEM chain (a lab.creep.CreepModel of lab/catalogue.CHAINS) and its parameters
    that calibrate-dem matches for the broad spectrum ``model_name`` with ``parameters``
    over a test of ``duration`` [s] (:func:`dem_approximation`): a Prony series of one
    or two modes, the chain of the same elements, exactly; of more, that chain with two
    Kelvin–Voigt elements fitted to the series's J(t) over the test; a fractional model
    (a continuous spectrum), the chain of :data:`FRACTIONAL_DEM_CHAINS` fitted so. Where
    not exact, a PeachcalWarning gives the error (the DEM contact holds at most two
    Kelvin–Voigt elements, a spring and a dashpot).
    """
    mapping = dem_approximation(model_name, parameters, duration, times)
    chain = CREEP_MODELS[mapping["model"]]
    if not mapping["exact"]:
        what = (f"the {len(model_for(model_name, parameters).kv_pairs)}-mode {model_name} "
                "series" if SPECTRA[model_name].kind == "prony" else
                f"the {model_name} model (a continuous spectrum)")
        warnings.warn(f"the DEM holds at most two Kelvin–Voigt elements: {what} is mapped "
                      f"onto {chain.name} fitted to its J(t) over the {duration:g} s test, "
                      f"RMSE {100 * mapping['rmse_rel']:.2g} % (at most "
                      f"{100 * mapping['max_rel']:.2g} %) of J at the end", PeachcalWarning,
                      stacklevel=2)
    return chain, mapping["parameters"]
