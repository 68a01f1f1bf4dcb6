"""The relaxation stage on test files: the diagnosis of a standard-linear-solid fit, the
``relaxation`` section of params.yaml and its creep equivalent (what ``fit-relaxation``
runs; docs/relaxation.md).

The diagnosis, simple on purpose: is the SLS residual structured (the runs and
Ljung–Box tests of lab/noise.py)? Which of the named effects (:data:`RELAXATION_EFFECTS`)
lowers the BIC by more than :data:`BIC_MARGIN`? The best is named; a second effect is
added on top of it when it gains that margin again; a structured residual that no
effect explains is ``unexplained``.
"""

import copy
import math
import warnings

from peachcal.errors import PeachcalWarning
from peachcal.files import REASON_SUFFIX
from peachcal.lab.documents import provenance
from peachcal.lab.fit import population_summary
from peachcal.lab.relaxation import fit_relaxation, read_relaxation_csv
from peachcal.lab.relaxation_creep import creep_equivalent
from peachcal.lab.threads import one_blas_thread

__all__ = ["BIC_MARGIN", "RELAXATION_EFFECTS", "diagnose_relaxation",
           "fit_relaxation_files", "relaxation_document"]

#: BIC gain an effect must bring to be named (and the width of ``ambiguous_with``)
BIC_MARGIN = 10.0
#: effect name -> (arms, extra terms, what it means)
RELAXATION_EFFECTS = {
    "second-relaxation": (2, (), "a second Maxwell arm (two relaxation times)"),
    "broad-spectrum": (None, (), "three or more Maxwell arms (a broad spectrum of "
                                 "relaxation times)"),
    "load-ramp": (1, ("ramp",), "a deformation declared as held but applied over t_ramp"),
    "baseline-offset": (1, ("offset",), "a zero error of the force sensor"),
    "sensor-drift": (1, ("drift",), "a drift of the force sensor (N/s)"),
}
SEPARATE_OFFSET = ("an undeformed baseline before the deformation (a displacement_mm "
                   "column starting at 0): under a held deformation the offset is k_e d0")


def _candidates(test):
    names = list(RELAXATION_EFFECTS)
    if test.held:
        names.remove("baseline-offset")  # the same curve as k_e: indistinguishable
    else:
        names.remove("load-ramp")  # the displacement column holds the ramp
        if not test.baseline.any():
            names.remove("baseline-offset")
    return names


def _fit_effects(test, effects, cache):
    key = tuple(sorted(effects))
    if key in cache:
        return cache[key]
    arms, extras = 1, []
    for name in effects:
        n, terms, _ = RELAXATION_EFFECTS[name]
        arms = max(arms, n if n is not None else 3)
        extras += terms
    try:
        if "broad-spectrum" in effects:
            fits = [fit_relaxation(test, "prony" if n is None else "maxwell", extras)
                    for n in (None,)]
            fit = fits[0]
            if fit.n_arms < 3:  # BIC keeps fewer arms: no broad spectrum
                fit = None
        else:
            fit = fit_relaxation(test, {1: "maxwell", 2: "maxwell2"}[arms], extras)
    except (ValueError, RuntimeError, FloatingPointError):
        fit = None
    cache[key] = fit
    return fit


def _label(fit):
    return fit.model + "".join(f"+{e}" for e in fit.extras)


def diagnose_relaxation(test, base):
    """Diagnose the SLS fit ``base`` of ``test``.

    Returns
    -------
    diagnosis : dict
        ``structured``, ``effects`` (names of :data:`RELAXATION_EFFECTS`, ``[]`` or
        ``["unexplained"]``), ``before`` / ``after`` ({model, rmse [N], bic}),
        ``ambiguous_with``, ``indistinguishable_with`` ([{effects, separate_by}]),
        ``candidates`` ({effect: {model, rmse, bic_gain}}).
    best : RelaxationFit
        The fit of the effects named (``base`` when none).
    """
    structured = base.residual_tests["structured"]
    cache = {(): base}
    bic0 = base.statistics["bic"]
    gains, candidates = {}, {}
    for name in _candidates(test):
        fit = _fit_effects(test, [name], cache)
        if fit is None:
            continue
        gains[name] = bic0 - fit.statistics["bic"]
        candidates[name] = {"model": _label(fit), "rmse": fit.statistics["rmse"],
                            "bic_gain": gains[name], "converged": fit.converged}
    chosen = []
    if gains and max(gains.values()) > BIC_MARGIN:
        chosen = [max(gains, key=gains.get)]
        best = cache[(chosen[0],)]
        modes = {"second-relaxation", "broad-spectrum"}
        for name in sorted(gains, key=gains.get, reverse=True):
            if name in chosen or (name in modes and chosen[0] in modes):
                continue
            pair = _fit_effects(test, [chosen[0], name], cache)
            if pair is not None and best.statistics["bic"] - pair.statistics["bic"] > \
                    BIC_MARGIN:
                chosen.append(name)
                best = pair
                break
    else:
        best = base
    effects = chosen if chosen else (["unexplained"] if structured else [])
    ambiguous = [] if not chosen else [
        name for name, g in gains.items()
        if name not in chosen and gains[chosen[0]] - g < BIC_MARGIN]
    indistinguishable = []
    if test.held:
        indistinguishable.append({"effects": ["baseline-offset"], "separate_by": SEPARATE_OFFSET})
    diagnosis = {
        "structured": structured,
        "effects": effects,
        "before": {"model": _label(base), "rmse": base.statistics["rmse"], "bic": bic0},
        "after": {"model": _label(best), "rmse": best.statistics["rmse"],
                  "bic": best.statistics["bic"]},
        "ambiguous_with": ambiguous,
        "indistinguishable_with": indistinguishable,
        "candidates": candidates,
    }
    return diagnosis, best


def _entry(fit, with_creep=True):
    test = fit.test
    entry = {
        "sample_id": test.sample_id,
        "model": fit.model,
        "parameters": {name: p.to_dict() for name, p in fit.parameters.items()},
        "correlations": fit.correlations,
        "statistics": fit.statistics,
        "converged": fit.converged,
        "hold": {"displacement_m": test.d0, "held": test.held,
                 "duration_s": test.hold_duration},
        "specimen": {"height_m": test.specimen_height, "diameter_m": test.specimen_diameter},
        "diagnosis": {**(fit.diagnosis or {"structured": fit.residual_tests["structured"]}),
                      "residual_tests": {"runs_p": fit.residual_tests["runs_p"],
                                         "ljung_box_p": fit.residual_tests["ljung_box_p"]}},
        "provenance": provenance([(test.source, test.sha256)], fit.model),
    }
    if fit.extras:
        entry["extras"] = list(fit.extras)
    if fit.n_arms:
        entry["n_arms"] = fit.n_arms
    if with_creep and fit.model != "peleg":
        entry["creep_equivalent"] = creep_equivalent(fit)
    elif with_creep:
        entry["creep_equivalent" + REASON_SUFFIX] = ("Peleg's model is not a Prony series: "
                                                     "no exact creep compliance")
    if fit.warnings:
        entry["warnings"] = list(fit.warnings)
    return entry


def relaxation_document(fits):
    """The fit-relaxation document (docs/formats.md, ``relaxation``): one specimen's
    entry, or the population of several (parameters: the means, stderr = sd / sqrt(n);
    the top-level model that of the specimens when they share it)."""
    if len(fits) == 1:
        return _entry(fits[0])
    specimens = [_entry(f) for f in fits]
    models = {(f.model, f.n_arms) for f in fits}
    shared = fits if len(models) == 1 else [f for f in fits if f.model != "peleg"]
    population = population_summary(shared) if len(shared) > 1 else None
    n = len(shared)
    parameters = {} if population is None else {
        name: {"value": s["mean"], "stderr": None if s["sd"] is None else s["sd"] / math.sqrt(n),
               "unit": s["unit"]} for name, s in population["parameters"].items()}
    doc = {"model": fits[0].model if len(models) == 1 else "mixed",
           "parameters": parameters,
           "parameters_are": f"population mean of {n} specimens; stderr = sd / sqrt(n)",
           "statistics": {"n_specimens": len(fits),
                          "bic": sum(f.statistics["bic"] for f in fits),
                          "n": sum(f.statistics["n"] for f in fits)},
           "diagnosis": {"structured": any(bool(f.residual_tests["structured"]) for f in fits),
                         "effects": {s["sample_id"]: s["diagnosis"].get("effects", [])
                                     for s in specimens}},
           "population": population,
           "specimens": specimens,
           "provenance": provenance([(f.test.source, f.test.sha256) for f in fits],
                                    fits[0].model)}
    return doc


def creep_section(doc):
    """The ``creep`` section (the shape fit-creep writes, ``source: relaxation``) of a
    relaxation document, for calibrate-dem where no creep test exists; None when the
    specimens have no creep equivalent or differ in their chain."""
    doc = copy.deepcopy(doc)  # no part shared with the relaxation section (YAML anchors)
    entries = doc.get("specimens") or [doc]
    creeps = [e.get("creep_equivalent") for e in entries]
    if any(c is None for c in creeps) or len({c["model"] for c in creeps}) != 1:
        return None
    if len(creeps) == 1:
        return {**creeps[0], "provenance": doc["provenance"]}

    class _Fit:  # population_summary reads .parameters of Param-like values
        def __init__(self, parameters):
            from peachcal.lab.fit import Param
            self.parameters = {k: Param(v["value"], v["stderr"], v["unit"])
                               for k, v in parameters.items()}

    population = population_summary([_Fit(c["parameters"]) for c in creeps])
    n = len(creeps)
    return {"model": creeps[0]["model"], "source": "relaxation",
            "parameters": {name: {"value": s["mean"], "stderr": s["sd"] / math.sqrt(n),
                                  "unit": s["unit"]}
                           for name, s in population["parameters"].items()},
            "parameters_are": f"population mean of {n} specimens' creep equivalents; "
                              "stderr = sd / sqrt(n)",
            "population": population, "specimens": creeps,
            "provenance": doc["provenance"]}


@one_blas_thread
def fit_relaxation_files(files, model="maxwell", columns=None):
    """(fits, sections) of relaxation CSV ``files``: each read, fitted with ``model`` (a
    name of lab.relaxation.RELAXATION_MODELS or ``auto``: the Prony series BIC
    prefers), its SLS fit diagnosed whatever the model; ``sections``:
    ``{"relaxation": document}``."""
    tests = [read_relaxation_csv(f, columns) for f in files]
    fits = []
    for test in tests:
        base = fit_relaxation(test, "maxwell")
        diagnosis, _ = diagnose_relaxation(test, base)
        if model == "maxwell":
            fit = base
        else:
            fit = fit_relaxation(test, model)
        fit.diagnosis = diagnosis
        if not fit.converged:
            text = (f"{test.source}: the {fit.model} fit did not converge or found no "
                    "standard errors; its values are unreliable")
            fit.warnings.append(text)
            warnings.warn(text, PeachcalWarning, stacklevel=2)
        fits.append(fit)
    return fits, {"relaxation": relaxation_document(fits)}
