"""Unit suffixes at the I/O boundary and the constants used inside.

Column names and metadata keys carry their unit as a suffix (``time_s``,
``displacement_mm``); :func:`split_unit` maps them once to a quantity name and a
factor to SI. Inside the package everything is SI and names carry no unit.

A name with no suffix at all (``time``) and a name whose suffix is not a known unit
(``time_sec``, ``compliance_1_Pa``) are refused with different messages: the suffix is
what follows a quantity the reader knows (``quantities``), or else the trailing
``_``-separated words that read as units (:data:`UNIT_WORDS`, a number such as the
``1`` of ``1_Pa`` inside it).
"""

from peachcal.errors import InputError

__all__ = ["DIMENSIONLESS", "G0", "SUFFIX_TO_SI", "UNIT_WORDS", "split_unit"]

#: standard gravity [m/s^2]; a file may override it with ``# g_m_s2:``
G0 = 9.80665

#: suffix -> factor to SI; longest suffixes are tried first
SUFFIX_TO_SI = {
    "_s": 1.0,
    "_ms": 1e-3,
    "_min": 60.0,
    "_h": 3600.0,
    "_m": 1.0,
    "_mm": 1e-3,
    "_um": 1e-6,
    "_N": 1.0,
    "_kN": 1e3,
    "_kg": 1.0,
    "_g": 1e-3,
    "_m_s2": 1.0,
    "_kg_m3": 1.0,
    "_Hz": 1.0,
    "_g2_Hz": G0**2,  # acceleration PSD in g^2/Hz -> (m/s^2)^2/Hz
    "_m2_s4_Hz": 1.0,
    "_C": 1.0,  # temperature stays in degrees Celsius: it is provenance, not physics
}

#: dimensionless quantities that need no suffix
DIMENSIONLESS = frozenset({"strain", "trial"})


#: words that read as a unit in a suffix peachcal does not know (``time_sec``,
#: ``stress_kPa``), compared without case and without a trailing exponent (``mm2``):
#: they make the message say "unknown unit suffix" rather than "no unit suffix"
UNIT_WORDS = frozenset(
    {part.lower().rstrip("0123456789") for suffix in SUFFIX_TO_SI
     for part in suffix.split("_") if part}
    | {"sec", "secs", "pa", "kpa", "mpa", "gpa", "mn", "gf", "kgf", "lbf", "lb", "oz", "in",
       "inch", "ft", "cm", "dm", "nm", "mg", "pct", "percent", "deg", "degc", "k", "rad",
       "rpm", "d", "day", "ml", "l"})


def _unit_word(part):
    return part.lower().rstrip("0123456789") in UNIT_WORDS


def _suffix_of(name, quantities):
    """The suffix ``name`` carries after its quantity ('' when none can be told)."""
    for quantity in sorted({*quantities, *DIMENSIONLESS}, key=len, reverse=True):
        if name == quantity or name.startswith(quantity + "_"):
            return name[len(quantity):]
    parts = name.split("_")
    if len(parts) < 2 or not parts[-1] or not _unit_word(parts[-1]):
        return ""
    start = len(parts) - 1
    while start > 1 and (_unit_word(parts[start - 1]) or parts[start - 1][:1].isdigit()):
        start -= 1
    return "_" + "_".join(parts[start:])


def split_unit(name, *, file=None, quantities=()):
    """``"displacement_mm"`` -> ``("displacement", 1e-3)``; raise if no known suffix.

    Parameters
    ----------
    name : str
        A column name or metadata key: a quantity and a unit suffix of
        :data:`SUFFIX_TO_SI`, or a dimensionless quantity (:data:`DIMENSIONLESS`).
    file : path, optional
        Named in the error.
    quantities : iterable of str, optional
        The quantities the caller reads: what follows one of them in ``name`` is its
        suffix (``time_sec`` -> ``_sec``), for the message of an unknown suffix.

    Returns
    -------
    (str, float)
        The quantity and the factor from the unit to SI.

    Raises
    ------
    InputError
        "unknown unit suffix '_X' in 'name'" when ``name`` ends in a suffix that is not
        a known unit, "no unit suffix on 'name'" when it has none.
    """
    if name in DIMENSIONLESS:
        return name, 1.0
    for suffix in sorted(SUFFIX_TO_SI, key=len, reverse=True):
        if name.endswith(suffix) and len(name) > len(suffix):
            return name.removesuffix(suffix), SUFFIX_TO_SI[suffix]
    known = ", ".join(sorted(SUFFIX_TO_SI))
    suffix = _suffix_of(name, quantities)
    if suffix:
        raise InputError(f"unknown unit suffix {suffix!r} in {name!r} (known: {known})",
                         file=file, key=name)
    raise InputError(f"no unit suffix on {name!r}: add one of {known}", file=file, key=name)
