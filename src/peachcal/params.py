"""params.yaml: the one hand-off document that every step after the lab fits reads.

:func:`load_params` reads and validates it, naming the file and the offending key on
error; :func:`merge_params` replaces sections of an existing document (a second fit
written to the same file merges into it).
"""

import math
import warnings
from pathlib import Path

from peachcal import __version__, paper
from peachcal.errors import InputError, PeachcalWarning
from peachcal.files import read_yaml
from peachcal.lab.creep import CREEP_MODELS
from peachcal.lab.documents import now

__all__ = ["load_params", "merge_params", "validate_params"]

FRUIT_DENSITY_RANGE = paper.FRUIT_DENSITY_RANGE

#: DEM contact inputs of the dem section (each {value, stderr, unit})
DEM_PARAMETERS = ("kn", "cn", "ks", "cs", "mu", "dt", "k_inst", "c_flow", "kn2", "cn2",
                  "density")

#: top-level sections of params.yaml, in the order they are written
SECTIONS = ("peachcal", "fruit", "creep", "friction", "dem", "calibration", "scene")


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
    doc["peachcal"] = {"document": "params", "version": __version__, "updated": now()}
    ordered = {key: doc[key] for key in SECTIONS if key in doc}
    return validate_params(ordered, path or "params.yaml")
