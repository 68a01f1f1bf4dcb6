"""params.yaml: the one hand-off document that every step after the lab fits reads, and
its schema.

The schema (pydantic) says every section and field with its unit and bounds: a
parameter is ``{value, stderr, unit}`` with a finite value (positive where the physics
needs it: stiffness, damping, density, step), a stderr >= 0 or null; unknown sections
are refused; entries the schema does not name (provenance, statistics, diagnosis)
are kept as they are. :func:`load_params` reads and validates a file and returns the
document as read (a file written by any version loads unchanged and round-trips
exactly); :func:`as_params` gives the typed view (:class:`Params`) that the code
inside works with. Every problem is an :class:`InputError` naming the file and the
key (``dem.cn.value``).
"""

import warnings
from pathlib import Path
from typing import Annotated, Any

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator

from peachcal import __version__, paper
from peachcal.dem.contact import LAW_FIELDS, SERIES_FIELDS
from peachcal.errors import InputError, PeachcalWarning
from peachcal.files import read_yaml
from peachcal.lab.creep import CREEP_MODELS
from peachcal.lab.documents import now

__all__ = ["SECTIONS", "DemSection", "Params", "Quantity", "as_params", "input_error",
           "load_params", "merge_params", "parse_params", "validate_params"]

#: top-level sections of params.yaml, in the order they are written
SECTIONS = ("peachcal", "fruit", "creep", "relaxation", "friction", "dem", "calibration",
            "scene")

Finite = Annotated[float, Field(allow_inf_nan=False)]
Positive = Annotated[float, Field(gt=0, allow_inf_nan=False)]
NonNegative = Annotated[float, Field(ge=0, allow_inf_nan=False)]


class _Document(BaseModel):
    """A mapping of the document: numbers are numbers (no "1.5" strings, no booleans),
    and keys the schema does not name are kept."""

    model_config = ConfigDict(strict=True, extra="allow", frozen=True)


class Quantity(_Document):
    """A value in SI with its standard error (null: not estimated) and its unit."""

    value: Finite
    stderr: NonNegative | None = None
    unit: str


class PositiveQuantity(Quantity):
    value: Positive


class NonNegativeQuantity(Quantity):
    value: NonNegative


class PopulationStatistic(_Document):
    mean: Finite
    sd: NonNegative
    #: sd / |mean|; null (with cv_reason) for a zero mean
    cv: NonNegative | None = None
    unit: str


class Population(_Document):
    """Mean, sd and CV of each parameter across the specimens, and their correlations."""

    n_specimens: Annotated[int, Field(ge=1)]
    parameters: dict[str, PopulationStatistic]
    correlation: dict[str, dict[str, Finite | None]] = {}


class Load(_Document):
    force_N: Positive
    step: bool = True
    duration_s: Positive


class Specimen(_Document):
    height_m: Positive | None = None
    diameter_m: Positive | None = None


class CreepEntry(_Document):
    """One specimen's creep fit (or the population's, without load and specimen)."""

    sample_id: str | None = None
    model: str
    #: the model's own parameters must be positive (checked with the model); the extra
    #: terms of a diagnosed fit (offset x0, drift, load onset t_on) may be any number
    parameters: dict[str, Quantity]
    load: Load | None = None
    specimen: Specimen | None = None
    diagnosis: dict[str, Any] = {}

    @field_validator("model")
    @classmethod
    def _known_model(cls, model):
        if model not in CREEP_MODELS:
            raise ValueError(f"unknown creep model {model!r}: expected one of "
                             f"{', '.join(CREEP_MODELS)}")
        return model


class CreepSection(CreepEntry):
    """fit-creep's document: one specimen, or several with their population."""

    population: Population | None = None
    specimens: list[CreepEntry] | None = None

    @property
    def entries(self):
        """The specimens' entries (the section itself for one specimen)."""
        return self.specimens if self.specimens else [self]


#: the models of fit-relaxation (lab/relaxation.py's RELAXATION_MODELS; "mixed": a
#: population whose specimens differ)
RELAXATION_MODELS = ("maxwell", "maxwell2", "prony", "peleg", "mixed")


class RelaxationSection(_Document):
    """fit-relaxation's document (docs/relaxation.md): one specimen, or several with
    their population; each parameter a Quantity (the stiffnesses and times of a Prony
    series, or Peleg's F0, k1, k2), the rest (hold, diagnosis, creep_equivalent) kept."""

    model: str
    parameters: dict[str, Quantity]
    specimens: list[dict[str, Any]] | None = None

    @field_validator("model")
    @classmethod
    def _known_model(cls, model):
        if model not in RELAXATION_MODELS:
            raise ValueError(f"unknown relaxation model {model!r}: expected one of "
                             f"{', '.join(RELAXATION_MODELS)}")
        return model


class FrictionParameters(_Document):
    mu: NonNegativeQuantity
    offset_N: Quantity | None = None


class FrictionSection(_Document):
    model: str = "coulomb"
    parameters: FrictionParameters


class FruitSection(_Document):
    """Whole-fruit properties from the creep files' metadata."""

    model_config = ConfigDict(strict=True, extra="forbid", frozen=True)
    density: PositiveQuantity | None = None
    diameter: PositiveQuantity | None = None


class DemSection(_Document):
    """The DEM contact inputs calibrate-dem gives: the main Kelvin–Voigt element (kn, cn),
    the tangential terms (ks, cs), friction, the calibration step, and the series
    elements of the richer models (0 or absent: none)."""

    model: str = "kv"
    kn: PositiveQuantity
    cn: NonNegativeQuantity
    ks: NonNegativeQuantity
    cs: NonNegativeQuantity
    mu: NonNegativeQuantity
    dt: PositiveQuantity
    k_inst: NonNegativeQuantity | None = None
    c_flow: NonNegativeQuantity | None = None
    kn2: NonNegativeQuantity | None = None
    cn2: NonNegativeQuantity | None = None
    density: PositiveQuantity | None = None
    #: {input: {input: r}}: the correlations of the inputs' estimates (calibrate-dem)
    correlations: dict[str, dict[str, Finite | None]] = {}

    def contact_inputs(self):
        """{name: value} of the contact inputs present (dem.contact.LAW_FIELDS)."""
        return {n: float(getattr(self, n).value) for n in LAW_FIELDS
                if getattr(self, n) is not None}

    def value(self, name, default=0.0):
        q = getattr(self, name, None)
        return default if q is None else float(q.value)


class Params(_Document):
    """The typed view of a params document."""

    model_config = ConfigDict(strict=True, extra="forbid", frozen=True)
    peachcal: dict[str, Any] | None = None
    fruit: FruitSection | None = None
    creep: CreepSection | None = None
    relaxation: RelaxationSection | None = None
    friction: FrictionSection | None = None
    dem: DemSection | None = None
    calibration: dict[str, Any] | None = None
    scene: dict[str, Any] | None = None

    @property
    def density(self):
        """The fruit density [kg/m^3] of the DEM (dem.density, else fruit.density), or
        None when neither says."""
        for q in ((self.dem.density if self.dem else None),
                  (self.fruit.density if self.fruit else None)):
            if q is not None:
                return float(q.value)
        return None


_MESSAGES = {
    "missing": lambda e: "missing",
    "extra_forbidden": lambda e: "unknown key",
    "greater_than": lambda e: f"must be positive, got {e['input']!r}",
    "greater_than_equal": lambda e: f"must be >= {e['ctx']['ge']}, got {e['input']!r}",
    "finite_number": lambda e: f"expected a finite number, got {e['input']!r}",
    "float_type": lambda e: f"expected a number, got {e['input']!r}",
    "int_type": lambda e: f"expected a whole number, got {e['input']!r}",
    "string_type": lambda e: f"expected text, got {e['input']!r}",
    "bool_type": lambda e: f"expected true or false, got {e['input']!r}",
    "dict_type": lambda e: f"expected a mapping, got {type(e['input']).__name__}",
    "model_type": lambda e: f"expected a mapping, got {type(e['input']).__name__}",
    "list_type": lambda e: f"expected a list, got {type(e['input']).__name__}",
    "value_error": lambda e: str(e["ctx"]["error"]),
    "literal_error": lambda e: f"{e['input']!r}: expected {e['ctx']['expected']}",
    "less_than": lambda e: f"must be below {e['ctx']['lt']}, got {e['input']!r}",
}


def input_error(exc, path, *, known=None, prefix=""):
    """The first error of a pydantic ValidationError as an InputError naming ``path`` and
    the dotted key. ``known``: {dotted parent: allowed keys} for 'unknown key' messages."""
    error = exc.errors()[0]
    key = prefix + ".".join(str(part) for part in error["loc"])
    message = _MESSAGES.get(error["type"], lambda e: e["msg"])(error)
    if error["type"] == "extra_forbidden" and known is not None:
        parent = key.rpartition(".")[0]
        if parent in known:
            message += f": expected one of {', '.join(known[parent])}"
    return InputError(message, file=path, key=key or None)


_KNOWN = {"": SECTIONS, "fruit": ("density", "diameter")}


def parse_params(doc, path="params.yaml"):
    """The typed :class:`Params` of a document; InputError names the file and the key."""
    if not isinstance(doc, dict):
        raise InputError(f"expected a YAML mapping at the top, got {type(doc).__name__}",
                         file=path)
    try:
        params = Params.model_validate(doc)
    except ValidationError as exc:
        raise input_error(exc, path, known=_KNOWN) from None
    creep = params.creep
    if creep is not None:
        for i, entry in enumerate(creep.specimens or []):
            _check_model_parameters(entry, path, f"creep.specimens.{i}")
        _check_model_parameters(creep, path, "creep")
    _check_series_chain(params.dem, path)
    return params


#: the series elements of a contact's normal chain (0 or absent: none)
SERIES_ELEMENTS = SERIES_FIELDS


def _check_series_chain(dem, path):
    """A series element needs cn > 0 on the main Kelvin–Voigt element: the integrator
    eliminates the chain through that dashpot (docs/dem.md §2, every series term of the
    contact force is scaled by cn), so with cn = 0 the elements would drop out of the
    force and the contact would be a bare spring kn."""
    if dem is None or dem.cn.value > 0:
        return
    present = [name for name in SERIES_ELEMENTS if dem.value(name) > 0]
    if present:
        raise InputError(f"must be positive with the series element{'s' * (len(present) > 1)} "
                         f"{', '.join(present)} (the series chain acts through the main "
                         f"dashpot), got {dem.cn.value!r}: give cn > 0, or set "
                         f"{', '.join(present)} to 0", file=path, key="dem.cn.value")


def _check_model_parameters(entry, path, where):
    if where == "creep" and entry.specimens and entry.model == "kv":
        # a population of mixed models carries the KV element they share
        required = ("k", "b", "t_rel")
    else:
        required = [p.name for p in CREEP_MODELS[entry.model].parameters]
    for name in required:
        if name not in entry.parameters:
            raise InputError(f"missing: model {entry.model} has {', '.join(required)}",
                             file=path, key=f"{where}.parameters.{name}")
        value = entry.parameters[name].value
        if not value > 0:
            raise InputError(f"must be positive, got {value!r}", file=path,
                             key=f"{where}.parameters.{name}.value")


def validate_params(doc, path="params.yaml"):
    """Check a params document against the schema and return it unchanged; warn on
    implausible values (a fruit density outside the range of whole fruit)."""
    params = parse_params(doc, path)
    density = params.fruit.density.value if params.fruit and params.fruit.density else None
    low, high = paper.FRUIT_DENSITY_RANGE
    if density is not None and not low <= density <= high:
        warnings.warn(f"{path} [fruit.density]: {density:g} kg/m^3 is outside the "
                      f"{low:g}-{high:g} kg/m^3 of whole fruit (the paper prints "
                      f"{paper.DENSITY_STATED:g}): kept as given, check it", PeachcalWarning,
                      stacklevel=2)
    return doc


def as_params(params):
    """The typed view of ``params``: a :class:`Params` as it is, a document validated."""
    return params if isinstance(params, Params) else parse_params(params)


def load_params(path):
    """Read and validate a params.yaml; the document as read (InputError names the key).

    Parameters
    ----------
    path : path
        The params.yaml (docs/formats.md): its values in SI with a ``unit`` each (the
        contact's kn [N/m] and cn [N s/m], the friction mu [1], the fruit density
        [kg/m^3], ...).

    Returns
    -------
    dict
        The document as read, checked against the schema (:func:`as_params` gives its
        typed view). A fruit density outside the range of whole fruit gives a
        PeachcalWarning and is kept.

    Raises
    ------
    InputError
        The file cannot be read, is not YAML, is empty, or breaks the schema (naming
        the key).
    """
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

