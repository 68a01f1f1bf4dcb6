"""The diagnosis of a creep fit: is the residual structured, and which effects of the
catalogue (docs/formats.md, effect names) explain it?

Each candidate effect is the fitted model augmented by one element or term; a
candidate explains the residual when it lowers the BIC by at least
:data:`MIN_BIC_GAIN` (strong evidence) *and* leaves a residual that the runs and
Ljung–Box tests call white. The effects that gained :data:`MIN_BIC_GAIN` alone are
then combined (pairs; triples when nothing simpler explains the residual, from the
pairs that earned their place but left it structured, and only where the curve holds
20 samples per parameter): a combination is one
model with the union of their elements and terms, and it counts under the same rule
*and* only when it beats each of its parts by :data:`MIN_BIC_GAIN` (every effect
earns its place). A material effect that whitens the residual alone is combined
with sensor and load terms only, not with another element.

Among the explanations that count, those whose fitted curves coincide with the best
one's (RMS difference below :data:`COINCIDENT_SHARE` of the residual sd, BIC within
:data:`MIN_BIC_GAIN`) cannot be told apart on this test's protocol. One is never picked
silently: the physically primary one is named (:func:`_primacy`: fewer sensor or
load-protocol effects first, i.e. material before sensor; then fewer effects, fewer
parameters, lower BIC) and the others go to ``indistinguishable_with`` with the
measurement that would separate them (``separate_by``). ``ambiguous_with`` lists the
effects of every other explanation within :data:`MIN_BIC_GAIN` (coincident ones
included). A structured residual that nothing whitens is ``unexplained``.
"""

import warnings
from itertools import combinations

import numpy as np

from peachcal.errors import PeachcalWarning
from peachcal.lab.creep import chain_elements, chain_model
from peachcal.lab.fit import EXTRA_TERMS, fit_creep, fit_friction

__all__ = ["CANDIDATES", "COINCIDENT_SHARE", "EFFECTS", "FRICTION_EFFECTS", "MAX_COMBINED",
           "MIN_BIC_GAIN", "SEPARATE_BY", "diagnose_creep", "diagnose_friction",
           "diagnose_load_levels"]

#: creep effect names (the interface; docs/formats.md lists them)
EFFECTS = ("instantaneous-elasticity", "viscous-flow", "second-retardation", "load-ramp",
           "baseline-offset", "sensor-drift", "nonlinear-stiffness")
UNEXPLAINED = "unexplained"

#: effect -> (creep model, extra terms) added to the plain KV fit
CANDIDATES = {
    "instantaneous-elasticity": ("kv-instant", ()),
    "viscous-flow": ("burgers", ()),
    "second-retardation": ("kv2", ()),
    "load-ramp": ("kv", ("ramp",)),
    "baseline-offset": ("kv", ("offset",)),
    "sensor-drift": ("kv", ("offset", "drift")),
}
#: effects of the sensor or of the load protocol, not of the flesh: named after the
#: material effects when the two cannot be told apart
NOT_MATERIAL = frozenset({"load-ramp", "baseline-offset", "sensor-drift"})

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
#: protocol; in the order the sentences are joined
SEPARATE_BY = {
    frozenset({"instant", "offset"}): "an unloaded baseline before the load",
    frozenset({"flow", "drift"}): "a recovery phase after unloading",
    frozenset({"kv2", "flow"}): "a longer test or a recovery phase",
    frozenset({"kv2", "drift"}): "a longer test or a recovery phase",
    frozenset({"kv2", "instant"}): "a faster sampling of the load onset",
    frozenset({"kv2", "offset"}): "an unloaded baseline before the load",
    frozenset({"ramp", "instant"}): "a measured load history (a force_N column)",
    frozenset({"ramp", "kv2"}): "a measured load history (a force_N column)",
}
_ANOTHER_PROTOCOL = ("another protocol: an unloaded baseline before the load, a recovery "
                     "phase after unloading, a longer test or a second load level")

_MEANING = {
    "k_inst": "instantaneous (elastic) spring in series: F/k_inst appears at once",
    "b_flow": "series dashpot: viscous flow at F/b_flow, irrecoverable",
    "k2": "second Kelvin–Voigt element (stiffness)",
    "b2": "second Kelvin–Voigt element (damping)",
    "t_rel2": "retardation time of the second element",
}


def _added_parameters(candidate, base):
    added = {}
    for name, p in candidate.parameters.items():
        if name in base.parameters:
            continue
        meaning = _MEANING.get(name)
        if meaning is None:
            meaning = next((s.meaning for s in EXTRA_TERMS.values() if s.name == name), "")
        added[name] = {**p.to_dict(), "meaning": meaning}
    return added


def _parts(effects):
    """The elements and terms a set of effects adds to the plain KV chain."""
    parts = set()
    for effect in effects:
        model, extras = CANDIDATES[effect]
        instant, n_kv, flow = chain_elements(model)
        parts |= set(extras) | ({"instant"} if instant else set()) | (
            {"kv2"} if n_kv > 1 else set()) | ({"flow"} if flow else set())
    return frozenset(parts)


def _combined(effects):
    """(creep model, extra terms) of a set of effects together."""
    parts = _parts(effects)
    model = chain_model("instant" in parts, 2 if "kv2" in parts else 1, "flow" in parts)
    return model, tuple(e for e in EXTRA_TERMS if e in parts)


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


def _primacy(effects, fit):
    """Sort key of coincident explanations: the first is named (material before sensor)."""
    return (sum(e in NOT_MATERIAL for e in effects), len(effects), len(fit.parameters),
            fit.statistics["bic"])


def _fit(test, model, extras):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", PeachcalWarning)
        return fit_creep(test, model, extras)


def _entry(model, extras, fit, base):
    return {"model": model, "extras": list(extras), "rmse": fit.statistics["rmse"],
            "bic_gain": base.statistics["bic"] - fit.statistics["bic"],
            "white": not fit.residual_tests["structured"], "converged": fit.converged}


def _counts(entry):
    return entry["bic_gain"] >= MIN_BIC_GAIN and entry["white"] and entry["converged"]


def diagnose_creep(test, base=None):
    """Diagnose the KV fit of ``test``; returns (diagnosis dict, best fit).

    The best fit is the base KV fit when no effect is found.
    """
    base = base if base is not None else fit_creep(test, "kv")
    before = {"model": base.model.name, "rmse": base.statistics["rmse"],
              "bic": base.statistics["bic"]}
    diagnosis = {"structured": bool(base.residual_tests["structured"]), "effects": [],
                 "ambiguous_with": [], "indistinguishable_with": [], "before": before,
                 "after": dict(before), "candidates": {}, "combinations": {}}
    if not base.residual_tests["structured"]:
        return diagnosis, base
    fits, counts = {}, {}  # frozenset of effects -> fit, and whether it counts
    for effect, (model, extras) in CANDIDATES.items():
        if effect == "load-ramp" and not test.step_load:
            continue  # a measured load history already holds the ramp
        fit = _fit(test, model, extras)
        key = frozenset({effect})
        fits[key] = fit
        diagnosis["candidates"][effect] = entry = _entry(model, extras, fit, base)
        counts[key] = _counts(entry)
    # combined: the effects that gained alone; when no single one explains the residual,
    # each of those also with the others (a ramp under an instant jump gains nothing alone)
    gained = [e for e, c in diagnosis["candidates"].items()
              if c["converged"] and c["bic_gain"] >= MIN_BIC_GAIN]
    members = [e for e, c in diagnosis["candidates"].items() if c["converged"] and (
        e in gained or (gained and not any(counts.values())))]
    _combine(test, base, members, gained, fits, counts, diagnosis)
    good = sorted((k for k, c in counts.items() if c), key=lambda k: fits[k].statistics["bic"])
    if not good:
        diagnosis["effects"] = [UNEXPLAINED]
        return diagnosis, base
    best = fits[good[0]]
    sd = best.statistics["rmse"]
    coincident, close = [], []
    for key in good:
        fit = fits[key]
        if fit.statistics["bic"] - best.statistics["bic"] >= MIN_BIC_GAIN:
            continue
        close.append(key)
        difference = float(np.sqrt(np.mean((fit.curve - best.curve) ** 2)))
        if difference < COINCIDENT_SHARE * sd:
            coincident.append((key, difference / sd if sd > 0 else 0.0))
    named, _ = min(coincident, key=lambda kd: _primacy(kd[0], fits[kd[0]]))
    # an explanation that is another coincident one plus terms fitted to nothing (offset
    # + flow + a zero drift) is nested, not a rival: not reported
    coincident = [(key, share) for key, share in coincident
                  if not any(_parts(other) < _parts(key) for other, _ in coincident)]
    chosen = fits[named]
    diagnosis["effects"] = _order(named)
    diagnosis["indistinguishable_with"] = [
        {"effects": _order(key), "separate_by": separate_by(named, key),
         "rms_difference_sd": share}
        for key, share in sorted(coincident, key=lambda kd: fits[kd[0]].statistics["bic"])
        if key != named]
    ambiguous = []
    for key in close:
        ambiguous += [e for e in _order(key - named) if e not in ambiguous]
    diagnosis["ambiguous_with"] = ambiguous
    diagnosis["after"] = {"model": chosen.model.name + "".join(f"+{x}" for x in chosen.extras),
                          "rmse": chosen.statistics["rmse"], "bic": chosen.statistics["bic"]}
    diagnosis["added_parameters"] = _added_parameters(chosen, base)
    return diagnosis, chosen


def _combine(test, base, members, gained, fits, counts, diagnosis):
    """Fit the combinations of ``members`` (pairs, then triples where supported)."""
    n = len(test.t)

    whitened = {e for e in members if counts[frozenset({e})] and e not in NOT_MATERIAL}

    def attempt(key):
        if key in fits or _redundant(key):
            return
        if key & whitened and len(key - NOT_MATERIAL) > 1 and "second-retardation" in key:
            # a material element that whitens alone is not joined by a second KV element:
            # that pair's only freedom is the degenerate limit (a second KV element as
            # fast as a spring or as slow as a dashpot), which costs thousands of
            # iterations. Spring and dashpot are tried together: under correlated noise
            # either alone can look white on a Burgers body
            return
        model, extras = _combined(key)
        fit = _fit(test, model, extras)
        fits[key] = fit
        entry = _entry(model, extras, fit, base)
        parts = [frozenset(p) for p in combinations(key, len(key) - 1)]
        entry["effects"] = _order(key)
        entry["bic_gain_over_parts"] = min(
            fits[p].statistics["bic"] - fit.statistics["bic"] for p in parts if p in fits)
        earned = entry["bic_gain_over_parts"] >= MIN_BIC_GAIN
        counts[key] = _counts(entry) and earned
        diagnosis["combinations"]["+".join(entry["effects"])] = entry
        return earned and not entry["white"] and entry["converged"]

    structured_pairs = [frozenset(pair) for pair in combinations(members, 2)
                        if set(pair) & set(gained) and attempt(frozenset(pair))]
    if MAX_COMBINED < 3 or any(counts.values()):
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


def diagnose_friction(tests, base=None):
    """Diagnose the Coulomb fit of ``tests``; returns (diagnosis dict, best fit).

    A candidate counts when its added term is significant (F-test, p < FRICTION_ALPHA)
    and it lowers the BIC; the best by BIC is named, the others that count and are
    within MIN_BIC_GAIN of it are ``ambiguous_with``.
    """
    base = base if base is not None else fit_friction(tests, "coulomb")
    before = {"model": base.model, "rmse": base.statistics["rmse"],
              "bic": base.statistics["bic"]}
    diagnosis = {"structured": bool(base.residual_tests["structured"]), "effects": [],
                 "ambiguous_with": [], "before": before, "after": dict(before),
                 "candidates": {}}
    fits = {}
    for effect, model in FRICTION_EFFECTS.items():
        fit = fit_friction(tests, model)
        _, p_value, _ = fit.ols.compare_f_test(base.ols)
        fits[effect] = fit
        diagnosis["candidates"][effect] = {
            "model": model, "rmse": fit.statistics["rmse"], "p_value": float(p_value),
            "bic_gain": base.statistics["bic"] - fit.statistics["bic"]}
    good = sorted((e for e, c in diagnosis["candidates"].items()
                   if c["p_value"] < FRICTION_ALPHA and c["bic_gain"] > 0),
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


def diagnose_load_levels(fits):
    """``nonlinear-stiffness``: does the fitted stiffness k change with the load?

    Needs three specimens or more at two load levels or more (5 % apart). The linear
    model says k does not depend on F; a regression k = k0 + s (F - F_mean) with
    s significant (p < LOAD_ALPHA) names the effect. Returns a dict or None.
    """
    import numpy as np
    import statsmodels.api as sm

    force = np.array([f.test.nominal_force for f in fits])
    k = np.array([f.parameters["k"].value for f in fits])
    if len(fits) < 3 or np.ptp(force) < 0.05 * force.mean():
        return None
    centred = force - force.mean()
    trend = sm.OLS(k, sm.add_constant(centred)).fit()
    p_value = float(trend.pvalues[1])
    detected = p_value < LOAD_ALPHA
    before = float(np.sqrt(np.mean((k - k.mean()) ** 2)))
    after = float(np.sqrt(np.mean(trend.resid**2))) if detected else before
    return {"effects": ["nonlinear-stiffness"] if detected else [],
            "loads_N": force.tolist(), "k_N_m": k.tolist(), "p_value": p_value,
            "before": {"model": "k independent of the load", "rmse_k": before},
            "after": {"model": "k linear in the load" if detected else
                      "k independent of the load", "rmse_k": after},
            "added_parameters": {"dk_dF": {
                "value": float(trend.params[1]), "stderr": float(trend.bse[1]),
                "unit": "1/m", "meaning": "change of the stiffness per newton of load "
                                          "(at the mean load of the specimens)"}}
            if detected else {}}

