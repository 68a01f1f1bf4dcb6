"""Result documents (DESIGN.md §3) and the one hand-off file, params.yaml.

Fits become plain dicts here and nowhere else. Writing is atomic (temporary
file + ``os.replace``), so a failed command leaves no partial file behind, and a
second fit written to the same params.yaml merges into it. :func:`load_params`
validates a params.yaml and names the offending key on error.
"""

import json
import math
import os
import tempfile
import warnings
from datetime import UTC, datetime
from pathlib import Path

import yaml

from peachcal import __version__
from peachcal.errors import InputError, PeachcalWarning
from peachcal.fit import population_summary

__all__ = ["creep_document", "dump_yaml", "emit", "friction_document", "load_params",
           "merge_params", "read_yaml", "validate_params", "write_atomic"]

#: plausible density of whole fruit [kg/m^3]; the paper prints 132 kg/m^3
FRUIT_DENSITY_RANGE = (800.0, 1300.0)

#: DEM contact inputs of the dem section (each {value, stderr, unit})
DEM_PARAMETERS = ("kn", "cn", "ks", "cs", "mu", "dt", "k_inst", "c_flow", "kn2", "cn2",
                  "density")

#: top-level sections of params.yaml, in the order they are written
SECTIONS = ("peachcal", "fruit", "creep", "friction", "dem", "calibration", "scene")


def _now():
    return datetime.now(UTC).isoformat(timespec="seconds")


def _provenance(sources, model):
    files = [{"file": str(path), "sha256": sha} for path, sha in sources]
    doc = {"peachcal_version": __version__, "timestamp": _now(), "model": model}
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
        "statistics": fit.statistics,
        "converged": fit.converged,
        "load": {"force_N": test.nominal_force, "step": test.step_load,
                 "duration_s": test.load_duration},
        "specimen": {"height_m": test.specimen_height, "diameter_m": test.specimen_diameter},
        "diagnosis": {
            "structured": fit.residual_tests["structured"],
            "residual_tests": {"runs_p": fit.residual_tests["runs_p"],
                               "ljung_box_p": fit.residual_tests["ljung_box_p"]},
        },
        "provenance": _provenance([(test.source, test.sha256)], fit.model.name),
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
        "provenance": _provenance([(f.test.source, f.test.sha256) for f in fits],
                                  fits[0].model.name),
    }
    if len(models) > 1:
        doc["models"] = {s["sample_id"]: s["model"] for s in specimens}
    from peachcal.diagnose import diagnose_load_levels

    across = diagnose_load_levels(fits)
    if across is not None:
        doc["diagnosis"]["load_levels"] = across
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
    """The fit-friction document (DESIGN.md §3)."""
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
        "provenance": _provenance([(t.source, t.sha256) for t in fit.tests], fit.model),
    }
    if fit.warnings:
        doc["warnings"] = list(fit.warnings)
    return doc


def dem_sections(result, params):
    """The ``dem`` and ``calibration`` sections of a :class:`CalibrationResult`.

    The standard error of each DEM input is that of the fitted parameter it started
    from, scaled by the calibration's ratio (the mapping is linear to first order).
    """
    from peachcal.calibrate import (
        DEM_INPUTS,
        REPRESENTATION,
        TARGET_RMSE_REL,
        UNITS,
        specimen_from_params,
    )

    creep = params["creep"]["parameters"]
    dem = {"model": result.model, "representation": REPRESENTATION}
    for name, value in result.inputs.items():
        source = creep[DEM_INPUTS[result.model][name]]
        ratio = value / result.initial_inputs[name]
        stderr = None if source.get("stderr") is None else source["stderr"] * ratio
        dem[name] = {"value": value, "stderr": stderr, "unit": UNITS[name]}
    friction = params.get("friction", {}).get("parameters", {}).get("mu")
    dem["mu"] = ({"value": friction["value"], "stderr": friction.get("stderr"), "unit": "1",
                  "source": "fit-friction"} if friction else
                 {"value": 0.512, "stderr": None, "unit": "1",
                  "source": "assumption: the paper's peach friction (no friction fit in "
                            "params)"})
    for name in ("ks", "cs"):
        dem[name] = {"value": 0.0, "stderr": None, "unit": UNITS[name],
                     "source": "assumption: the paper gives no tangential terms; YADE's "
                               "ViscElMat with kn, cn only has none (zero shear force)"}
    dem["dt"] = {"value": result.dt, "stderr": None, "unit": "s",
                 "source": "step of the calibration runs; each scene picks its own "
                           "automatic step"}
    specimen = specimen_from_params(params)
    dem["density"] = {"value": specimen.density, "stderr": None, "unit": "kg/m^3"}
    calibration = {
        "iterations": result.iterations, "dem_runs": result.dem_runs,
        "rmse_rel_initial": result.rmse_rel_initial, "rmse_rel": result.rmse_rel,
        "target_rmse_rel": TARGET_RMSE_REL, "converged": result.converged,
        "initial": {name: {"value": v, "unit": UNITS[name]}
                    for name, v in result.initial_inputs.items()},
        "specimen": {"force_N": specimen.force, "duration_s": specimen.duration,
                     "height_m": specimen.height, "diameter_m": specimen.diameter,
                     "sphere_radius_m": specimen.radius},
        "wall_time_s": result.wall_time,
        "provenance": {"peachcal_version": __version__, "timestamp": _now(),
                       "model": result.model},
    }
    return {"dem": dem, "calibration": calibration}


# --- params.yaml ------------------------------------------------------------------------


def _fail(path, key, reason):
    raise InputError(reason, file=path, key=key)


def _check_param(path, key, value, *, positive=False):
    if not isinstance(value, dict):
        _fail(path, key, f"expected a mapping with value, stderr, unit; got {value!r}")
    for needed in ("value", "unit"):
        if needed not in value:
            _fail(path, f"{key}.{needed}", "missing")
    v = value["value"]
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
        _fail(path, f"{key}.value", f"expected a finite number, got {v!r}")
    if positive and v <= 0:
        _fail(path, f"{key}.value", f"must be positive, got {v!r}")
    s = value.get("stderr")
    if s is not None and (isinstance(s, bool) or not isinstance(s, int | float) or
                          not math.isfinite(s) or s < 0):
        _fail(path, f"{key}.stderr", f"expected a number >= 0 or null, got {s!r}")
    if not isinstance(value["unit"], str):
        _fail(path, f"{key}.unit", f"expected a unit string, got {value['unit']!r}")


def _check_fit_section(path, name, section, required):
    if not isinstance(section, dict):
        _fail(path, name, f"expected a mapping, got {type(section).__name__}")
    if "parameters" not in section or not isinstance(section["parameters"], dict):
        _fail(path, f"{name}.parameters", "missing or not a mapping")
    for key in required:
        if key not in section["parameters"]:
            _fail(path, f"{name}.parameters.{key}", "missing")
    for key, value in section["parameters"].items():
        if value is None and key == "offset_N":
            continue
        _check_param(path, f"{name}.parameters.{key}", value, positive=key != "offset_N")


def validate_params(doc, path="params.yaml"):
    """Check the structure of a params document; warn on implausible values."""
    if not isinstance(doc, dict):
        _fail(path, None, f"expected a YAML mapping at the top, got {type(doc).__name__}")
    for key in doc:
        if key not in SECTIONS:
            _fail(path, key, f"unknown section: expected one of {', '.join(SECTIONS)}")
    if "creep" in doc:
        from peachcal.models.creep import CREEP_MODELS

        model = doc["creep"].get("model") if isinstance(doc["creep"], dict) else None
        if model not in CREEP_MODELS:
            _fail(path, "creep.model", f"unknown creep model {model!r}: expected one of "
                  f"{', '.join(CREEP_MODELS)}")
        required = [p.name for p in CREEP_MODELS[model].parameters]
        _check_fit_section(path, "creep", doc["creep"], required)
    if "friction" in doc:
        _check_fit_section(path, "friction", doc["friction"], ["mu"])
    if "dem" in doc:
        dem = doc["dem"]
        if not isinstance(dem, dict):
            _fail(path, "dem", "expected a mapping")
        for key in ("kn", "cn", "ks", "cs", "mu", "dt"):
            if key not in dem:
                _fail(path, f"dem.{key}", "missing")
        for key in DEM_PARAMETERS:
            if key in dem:
                _check_param(path, f"dem.{key}", dem[key], positive=key in ("kn", "dt"))
    fruit = doc.get("fruit")
    if fruit is not None:
        if not isinstance(fruit, dict):
            _fail(path, "fruit", "expected a mapping")
        for key, value in fruit.items():
            _check_param(path, f"fruit.{key}", value, positive=True)
        density = fruit.get("density", {}).get("value")
        low, high = FRUIT_DENSITY_RANGE
        if density is not None and not low <= density <= high:
            warnings.warn(f"{path} [fruit.density]: {density:g} kg/m^3 is outside the "
                          f"{low:g}-{high:g} kg/m^3 of whole fruit (the paper prints 132): "
                          "kept as given, check it", PeachcalWarning, stacklevel=2)
    return doc


def read_yaml(path, what):
    """A YAML file as Python data; every problem an InputError naming the file (and the
    line of a syntax error). ``what`` names the expected file in the messages."""
    path = Path(path)
    if path.is_dir():
        raise InputError(f"is a directory, expected a {what} YAML file", file=path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise InputError("no such file", file=path) from None
    except UnicodeDecodeError:
        raise InputError(f"not UTF-8 text, expected a {what} YAML file", file=path) from None
    except OSError as exc:
        raise InputError(f"cannot read: {exc.strerror}", file=path) from None
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        row = mark.line + 1 if mark is not None else None
        problem = getattr(exc, "problem", None) or "malformed YAML"
        raise InputError(f"malformed YAML: {problem}", file=path, row=row) from None


def load_params(path):
    """Read and validate a params.yaml; InputError names the offending key."""
    doc = read_yaml(path, "params")
    if doc is None:
        raise InputError("empty params file", file=path)
    return validate_params(doc, path)


def merge_params(path, updates):
    """The params document at ``path`` (if any; None starts a new one) with ``updates``'
    sections replaced."""
    doc = load_params(path) if path is not None and Path(path).exists() else {}
    doc = {**doc, **{k: v for k, v in updates.items() if v is not None}}
    doc["peachcal"] = {"document": "params", "version": __version__, "updated": _now()}
    ordered = {key: doc[key] for key in SECTIONS if key in doc}
    return validate_params(ordered, path or "params.yaml")


def dump_yaml(doc):
    return yaml.safe_dump(doc, sort_keys=False, allow_unicode=True, width=100)


def write_atomic(path, data):
    """Write text or bytes to ``path`` through a temporary file in the same folder."""
    path = Path(path)
    mode = "wb" if isinstance(data, bytes) else "w"
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent or ".")
    try:
        with os.fdopen(fd, mode, **({} if mode == "wb" else {"encoding": "utf-8"})) as fh:
            fh.write(data)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def emit(doc, *, as_json, stream):
    """Print the document as JSON on ``stream`` when asked (nothing else goes there)."""
    if as_json:
        stream.write(json.dumps(doc, indent=2, allow_nan=False) + "\n")
