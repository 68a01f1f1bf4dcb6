"""The lab fits as documents: the creep and friction sections of params.yaml (the
result keys of docs/formats.md), each entry with its provenance (input file sha256,
peachcal version, UTC timestamp, model). Fits become plain data here and nowhere else.
"""

import math
from datetime import UTC, datetime

from peachcal import __version__
from peachcal.files import REASON_SUFFIX
from peachcal.lab.diagnose import diagnose_load_levels, one_load_level
from peachcal.lab.fit import population_summary
from peachcal.lab.noise import structured_verdict

__all__ = ["creep_document", "friction_document", "fruit_section", "now", "provenance"]


def now():
    return datetime.now(UTC).isoformat(timespec="seconds")


def provenance(sources, model):
    files = [{"file": str(path), "sha256": sha} for path, sha in sources]
    doc = {"peachcal_version": __version__, "timestamp": now(), "model": model}
    if len(files) == 1:
        doc.update(files[0])
    else:
        doc["files"] = files
    return doc


def _specimen_entry(fit):
    test = fit.test
    entry = {
        "sample_id": test.sample_id,
        "model": fit.model.name,
        "parameters": {name: p.to_dict() for name, p in fit.parameters.items()},
        "correlations": fit.correlations,
        **({} if fit.correlations_reason is None else
           {"correlations" + REASON_SUFFIX: fit.correlations_reason}),
        "statistics": fit.statistics,
        "converged": fit.converged,
        "load": {"force_N": test.nominal_force, "step": test.step_load,
                 "duration_s": test.load_duration},
        "specimen": {"height_m": test.specimen_height, "diameter_m": test.specimen_diameter},
        "diagnosis": {
            **structured_verdict(fit.residual_tests),
            "residual_tests": {"runs_p": fit.residual_tests["runs_p"],
                               "ljung_box_p": fit.residual_tests["ljung_box_p"]},
        },
        "provenance": provenance([(test.source, test.sha256)], fit.model.name),
    }
    if fit.extras:
        entry["extras"] = list(fit.extras)
    if fit.diagnosis is not None:
        # the diagnosis speaks of the plain KV fit; residual_tests of the fit reported here
        entry["diagnosis"] = {**fit.diagnosis, "residual_tests": entry["diagnosis"][
            "residual_tests"]}
    if fit.moduli is not None:
        entry["moduli"] = {name: p.to_dict() for name, p in fit.moduli.items()}
    if fit.warnings:
        entry["warnings"] = list(fit.warnings)
    return entry


def creep_document(fits):
    """The fit-creep document for one or several specimens. When the specimens' models
    differ (``--model auto``), the population and the top-level parameters are those
    they share (the KV element), and the top-level model is ``kv``."""
    models = {f.model.name for f in fits}
    if len(fits) == 1:
        return _specimen_entry(fits[0])
    specimens = [_specimen_entry(f) for f in fits]
    population = population_summary(fits)
    n = len(fits)
    parameters = {}
    for name, stats in population["parameters"].items():
        parameters[name] = {"value": stats["mean"],
                            "stderr": stats["sd"] / math.sqrt(n), "unit": stats["unit"]}
    rss = sum(f.statistics["rmse"] ** 2 * f.statistics["n"] for f in fits)
    n_points = sum(f.statistics["n"] for f in fits)
    tss = sum(float(((f.test.x - f.test.x.mean()) ** 2).sum()) for f in fits)
    doc = {
        "model": fits[0].model.name if len(models) == 1 else "kv",
        "parameters": parameters,
        "parameters_are": f"population mean of {n} specimens; stderr = sd / sqrt(n)",
        "statistics": {"rmse": math.sqrt(rss / n_points), "r2": 1 - rss / tss,
                       "aic": sum(f.statistics["aic"] for f in fits),
                       "bic": sum(f.statistics["bic"] for f in fits), "n": n_points,
                       "n_specimens": n},
        "diagnosis": {"structured": any(bool(s["diagnosis"]["structured"]) for s in specimens),
                      "structured_specimens": [s["sample_id"] for s in specimens
                                               if s["diagnosis"]["structured"]],
                      "effects": {s["sample_id"]: s["diagnosis"]["effects"]
                                  for s in specimens if "effects" in s["diagnosis"]}},
        "population": population,
        "specimens": specimens,
        "provenance": provenance([(f.test.source, f.test.sha256) for f in fits],
                                  fits[0].model.name),
    }
    if len(models) > 1:
        doc["models"] = {s["sample_id"]: s["model"] for s in specimens}
    across = diagnose_load_levels(fits)
    if across is not None:
        doc["diagnosis"]["load_levels"] = across
    single = one_load_level(fits)
    if single is not None:  # nonlinear-stiffness is untested: say what would test it
        doc["diagnosis"]["indistinguishable_with"] = [single]
    notes = [w for s in specimens for w in s.get("warnings", [])]
    if notes:
        doc["warnings"] = notes
    return doc


def fruit_section(tests):
    """Whole-fruit properties recorded in the creep files' metadata, averaged; or None."""
    section = {}
    for key, name, unit in (("fruit_density_kg_m3", "density", "kg/m^3"),
                            ("fruit_diameter_m", "diameter", "m")):
        values = [t.metadata[key] for t in tests if isinstance(t.metadata.get(key), float)]
        if values:
            mean = sum(values) / len(values)
            sd = (math.sqrt(sum((v - mean) ** 2 for v in values) / (len(values) - 1))
                  if len(values) > 1 else None)
            section[name] = {"value": mean, "stderr": None if sd is None else
                             sd / math.sqrt(len(values)), "unit": unit, "n": len(values)}
    return section or None


def _detected_offset(fit):
    """The offset of the fit, or the one the diagnosis detected; None otherwise."""
    if fit.offset is not None:
        return fit.offset.to_dict()
    added = (fit.diagnosis or {}).get("added_parameters", {})
    if "constant-offset" in (fit.diagnosis or {}).get("effects", []) and "offset_N" in added:
        return {k: added["offset_N"][k] for k in ("value", "stderr", "unit")}
    return None


def friction_document(fit):
    """The fit-friction document (docs/formats.md)."""
    doc = {
        "model": fit.model,
        "parameters": {"mu": {**fit.mu.to_dict(), "ci95": list(fit.mu_ci95)},
                       "offset_N": _detected_offset(fit)},
        "statistics": fit.statistics,
        "diagnosis": {**(fit.diagnosis or {"structured": fit.residual_tests["structured"]}),
                      "residual_tests": {"runs_p": fit.residual_tests["runs_p"],
                                         "ljung_box_p": fit.residual_tests["ljung_box_p"]}},
        "trials": {"n": len(fit.normal), "normal_N_min": float(fit.normal.min()),
                   "normal_N_max": float(fit.normal.max()),
                   "tare_N": [t.tare for t in fit.tests],
                   "from_masses": [t.from_masses for t in fit.tests]},
        "provenance": provenance([(t.source, t.sha256) for t in fit.tests], fit.model),
    }
    if fit.warnings:
        doc["warnings"] = list(fit.warnings)
    return doc


