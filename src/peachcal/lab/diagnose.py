"""The diagnosis of a creep fit: is the residual structured, and which effects of the
catalogue (lab/catalogue.EFFECTS; docs/formats.md, effect names) explain it?

Each candidate effect is the fitted model augmented by one element or term; a
candidate explains the residual when it lowers the BIC by at least
:data:`MIN_BIC_GAIN` (strong evidence) *and* leaves a residual that holds no more than
the noise (lab/noise.residual_structure: the runs and Ljung–Box tests on white noise,
their prewhitened forms plus a trend and a jump test on OU / AR(1) noise). The effects
that gained :data:`MIN_BIC_GAIN` alone are then combined (pairs; triples when nothing
simpler explains the residual, from the pairs that earned their place but left it
structured, and only where the curve holds 20 samples per parameter): a combination
is one model with the union of their elements and terms, and it counts under the same
rule *and* only when it beats each of its parts by :data:`MIN_BIC_GAIN` (every effect
earns its place). A material effect that whitens the residual alone is combined with
sensor and load terms only, not with another element.

Every explanation is scored under one noise model (:func:`common_noise`: estimated on
the residual of the closest fit, the one nearest to the instrument's own noise): the
least-squares BIC when that noise is white, the exact Gaussian BIC under it when it is
OU / AR(1) (:func:`scored_bic`). Scoring each fit under its own noise would let a
misfit that an AR(1) with phi -> 1 absorbs score as well as the physics; scoring all of
them as if white would count correlated samples as independent evidence and name a
second element fitted to the noise's slow wander. The pruning of the combinations uses
the least-squares BIC, the more generous screen.

Among the explanations that count, those whose fitted curves coincide with the best
one's (RMS difference below :data:`COINCIDENT_SHARE` of the residual sd, BIC within
:data:`MIN_BIC_GAIN`) cannot be told apart on this test's protocol. One is never picked
silently: the physically primary one is named (:func:`_primacy`: fewer sensor or
load-protocol effects first, i.e. material before sensor; then fewer effects, fewer
parameters, lower BIC) and the others go to ``indistinguishable_with`` with the
measurement that would separate them (``separate_by``) and the identifiability of the
joint model (both explanations in one chain; :func:`joint_information`: its Fisher
information is singular when the two coincide for every parameter choice).
``ambiguous_with`` lists the effects of every other explanation within
:data:`MIN_BIC_GAIN` (coincident ones included). A structured residual that nothing
whitens is ``unexplained``.
"""

import warnings
from itertools import combinations

import numpy as np

from peachcal.errors import PeachcalWarning
from peachcal.files import REASON_SUFFIX, finite_or_null
from peachcal.lab import catalogue
from peachcal.lab.fit import fit_creep, fit_friction, model_curve
from peachcal.lab.noise import (
    NOISE_MODELS,
    estimate_noise,
    noise_neg2ll,
    standardize,
    structured_verdict,
)
from peachcal.lab.threads import one_blas_thread

__all__ = ["CANDIDATES", "COINCIDENT_SHARE", "EFFECTS", "FRICTION_EFFECTS", "MAX_COMBINED",
           "MIN_BIC_GAIN", "NOT_MATERIAL", "SECOND_LOAD_LEVEL", "SEPARATE_BY",
           "SINGULAR_SHARE", "UNIDENTIFIABLE_SD",
           "combined_model", "common_noise", "diagnose_creep", "diagnose_friction",
           "diagnose_load_levels",
           "joint_information", "one_load_level", "scored_bic"]

#: creep effect names (the interface; docs/formats.md lists them), the catalogue's
EFFECTS = tuple(catalogue.EFFECTS)
UNEXPLAINED = "unexplained"

#: BIC decrease that counts as strong evidence (Kass & Raftery 1995: > 10)
MIN_BIC_GAIN = 10.0
#: two explanations coincide on the test when their fitted curves differ by less than
#: this share of the residual sd (RMS over the samples)
COINCIDENT_SHARE = 0.1
#: most effects combined in one explanation
MAX_COMBINED = 3
#: samples per fitted parameter a triple needs
SAMPLES_PER_PARAMETER = 20

#: the measurement that separates two parts (elements or terms) that coincide on a
#: protocol (each part's ``separate_by`` in the catalogue); in the order the sentences
#: are joined
SEPARATE_BY = {frozenset({part.name, other}): sentence
               for part in catalogue.PARTS.values()
               for other, sentence in part.separate_by.items()}
_ANOTHER_PROTOCOL = ("another protocol: an unloaded baseline before the load, a recovery "
                     "phase after unloading, a longer test or a second load level")


def _added_parameters(candidate, base):
    added = {}
    for name, p in candidate.parameters.items():
        if name in base.parameters:
            continue
        spec = catalogue.PARAMETERS.get(name)
        added[name] = {**p.to_dict(), "meaning": spec.meaning if spec else ""}
    return added


_parts = catalogue.effect_parts


def combined_model(effects):
    """(creep model name, extra terms) of a set of effects together: one chain with the
    union of their elements and terms (sensor-drift holds the offset's term)."""
    parts = _parts(effects)
    return (catalogue.chain_of(parts & set(catalogue.ELEMENTS)),
            tuple(name for name in catalogue.TERMS if name in parts))


#: effect -> (creep model, extra terms) added to the plain KV fit: the effects tried on
#: one curve (those that add an element or a term)
CANDIDATES = {name: combined_model([name]) for name, effect in catalogue.EFFECTS.items()
              if effect.parts}
#: effects of the sensor or of the load protocol, not of the flesh: named after the
#: material effects when the two cannot be told apart
NOT_MATERIAL = frozenset(name for name, effect in catalogue.EFFECTS.items()
                         if not effect.material)


def _redundant(effects):
    """True when one effect of the set adds nothing the others do not (offset + drift)."""
    return any(_parts([e]) <= _parts([o for o in effects if o != e]) for e in effects)


def separate_by(a, b):
    """The measurement that tells the explanation ``a`` (effect names) from ``b``."""
    only_a, only_b = _parts(a) - _parts(b), _parts(b) - _parts(a)
    pairs = {frozenset({p, q}) for p in only_a for q in only_b}
    sentences = list(dict.fromkeys(s for key, s in SEPARATE_BY.items() if key in pairs))
    return ", or ".join(sentences) if sentences else _ANOTHER_PROTOCOL


def _order(effects):
    return sorted(effects, key=EFFECTS.index)


def _primacy(effects, fit, bic):
    """Sort key of coincident explanations: the first is named (material before sensor)."""
    return (sum(e in NOT_MATERIAL for e in effects), len(effects), len(fit.parameters), bic)


def _counts(entry):
    return entry["bic_gain"] >= MIN_BIC_GAIN and entry["white"] and entry["converged"]


def _fitter(test):
    """fit(model, extras) of ``test``, each chain fitted once per diagnosis (several sets
    of effects can be one chain: the joint models of coincident explanations)."""
    done = {}

    def fit(model, extras):
        key = (model, tuple(extras))
        if key not in done:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", PeachcalWarning)
                done[key] = fit_creep(test, model, extras, seeds=False)
        return done[key]

    return fit


def _chain_name(fit, skip=()):
    """``model+term+...`` of a fit (the terms in ``skip`` left out)."""
    return fit.model.name + "".join(f"+{x}" for x in fit.extras if x not in skip)


def _entry(model, extras, fit):
    return {"model": model, "extras": list(extras), "rmse": fit.statistics["rmse"],
            "white": not fit.residual_tests["structured"], "converged": fit.converged}


def common_noise(fits):
    """The noise every explanation is scored under: white, OU / AR(1), AR(1) + white
    (arma11) or proportional to the signal (lab/noise.estimate_noise, chosen by
    likelihood) of the residual of the closest converged fit (least RSS), the one
    nearest to the instrument's own noise. Returns the noise dict with ``from`` (that
    fit's model and extra terms) and ``signal`` (its curve [m], which the sd of
    proportional noise follows, for every explanation alike)."""
    closest = min((f for f in fits if f.converged), default=None,
                  key=lambda f: f.statistics["rmse"])
    if closest is None:
        return None
    noise = estimate_noise(closest.residual, closest.test.t, signal=closest.curve)
    noise["from"] = _chain_name(closest)
    noise["signal"] = closest.curve
    return noise


def scored_bic(fit, noise):
    """BIC of ``fit`` under the common ``noise``: the least-squares BIC when it is white;
    otherwise the exact Gaussian BIC of the residual under that noise, its parameters
    held (lab/noise.noise_neg2ll: whitened or standardized RSS and the log-determinant;
    the noise's parameters beyond the scale counted). Under correlated noise the
    least-squares BIC counts every sample as independent evidence and overstates a
    gain about (1 + phi)/(1 - phi)-fold for slow terms (9x at phi = 0.8), so that a
    second element fitted to the noise's slow wander would pass the rule; under
    proportional noise it weighs the large late samples as much as the small early
    ones."""
    if noise is None or noise["model"] == "white":
        return fit.statistics["bic"]
    n = fit.statistics["n"]
    base = noise_neg2ll(fit.residual, noise, fit.test.t, noise.get("signal", fit.curve))
    return float(base + np.log(n) * (fit.statistics["n_varied"]
                                     + NOISE_MODELS[noise["model"]] - 1))


#: the weakest combination of a joint model's parameters is not identifiable on the test
#: when its standard error (Fisher information) exceeds this, in scaled parameters: log
#: of a stiffness, damping or rise time (1 = a factor e), the offset and the drift in
#: units of the whole response (1 = the whole response)
UNIDENTIFIABLE_SD = 1.0
#: the joint model is singular when the smallest singular value of its Jacobian, columns
#: scaled to unit length, is below this: its columns are then dependent to within what a
#: finite-difference Jacobian can tell. The columns are accurate to ~1e-10 of their
#: length (central differences at :data:`_STEP`: truncation ~ step^2, round-off ~
#: eps / step), so an exactly dependent pair lands near 1e-10 on any machine, four
#: orders below this; a pair the data tell apart, however loosely, lies above it. The
#: old rule (1 / sqrt of the smallest eigenvalue of J^T J) read round-off of the squared
#: matrix, ~ sqrt(eps) of the largest singular value, and gave 746 on one CPU and more
#: than 1e3 on another for the same exactly dependent pair
SINGULAR_SHARE = 1e-6
#: relative step of the finite-difference Jacobian (in log parameters)
_STEP = 1e-5
#: the terms the fit adds by itself (the onset): nuisances, left out of the joint model
_AUTOMATIC = tuple(name for name, term in catalogue.TERMS.items() if term.automatic)


def joint_information(fit, noise):
    """Is every parameter of ``fit``'s model identifiable on its test?

    The Fisher information of the fitted curve x(theta) in scaled parameters (log of
    each positive parameter; offset and drift per the whole response) under the
    ``noise`` (white, or OU / AR(1): the Jacobian's columns prewhitened), I = J^T J /
    sigma^2, through the singular values of J (not the eigenvalues of J^T J, whose
    smallest is round-off of the largest when the columns are dependent). Three
    verdicts (``identifiability``):

    - ``"singular"``: J's columns, scaled to unit length, are dependent to within the
      Jacobian's accuracy (smallest singular value below :data:`SINGULAR_SHARE`; e.g.
      offset and instantaneous spring under a declared step, the same constant
      column): ``weakest_sd`` null with the reason;
    - ``"weak"``: not singular, but the weakest combination's sd 1/s_min exceeds
      :data:`UNIDENTIFIABLE_SD`: the test holds it only loosely;
    - ``"identified"``: that sd is at most :data:`UNIDENTIFIABLE_SD`.

    The onset time is left out (a nuisance of the load timing). Returns ``{"model",
    "identifiable" (True only when identified), "identifiability", "weakest_sd",
    "weakest", "singular_share"}``, ``weakest`` the parameters that trade (|component|
    >= 0.3 of the weakest singular vector of the unit columns), ``singular_share``
    the smallest singular value of the unit-column Jacobian (the margin to
    :data:`SINGULAR_SHARE`).
    """
    model, test, extras = fit.model, fit.test, fit.extras
    p = {name: par.value for name, par in fit.parameters.items()}
    response = float(np.ptp(fit.curve)) or 1.0
    terms = [term for term in catalogue.TERMS.values()
             if term.name in extras and not term.automatic]
    columns, names = [], []
    for name in [s.name for s in model.fitted] + [
            term.parameter.name for term in terms if term.column is None]:
        up, down = dict(p), dict(p)
        up[name], down[name] = p[name] * (1 + _STEP), p[name] * (1 - _STEP)
        columns.append((model_curve(model, up, test, extras)
                        - model_curve(model, down, test, extras)) / (2 * _STEP))
        names.append(name)
    for term in terms:
        if term.column is not None:  # per the whole response over the column's span
            column = term.column(test)
            span = max(float(np.max(np.abs(column))), 1e-300)
            columns.append(column * response / span)
            names.append(term.parameter.name)
    # the columns whitened or standardized as the residual is under the noise model
    # (a linear map for each: AR(1), AR(1) + white, proportional), scaled by the sd of
    # the residual so transformed
    if noise is None or noise["model"] == "white":
        jacobian = np.column_stack(columns) / (
            (noise or {}).get("sigma") or fit.statistics["rmse"])
    else:
        signal = noise.get("signal", fit.curve)
        u = standardize(fit.residual, noise, test.t, signal)
        jacobian = np.column_stack([standardize(c, noise, test.t, signal)
                                    for c in columns]) / float(np.sqrt(np.mean(u ** 2)))
    lengths = np.linalg.norm(jacobian, axis=0)
    unit = jacobian / np.where(lengths > 0, lengths, 1.0)
    # which parameters trade: the weakest direction of the unit columns (of J itself it
    # would lean on the column that moves the curve least per unit of its parameter)
    _, shares, vt = np.linalg.svd(unit, full_matrices=False)
    share = float(shares[-1]) if np.all(lengths > 0) else 0.0
    weakest = {n: float(v) for n, v in zip(names, vt[-1], strict=True) if abs(v) >= 0.3}
    values = np.linalg.svd(jacobian, compute_uv=False)
    if share < SINGULAR_SHARE:  # the sd is round-off: written as null, with the reason
        verdict = "singular"
        sd = {"weakest_sd": None, "weakest_sd" + REASON_SUFFIX: (
            f"singular: the Jacobian's columns are dependent to within its accuracy "
            f"(smallest singular value {share:.3g} of the unit columns, under "
            f"{SINGULAR_SHARE:g}), so {' and '.join(weakest) or 'a combination'} cannot "
            "be told apart on this test")}
    else:
        sd = {"weakest_sd": float(1 / values[-1])}
        verdict = "identified" if sd["weakest_sd"] <= UNIDENTIFIABLE_SD else "weak"
    return {"model": _chain_name(fit, skip=_AUTOMATIC), "identifiable": verdict == "identified",
            "identifiability": verdict, **sd, "weakest": weakest, "singular_share": share}


@one_blas_thread
def diagnose_creep(test, base=None):
    """Diagnose the KV fit of ``test``; returns (diagnosis dict, best fit).

    The best fit is the base KV fit when no effect is found.
    """
    base = base if base is not None else fit_creep(test, "kv")
    before = {"model": base.model.name, "rmse": base.statistics["rmse"],
              "bic": base.statistics["bic"]}
    # too short to test: null, with the reason, and no effects
    diagnosis = {**structured_verdict(base.residual_tests), "effects": [],
                 "ambiguous_with": [], "indistinguishable_with": [], "before": before,
                 "after": dict(before), "candidates": {}, "combinations": {}}
    if not diagnosis["structured"]:
        return diagnosis, base
    fit_chain = _fitter(test)
    fits = {frozenset(): base}  # frozenset of effects -> fit
    for effect, (model, extras) in CANDIDATES.items():
        if catalogue.EFFECTS[effect].step_load_only and not test.step_load:
            continue  # a measured load history already holds it (the ramp)
        fits[frozenset({effect})] = fit_chain(model, extras)
    _combine(test, fits, fit_chain)
    # every explanation scored under one noise model, then the rule
    noise = common_noise(list(fits.values()))
    bic, counts = _score(fits, noise, diagnosis)
    good = sorted((k for k, c in counts.items() if c), key=bic.get)
    partial = not good
    spectra = {}
    if partial:
        # nothing whitens: the broad spectra join, and the noise is estimated again on
        # the closest fit with them (a chain that misses a broad spectrum leaves a slow
        # misfit that a correlated noise would absorb: every gain would be scored away)
        spectra = {flow: fit for flow in (False, True)
                   if (fit := _spectrum_fit(test, flow)) is not None
                   and not _too_slow(fit, test, SPECTRUM_TIME_SHARE)}
        noise = common_noise([*fits.values(), *spectra.values()])
        bic, counts = _score(fits, noise, diagnosis)
        # what removes the dominant share of the residual
        good = sorted(_dominant(test, fits, bic, diagnosis["combinations"]), key=bic.get)
    # the explanations the named one is compared with: those that count; where none
    # whitens, also the combinations that remove as much but did not earn their place
    # over a part (a drift plus an offset is one effect of the catalogue, an offset's
    # twin, the instantaneous spring, plus flow is two: when their curves coincide the
    # two must meet on equal terms, and the material one is named)
    rivals = good if not partial else sorted(
        _dominant(test, fits, bic, diagnosis["combinations"], over_parts=False), key=bic.get)
    diagnosis["noise"] = None if noise is None else {
        key: noise[key] for key in ("model", "phi", "tau_s", "sigma", "parameters", "from")
        if key in noise}
    if partial:
        # a broad spectrum that explains more than the best chain (by BIC) is named
        spectrum = min(spectra.values(), key=lambda f: scored_bic(f, noise), default=None)
        if not good or (spectrum is not None and scored_bic(spectrum, noise)
                        < bic[good[0]] - MIN_BIC_GAIN):
            return _by_spectrum(test, fits, bic, noise, diagnosis, spectrum)
    best = fits[good[0]]
    sd = best.statistics["rmse"]
    coincident, close = [], []
    for key in rivals:
        fit = fits[key]
        if bic[key] - bic[good[0]] >= MIN_BIC_GAIN:
            continue
        close.append(key)
        difference = float(np.sqrt(np.mean((fit.curve - best.curve) ** 2)))
        if difference < COINCIDENT_SHARE * sd:
            coincident.append((key, difference / sd if sd > 0 else 0.0))
    named, _ = min(coincident, key=lambda kd: _primacy(kd[0], fits[kd[0]], bic[kd[0]]))
    # an explanation that is another coincident one plus terms fitted to nothing (offset
    # + flow + a zero drift) is nested, not a rival: not reported
    coincident = [(key, share) for key, share in coincident
                  if not any(_parts(other) < _parts(key) for other, _ in coincident)]
    chosen = fits[named]
    diagnosis["effects"] = _order(named)
    twins = []
    for key, share in sorted(coincident, key=lambda kd: bic[kd[0]]):
        if key == named:
            continue
        # the joint model (both explanations' elements and terms in one chain): singular
        # Fisher information when the two coincide for every parameter choice; the
        # fitter returns the chain's fit when another set of effects already made it
        joint = fit_chain(*combined_model(named | key))
        twins.append({"effects": _order(key), "separate_by": separate_by(named, key),
                      "rms_difference_sd": share, "joint": joint_information(joint, noise)})
    diagnosis["indistinguishable_with"] = twins
    ambiguous = []
    for key in close:
        ambiguous += [e for e in _order(key - named) if e not in ambiguous]
    diagnosis["ambiguous_with"] = ambiguous
    diagnosis["after"] = _summary(chosen)
    diagnosis["added_parameters"] = _added_parameters(chosen, base)
    kept = _uncontradicted(test, fits, bic, [named], diagnosis)
    if not partial:
        return diagnosis, kept
    # what the named explanation leaves: a broad spectrum (with flow where it has it)
    # that fits it is the fit kept
    spectrum = spectra.get(chosen.model.flow is not None)
    diagnosis["remaining"] = _remaining(test, base, chosen, spectrum)
    if (spectrum is not None and diagnosis["remaining"]["spectrum"]["share_left"]
            <= DOMINANT_SHARE and scored_bic(spectrum, noise) < scored_bic(kept, noise)
            - MIN_BIC_GAIN and not _too_slow(spectrum, test)):
        diagnosis["kept"] = {"model": _chain_name(spectrum), "effects": _spectrum_effects(
            spectrum), "reason": f"{diagnosis['remaining']['description']} that "
            f"{_chain_name(chosen)} leaves"}
        diagnosis["after"] = _summary(spectrum)
        return diagnosis, spectrum
    return diagnosis, kept


def _score(fits, noise, diagnosis):
    """(BIC of every explanation under ``noise``, whether each counts by the white
    rule); fills the diagnosis's ``candidates`` and ``combinations``."""
    bic = {key: scored_bic(fit, noise) for key, fit in fits.items()}
    counts = {}
    for key, fit in fits.items():
        if not key:
            continue
        model, extras = combined_model(key)
        entry = _entry(model, extras, fit)
        entry["bic_gain"] = bic[frozenset()] - bic[key]
        counts[key] = _counts(entry)
        if len(key) == 1:
            diagnosis["candidates"][next(iter(key))] = entry
            continue
        entry["effects"] = _order(key)
        entry["bic_gain_over_parts"] = min(
            bic[p] - bic[key] for p in map(frozenset, combinations(key, len(key) - 1))
            if p in fits)
        counts[key] = counts[key] and entry["bic_gain_over_parts"] >= MIN_BIC_GAIN
        diagnosis["combinations"]["+".join(entry["effects"])] = entry
    return bic, counts


def _by_spectrum(test, fits, bic, noise, diagnosis, spectrum):
    """The diagnosis where no chain of the catalogue counts, or a broad ``spectrum``
    (the better by BIC of the Prony series with and without flow; None when both
    failed) explains more than the best chain: the spectrum under the same rule
    (:data:`MIN_BIC_GAIN` under the common noise, the dominant share removed
    consistently, every time within the test); the effects named are its parts (a
    free spring, flow, more than one retardation time). Otherwise ``unexplained``."""
    base = fits[frozenset()]
    diagnosis["remaining"] = _remaining(test, base, base, spectrum)
    if spectrum is not None and bic[frozenset()] - scored_bic(spectrum, noise) \
            >= MIN_BIC_GAIN and not _too_slow(spectrum, test):
        if _removes_dominant_share(test, base, spectrum):
            diagnosis["effects"] = _spectrum_effects(spectrum)
            diagnosis["remaining"] = _remaining(test, base, spectrum, spectrum)
            diagnosis["after"] = _summary(spectrum)
            diagnosis["added_parameters"] = _added_parameters(spectrum, base)
            return diagnosis, spectrum
    diagnosis["effects"] = [UNEXPLAINED]
    return diagnosis, _uncontradicted(test, fits, bic, [frozenset()], diagnosis)


def _spectrum_effects(fit):
    """The effects of the catalogue a spectrum fit holds: a free spring, flow, and more
    than one retardation time (a second retardation, and more)."""
    effects = []
    if fit.model.instant is not None:
        effects.append("instantaneous-elasticity")
    if fit.model.flow is not None:
        effects.append("viscous-flow")
    if len(fit.model.kv_pairs) > 1:
        effects.append("second-retardation")
    return _order(effects)


#: a broad spectrum is an explanation only when its slowest retardation time is at most
#: this share of the time under load: the test then saw 95 % of that mode's rise. A
#: slower mode rises almost linearly over the test and cannot be told from flow (on the
#: polystyrene melts of data/real a spectrum without flow, its slowest mode near the
#: test's length, took the terminal flow from the series with flow)
SPECTRUM_TIME_SHARE = 1 / 3


def _too_slow(fit, test, share=1.0):
    """The retardation times of ``fit`` longer than ``share`` of the test's time under
    load: a rise the test never saw the end of (on a curve that ends in a straight line,
    flow or a spectrum the model lacks), ``{name: value [s]}``."""
    return {name: p.value for name, p in fit.parameters.items()
            if _is_time(name) and p.value > share * test.load_duration}


def _is_time(name):
    """A retardation time of the catalogue's (t_rel, t_rel2) or of a Prony series's
    further modes (t_rel3, ...)."""
    spec = catalogue.PARAMETERS.get(name)
    return spec.kind == "time" if spec else name.startswith("t_rel")


def _uncontradicted(test, fits, bic, keys, diagnosis):
    """The fit the diagnosis keeps (``--model auto``): that of ``keys[0]``, unless one of
    its retardation times is longer than the test (its own check contradicts it); then
    the best explanation by BIC, among the converged ones that gained
    :data:`MIN_BIC_GAIN`, whose times all lie within the test, recorded in
    ``diagnosis["kept"]`` with the reason."""
    fit = fits[keys[0]]
    slow = _too_slow(fit, test)
    if not slow:
        return fit
    others = sorted((k for k, f in fits.items() if k and f.converged
                     and bic[frozenset()] - bic[k] >= MIN_BIC_GAIN and not _too_slow(f, test)),
                    key=bic.get)
    if not others:
        return fit
    kept = fits[others[0]]
    times = ", ".join(f"{name} = {value:.3g} s" for name, value in slow.items())
    diagnosis["kept"] = {"model": _chain_name(kept), "effects": _order(others[0]), "reason": (
        f"{_chain_name(fit)} has {times}, longer than the {test.load_duration:.3g} s under "
        f"load: a rise the test never saw end; kept {_chain_name(kept)}, the best "
        "explanation whose times lie within the test")}
    diagnosis["after"] = _summary(kept)
    return kept


#: an explanation that leaves a structured residual is still named when it removes at
#: least this share of the plain fit's residual sum of squares (the noise counted as
#: unremoved, so the share of the structure it removes is larger), ...
DOMINANT_SHARE = 0.5
#: ... and does so consistently: in every part of the curve (the baseline, the two
#: halves of the loaded samples, the recovery) that holds at least this share of the
#: plain fit's residual sum of squares, it removes at least half its overall share
SEGMENT_WEIGHT = 0.1


def curve_parts(test):
    """The parts of a curve an explanation must improve consistently: ``{name: mask}``
    over the samples (baseline, early and late halves of the loaded samples by sample
    count, which on log-spaced times is log time, recovery), the empty ones left out."""
    loaded = np.flatnonzero(test.loaded)
    half = np.zeros(len(test.t), dtype=bool)
    half[loaded[: loaded.size // 2]] = True
    parts = {"baseline": test.baseline, "loaded, early": half,
             "loaded, late": test.loaded & ~half, "recovery": test.recovery}
    return {name: mask for name, mask in parts.items() if np.any(mask)}


def removed_shares(test, base, fit):
    """(overall share of ``base``'s residual sum of squares that ``fit`` removes, {part
    of the curve: share removed there, for the parts holding at least
    :data:`SEGMENT_WEIGHT` of it})."""
    rss = float(base.residual @ base.residual)
    if not rss > 0:
        return 0.0, {}
    overall = 1.0 - float(fit.residual @ fit.residual) / rss
    shares = {}
    for name, mask in curve_parts(test).items():
        here = float(base.residual[mask] @ base.residual[mask])
        if here >= SEGMENT_WEIGHT * rss:
            shares[name] = 1.0 - float(fit.residual[mask] @ fit.residual[mask]) / here
    return overall, shares


def _dominant(test, fits, bic, combinations_entries, over_parts=True):
    """The explanations that whiten nothing but count by the partial rule: converged,
    :data:`MIN_BIC_GAIN` over the plain fit (and, with ``over_parts``, over their parts,
    for a combination), removing at least :data:`DOMINANT_SHARE` of its residual
    consistently (:func:`removed_shares`)."""
    base = fits[frozenset()]
    found = []
    for key, fit in fits.items():
        if not key or not fit.converged or bic[frozenset()] - bic[key] < MIN_BIC_GAIN:
            continue
        if over_parts and len(key) > 1 and combinations_entries["+".join(_order(key))][
                "bic_gain_over_parts"] < MIN_BIC_GAIN:
            continue
        if _removes_dominant_share(test, base, fit):
            found.append(key)
    return found


def _removes_dominant_share(test, base, fit):
    """The partial rule's share: ``fit`` removes at least :data:`DOMINANT_SHARE` of
    ``base``'s residual sum of squares, and in every part of the curve that holds
    :data:`SEGMENT_WEIGHT` of it at least half that overall share."""
    overall, shares = removed_shares(test, base, fit)
    return overall >= DOMINANT_SHARE and all(v >= 0.5 * overall for v in shares.values())


def _summary(fit):
    """``{model, rmse, bic}`` of a fit the diagnosis keeps (its ``after``)."""
    return {"model": _chain_name(fit), "rmse": fit.statistics["rmse"],
            "bic": fit.statistics["bic"]}


def _remaining(test, base, chosen, spectrum):
    """What the named explanation (``chosen``; the plain fit when nothing is named)
    leaves: its share of the plain fit's residual sum of squares, the RMS reduction,
    and what the broad ``spectrum`` fit (lab/spectrum.py: a Prony series, the modes
    chosen by BIC; None when it failed) leaves of that."""
    overall, _ = removed_shares(test, base, chosen)
    out = {"share": 1.0 - overall,
           "rms_reduction": base.statistics["rmse"] / chosen.statistics["rmse"]
           if chosen.statistics["rmse"] > 0 else None,
           "description": "structure that no model of the catalogue reduces materially"}
    if spectrum is None:
        return out
    rss = float(chosen.residual @ chosen.residual)
    left = float(spectrum.residual @ spectrum.residual) / rss if rss > 0 else 1.0
    out["spectrum"] = {"model": _chain_name(spectrum), "modes": _modes(spectrum),
                       "share_left": left, "white": not spectrum.residual_tests["structured"],
                       "rmse": spectrum.statistics["rmse"], "bic": spectrum.statistics["bic"]}
    if spectrum is chosen:
        out["description"] = (f"a broad retardation spectrum: a Prony series of "
                              f"{_modes(spectrum)} modes" + (
                                  "" if out["spectrum"]["white"] else
                                  ", whose residual is still structured"))
    elif left <= DOMINANT_SHARE:
        out["description"] = (f"a broad retardation spectrum: a Prony series of "
                              f"{_modes(spectrum)} modes leaves {100 * left:.3g} % of it"
                              + (" (white)" if out["spectrum"]["white"] else ""))
    return out


def _spectrum_fit(test, flow):
    """The evidence-chosen Prony fit of ``test`` (lab/spectrum.fit_spectrum), or None
    where it fails or does not converge."""
    try:
        from peachcal.lab.spectrum import fit_spectrum
    except ImportError:
        return None
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", PeachcalWarning)
        try:
            fit = fit_spectrum(test, flow=flow)
        except (ValueError, ArithmeticError):
            return None
    return fit if fit.converged else None


def _modes(fit):
    return len(fit.model.kv_pairs)


def _combine(test, fits, fit_chain):
    """Fit the combinations worth trying (pairs, then triples where supported), pruned
    by the single effects' least-squares BIC: a generous screen (under correlated
    noise it overstates gains), the rule itself is applied afterwards under the common
    noise (:func:`diagnose_creep`)."""
    n = len(test.t)
    base = fits[frozenset()]
    singles = {next(iter(k)): f for k, f in fits.items() if len(k) == 1}

    def gain(fit, over):
        return over.statistics["bic"] - fit.statistics["bic"]

    def white(fit):
        return fit.converged and not fit.residual_tests["structured"]

    # a single effect that gains without converging is kept: an effect present but
    # degenerate alone (a second KV element fitted to a drift: tau2 -> infinity) is
    # what its pair with the missing term needs; a combination must still converge
    gained = [e for e, f in singles.items() if gain(f, base) >= MIN_BIC_GAIN]
    explained = any(white(singles[e]) for e in gained)
    members = [e for e in singles if e in gained or (gained and not explained)]
    whitened = {e for e in gained if white(singles[e]) and e not in NOT_MATERIAL}

    def attempt(key):
        """Fit ``key``; True when it earned its place but leaves a structured residual."""
        if key in fits or _redundant(key):
            return False
        if key & whitened and len(key - NOT_MATERIAL) > 1 and any(
                catalogue.EFFECTS[e].degenerate_with_material for e in key):
            # a material element that whitens alone is not joined by a second KV element
            # (the catalogue's degenerate_with_material): that pair's only freedom is the
            # degenerate limit (a second KV element as fast as a spring or as slow as a
            # dashpot), which costs thousands of iterations. Spring and dashpot are tried
            # together: under correlated noise either alone can look white on a Burgers
            # body
            return False
        fitted = fits[key] = fit_chain(*combined_model(key))
        earned = min(gain(fitted, fits[frozenset(p)]) for p in combinations(key, len(key) - 1)
                     if frozenset(p) in fits) >= MIN_BIC_GAIN
        nonlocal explained
        explained = explained or (earned and white(fitted)
                                  and gain(fitted, base) >= MIN_BIC_GAIN)
        return earned and fitted.converged and not white(fitted)

    structured_pairs = [frozenset(pair) for pair in combinations(members, 2)
                        if set(pair) & set(gained) and attempt(frozenset(pair))]
    if MAX_COMBINED < 3 or explained:
        return  # triples only when no single effect and no pair explains the residual
    for pair in structured_pairs:
        for other in members:
            key = pair | {other}
            if len(key) == 3 and n >= SAMPLES_PER_PARAMETER * (
                    len(fits[pair].parameters) + 2):
                attempt(key)


# --- friction ---------------------------------------------------------------------------

#: friction effect -> the model that adds it to Coulomb through the origin
FRICTION_EFFECTS = {"constant-offset": "offset", "load-dependent-friction": "load-dependent"}
#: significance of the added term (nested F-test); a shear box has tens of trials, too few
#: for the BIC rule of the creep curves
FRICTION_ALPHA = 0.01


@one_blas_thread
def diagnose_friction(tests, base=None):
    """Diagnose the Coulomb fit of ``tests``; returns (diagnosis dict, best fit).

    A candidate counts when its added term is significant (F-test, p < FRICTION_ALPHA)
    and it lowers the BIC; the best by BIC is named, the others that count and are
    within MIN_BIC_GAIN of it are ``ambiguous_with``.
    """
    base = base if base is not None else fit_friction(tests, "coulomb")
    before = {"model": base.model, "rmse": base.statistics["rmse"],
              "bic": base.statistics["bic"]}
    # too few trials to test the residual: null, with the reason
    diagnosis = {**structured_verdict(base.residual_tests), "effects": [],
                 "ambiguous_with": [], "before": before, "after": dict(before),
                 "candidates": {}}
    fits = {}
    for effect, model in FRICTION_EFFECTS.items():
        fit = fit_friction(tests, model)
        with np.errstate(divide="ignore", invalid="ignore"):
            _, p_value, _ = fit.ols.compare_f_test(base.ols)
        fits[effect] = fit
        diagnosis["candidates"][effect] = {
            "model": model, "rmse": fit.statistics["rmse"],
            **finite_or_null("p_value", float(p_value), "undefined: both fits leave no "
                             "residual (the F statistic is 0 / 0)"),
            "bic_gain": base.statistics["bic"] - fit.statistics["bic"]}
    good = sorted((e for e, c in diagnosis["candidates"].items()
                   if c["p_value"] is not None and c["p_value"] < FRICTION_ALPHA
                   and c["bic_gain"] > 0),
                  key=lambda e: fits[e].statistics["bic"])
    if good:
        diagnosis["structured"] = True
    if not good:
        if diagnosis["structured"]:
            diagnosis["effects"] = [UNEXPLAINED]
        return diagnosis, base
    best = good[0]
    chosen = fits[best]
    diagnosis["effects"] = [best]
    diagnosis["ambiguous_with"] = [
        e for e in good[1:]
        if fits[e].statistics["bic"] - chosen.statistics["bic"] < MIN_BIC_GAIN]
    diagnosis["after"] = {"model": chosen.model, "rmse": chosen.statistics["rmse"],
                          "bic": chosen.statistics["bic"]}
    added = chosen.offset if chosen.offset is not None else chosen.slope
    name = "offset_N" if chosen.offset is not None else "beta"
    diagnosis["added_parameters"] = {name: {**added.to_dict(), "meaning": (
        "apparatus friction or adhesion: shear force at zero load" if name == "offset_N"
        else "change of the friction coefficient with the normal load")},
        "mu": chosen.mu.to_dict()}
    return diagnosis, chosen


# --- across load levels -----------------------------------------------------------------

#: significance of a trend of the stiffness with the load
LOAD_ALPHA = 0.01


#: the measurement that tests nonlinear-stiffness on specimens all loaded alike
SECOND_LOAD_LEVEL = ("a second load level (three specimens or more, at loads at least "
                     "5 % apart)")


def one_load_level(fits):
    """The ``indistinguishable_with`` entry of a population loaded at one level: a
    stiffness that changes with the load is one number at one load, so
    ``nonlinear-stiffness`` cannot be told from the linear model; None when the loads
    span levels (:func:`diagnose_load_levels` then tests it)."""
    force = np.array([f.test.nominal_force for f in fits])
    if np.ptp(force) >= 0.05 * force.mean():
        return None
    return {"effects": ["nonlinear-stiffness"], "separate_by": SECOND_LOAD_LEVEL,
            "loads_N": force.tolist()}


def diagnose_load_levels(fits):
    """``nonlinear-stiffness``: does the fitted stiffness k change with the load?

    Needs three specimens or more at two load levels or more (5 % apart). The linear
    model says k does not depend on F; a regression k = k0 + s (F - F_mean) with
    s significant (p < LOAD_ALPHA) names the effect. Returns a dict or None.
    """
    import statsmodels.api as sm

    force = np.array([f.test.nominal_force for f in fits])
    k = np.array([f.parameters["k"].value for f in fits])
    if len(fits) < 3 or np.ptp(force) < 0.05 * force.mean():
        return None
    centred = force - force.mean()
    trend = sm.OLS(k, sm.add_constant(centred)).fit()
    with np.errstate(divide="ignore", invalid="ignore"):
        p_value = float(trend.pvalues[1])
    detected = bool(p_value < LOAD_ALPHA)
    before = float(np.sqrt(np.mean((k - k.mean()) ** 2)))
    after = float(np.sqrt(np.mean(trend.resid**2))) if detected else before
    return {"effects": ["nonlinear-stiffness"] if detected else [],
            "loads_N": force.tolist(), "k_N_m": k.tolist(),
            **finite_or_null("p_value", p_value, "undefined: the same stiffness at every "
                             "load, without scatter (the t statistic is 0 / 0)"),
            "before": {"model": "k independent of the load", "rmse_k": before},
            "after": {"model": "k linear in the load" if detected else
                      "k independent of the load", "rmse_k": after},
            "added_parameters": {"dk_dF": {
                "value": float(trend.params[1]), "stderr": float(trend.bse[1]),
                "unit": "1/m", "meaning": "change of the stiffness per newton of load "
                                          "(at the mean load of the specimens)"}}
            if detected else {}}

