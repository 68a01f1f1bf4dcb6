"""The diagnosis of a creep fit: is the residual structured, and which effect of the
catalogue (docs/formats.md, effect names) explains it?

Each candidate effect is the fitted model augmented by one element or term; a
candidate explains the residual when it lowers the BIC by at least
:data:`MIN_BIC_GAIN` (strong evidence) *and* leaves a residual that the runs and
Ljung–Box tests call white. The best such candidate names the effect; others
within :data:`MIN_BIC_GAIN` of it, also white, are ``ambiguous_with``. A structured
residual that no candidate whitens is ``unexplained``: no name is forced onto it.
Only one effect per curve is sought (combinations are not tried yet).
"""

import warnings

from peachcal.errors import PeachcalWarning
from peachcal.lab.fit import EXTRA_TERMS, fit_creep, fit_friction

__all__ = ["CANDIDATES", "EFFECTS", "FRICTION_EFFECTS", "MIN_BIC_GAIN", "diagnose_creep",
           "diagnose_friction", "diagnose_load_levels"]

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

#: BIC decrease that counts as strong evidence (Kass & Raftery 1995: > 10)
MIN_BIC_GAIN = 10.0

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


def diagnose_creep(test, base=None):
    """Diagnose the KV fit of ``test``; returns (diagnosis dict, best fit).

    The best fit is the base KV fit when no effect is found.
    """
    base = base if base is not None else fit_creep(test, "kv")
    before = {"model": base.model.name, "rmse": base.statistics["rmse"],
              "bic": base.statistics["bic"]}
    diagnosis = {"structured": bool(base.residual_tests["structured"]), "effects": [],
                 "ambiguous_with": [], "before": before, "after": dict(before),
                 "candidates": {}}
    if not base.residual_tests["structured"]:
        return diagnosis, base
    fits = {}
    for effect, (model, extras) in CANDIDATES.items():
        if effect == "load-ramp" and not test.step_load:
            continue  # a measured load history already holds the ramp
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", PeachcalWarning)
            fit = fit_creep(test, model, extras)
        fits[effect] = fit
        diagnosis["candidates"][effect] = {
            "model": model, "extras": list(extras), "rmse": fit.statistics["rmse"],
            "bic_gain": base.statistics["bic"] - fit.statistics["bic"],
            "white": not fit.residual_tests["structured"], "converged": fit.converged}
    good = sorted((e for e, c in diagnosis["candidates"].items()
                   if c["bic_gain"] >= MIN_BIC_GAIN and c["white"] and c["converged"]),
                  key=lambda e: fits[e].statistics["bic"])
    if not good:
        diagnosis["effects"] = [UNEXPLAINED]
        return diagnosis, base
    best = good[0]
    diagnosis["effects"] = [best]
    diagnosis["ambiguous_with"] = [
        e for e in good[1:]
        if fits[e].statistics["bic"] - fits[best].statistics["bic"] < MIN_BIC_GAIN]
    chosen = fits[best]
    diagnosis["after"] = {"model": chosen.model.name + "".join(f"+{x}" for x in chosen.extras),
                          "rmse": chosen.statistics["rmse"], "bic": chosen.statistics["bic"]}
    diagnosis["added_parameters"] = _added_parameters(chosen, base)
    return diagnosis, chosen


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

