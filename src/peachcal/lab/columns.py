"""Column names of lab exports: a unit in brackets (``Time [s]``, ``Force (g)``), the
known headers of texture analysers and rheometers, and the column map
(``time_s=Time,strain=Strain``) that names peachcal's quantity of any other column.

peachcal's own columns carry their unit as a suffix (units.py). Instruments write
``Name [unit]`` or ``Name (unit)``: such a header is read when its name is a
peachcal quantity written in words (``Time``, ``Normal Force``; ``Distance`` is a
texture analyser's probe travel, the displacement) and its unit one of
:data:`BRACKET_UNITS` of that quantity's kind. A mass unit under a force is a
gram- or kilogram-force, converted with standard gravity g0 (whatever ``# g_m_s2:``
says: the instrument converted with g0). :data:`INSTRUMENT_HEADERS` lists the
headers of known exports and what peachcal makes of each; any other column needs the
column map. docs/formats.md, "Separators, decimal commas and instrument exports".
"""

import re
from typing import NamedTuple

from peachcal.errors import InputError
from peachcal.units import DIMENSIONLESS, G0, split_unit

__all__ = ["BRACKET_UNITS", "INSTRUMENT_HEADERS", "QUANTITY_KINDS", "SYNONYMS",
           "InstrumentHeader", "bracket_factor", "bracketed", "parse_column_map",
           "read_bracketed"]

#: unit written in brackets -> (kind, factor to SI); a mass under a force is a
#: gram-force or kilogram-force (x g0)
BRACKET_UNITS = {
    "s": ("time", 1.0), "sec": ("time", 1.0), "ms": ("time", 1e-3),
    "min": ("time", 60.0), "h": ("time", 3600.0),
    "m": ("length", 1.0), "cm": ("length", 1e-2), "mm": ("length", 1e-3),
    "um": ("length", 1e-6), "µm": ("length", 1e-6), "μm": ("length", 1e-6),
    "N": ("force", 1.0), "kN": ("force", 1e3), "mN": ("force", 1e-3),
    "gf": ("force", 1e-3 * G0), "kgf": ("force", G0),
    "g": ("mass", 1e-3), "kg": ("mass", 1.0),
    "%": ("ratio", 1e-2), "-": ("ratio", 1.0), "1": ("ratio", 1.0),
    "Hz": ("frequency", 1.0),
}

#: peachcal quantity -> the kind of unit it takes in brackets
QUANTITY_KINDS = {
    "time": "time", "displacement": "length", "strain": "ratio", "force": "force",
    "normal_force": "force", "shear_force": "force", "normal_mass": "mass",
    "hanging_mass": "mass", "frequency": "frequency", "trial": "ratio",
}

#: instruments' words for a peachcal quantity
SYNONYMS = {"distance": "displacement"}

_BRACKETED = re.compile(r"^(?P<name>.*?\S)\s*(?:\[\s*(?P<square>[^\[\]]*?)\s*\]|"
                        r"\(\s*(?P<round>[^()]*?)\s*\))$")


class InstrumentHeader(NamedTuple):
    """A header a known instrument exports and what peachcal reads it as."""

    instrument: str
    header: str
    #: the peachcal quantity, or None: not read without a column map
    quantity: str | None
    #: the factor to SI of its unit
    factor: float | None
    note: str


_TA = "texture analyser (Stable Micro Systems Exponent)"
_RHEO = "rheometer (Anton Paar RheoCompass, TA Instruments TRIOS)"
_SHEAR = ("a rheometer's shear quantity: peachcal's creep and friction tests are read as "
          "platen displacement (or compressive strain) and force")

#: known headers of lab exports; a test walks the table
INSTRUMENT_HEADERS = (
    InstrumentHeader(_TA, "Time (sec)", "time", 1.0, "s"),
    InstrumentHeader(_TA, "Force (N)", "force", 1.0, "N"),
    InstrumentHeader(_TA, "Force (g)", "force", 1e-3 * G0, "gram-force, x g0"),
    InstrumentHeader(_TA, "Force (kg)", "force", G0, "kilogram-force, x g0"),
    InstrumentHeader(_TA, "Distance (mm)", "displacement", 1e-3, "probe travel, mm"),
    InstrumentHeader(_TA, "Strain (%)", "strain", 1e-2, "compressive strain, %"),
    InstrumentHeader(_RHEO, "Time [s]", "time", 1.0, "s"),
    InstrumentHeader(_RHEO, "Time (s)", "time", 1.0, "s"),
    InstrumentHeader(_RHEO, "Strain [%]", "strain", 1e-2,
                     "read as compressive strain: in a shear test it is the shear strain"),
    InstrumentHeader(_RHEO, "Normal Force [N]", "normal_force", 1.0, "N"),
    InstrumentHeader(_RHEO, "Shear Strain [%]", None, None, _SHEAR),
    InstrumentHeader(_RHEO, "Shear Stress [Pa]", None, None, _SHEAR),
    InstrumentHeader(_RHEO, "Creep Compliance [1/Pa]", None, None, _SHEAR),
)

_REFUSED = {" ".join(h.header.lower().split()): h for h in INSTRUMENT_HEADERS
            if h.quantity is None}


def bracketed(name):
    """(words, unit) of a header ``Name [unit]`` or ``Name (unit)``, else None."""
    match = _BRACKETED.match(name.strip())
    if not match:
        return None
    unit = match["square"] if match["square"] is not None else match["round"]
    return match["name"], unit


def _quantity_of(words):
    quantity = "_".join(words.lower().replace("-", " ").split())
    return SYNONYMS.get(quantity, quantity)


def bracket_factor(quantity, unit, *, name, file=None, row=None):
    """The factor to SI of ``unit`` (written in brackets) for ``quantity``."""
    kind = QUANTITY_KINDS.get(quantity)
    if unit not in BRACKET_UNITS:
        raise InputError(f"unknown unit {unit!r} in {name!r} (known in brackets: "
                         f"{', '.join(BRACKET_UNITS)})", file=file, row=row, key=name)
    unit_kind, factor = BRACKET_UNITS[unit]
    if kind == "force" and unit_kind == "mass":  # gram-force, kilogram-force
        return factor * G0
    if unit_kind != kind:
        takes = [u for u, (k, _) in BRACKET_UNITS.items()
                 if k == kind or (kind == "force" and k == "mass")]
        raise InputError(f"{name!r}: {unit} is a unit of {unit_kind}, {quantity} takes "
                         f"{', '.join(takes) or 'none'}", file=file, row=row, key=name)
    return factor


def read_bracketed(name, allowed, *, file=None, row=None):
    """(quantity, factor to SI) of an instrument header ``Name [unit]`` whose name is a
    quantity in ``allowed``; None when ``name`` has no unit in brackets.

    Raises
    ------
    InputError
        The unit is unknown or of another kind than the quantity's, the header is one
        of :data:`INSTRUMENT_HEADERS` that peachcal does not read, or its quantity is
        not in ``allowed``.
    """
    parts = bracketed(name)
    if parts is None:
        return None
    refused = _REFUSED.get(" ".join(name.lower().split()))
    if refused is not None:
        raise InputError(f"{name!r} is {refused.note}; map the columns peachcal reads with "
                         "`columns` (e.g. time_s=Time)", file=file, row=row, key=name)
    quantity = _quantity_of(parts[0])
    if quantity not in allowed:
        raise InputError(f"unknown column {name!r}: expected {', '.join(sorted(allowed))} "
                         "(with a unit suffix or a unit in brackets), or map it with "
                         "`columns`", file=file, row=row, key=name)
    return quantity, bracket_factor(quantity, parts[1], name=name, file=file, row=row)


def parse_column_map(spec):
    """``"time_s=Time,strain=Strain"`` -> ``{"time_s": "Time", "strain": "Strain"}``.

    Parameters
    ----------
    spec : str or dict or None
        Comma-separated ``PEACHCAL_NAME=HEADER`` items: a peachcal column name (with
        its unit suffix, ``time_s``; or a bare quantity, ``time``, whose unit the
        header's brackets give) and the file's header name, as it is written (spaces
        inside kept; a header holding a comma or ``=`` cannot be mapped). A dict is
        checked and returned; None or an empty string is no map.

    Returns
    -------
    dict
        {peachcal name: header name}, in the order given.

    Raises
    ------
    InputError
        An item is not ``NAME=HEADER``, a peachcal name has an unknown unit suffix, or
        a name or header is mapped twice; names the argument ``columns``.
    """
    if spec is None or spec == "":
        return {}
    items = list(spec.items()) if isinstance(spec, dict) else None
    if items is None:
        items = []
        for item in str(spec).split(","):
            name, sep, header = item.partition("=")
            if not sep or not name.strip() or not header.strip():
                raise InputError(f"`columns` {spec!r}: {item.strip()!r} is not "
                                 "PEACHCAL_NAME=HEADER (e.g. time_s=Time,strain=Strain)",
                                 argument="columns")
            items.append((name.strip(), header.strip()))
    mapping, seen = {}, {}
    for name, header in items:
        if not isinstance(name, str) or not isinstance(header, str):
            raise InputError(f"`columns`: {name!r}={header!r} is not a pair of names",
                             argument="columns")
        if name in mapping:
            raise InputError(f"`columns` maps {name!r} twice", argument="columns")
        if header in seen:
            raise InputError(f"`columns` maps {header!r} twice (to {seen[header]!r} and "
                             f"{name!r})", argument="columns")
        if name not in QUANTITY_KINDS and name not in DIMENSIONLESS:
            try:
                split_unit(name)
            except InputError as exc:
                raise InputError(f"`columns` {name}={header}: {exc.reason}",
                                 argument="columns") from None
        mapping[name], seen[header] = header, name
    return mapping
