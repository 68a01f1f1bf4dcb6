"""Readers: one lab CSV file (with ``# key: value`` metadata) -> one record in SI.

A file's fields are separated by commas, semicolons or tabs (told from its header and
first row), its numbers may have decimal commas in a semicolon or tab separated file,
and an instrument's header with its unit in brackets, or any header through the column
map, reads as a peachcal column (lab.columns).

The file formats are in docs/formats.md. Every problem is an :class:`InputError` that
names the file, the line (1-based, as an editor shows it) and the column or key.
"""

import csv
import hashlib
import re
import warnings
from pathlib import Path

import numpy as np
import pandas as pd

from peachcal.errors import InputError, PeachcalWarning
from peachcal.lab.columns import (
    BRACKET_UNITS,
    bracket_factor,
    bracketed,
    parse_column_map,
    read_bracketed,
)
from peachcal.lab.records import CreepTest, FrictionTest
from peachcal.units import DIMENSIONLESS, G0, split_unit

__all__ = ["SEPARATORS", "read_creep_csv", "read_friction_csv", "read_table", "read_text"]

_META = re.compile(r"^#\s*([A-Za-z_][A-Za-z0-9_]*)\s*:\s*(.*?)\s*$")

CREEP_QUANTITIES = {"time", "displacement", "strain", "force"}
FRICTION_QUANTITIES = {"normal_force", "shear_force", "normal_mass", "hanging_mass", "trial"}


class Table:
    """A parsed CSV: SI columns by quantity, metadata, and line numbers for errors."""

    def __init__(self, path, sha256, columns, metadata, first_data_line, raw_names,
                 separator=",", decimal_comma=False, left_out=()):
        self.path, self.sha256 = path, sha256
        self.columns, self.metadata = columns, metadata
        self.first_data_line, self.raw_names = first_data_line, raw_names
        #: the field separator the file uses, and whether its numbers have decimal commas
        self.separator, self.decimal_comma = separator, decimal_comma
        #: the header names a column map left out (they read as no peachcal quantity)
        self.left_out = tuple(left_out)

    def line_of(self, index):
        return self.first_data_line + int(index)

    def __len__(self):
        return len(next(iter(self.columns.values())))


def read_text(path):
    """(path, sha256, text) of a UTF-8 file; InputError when it is not one."""
    path = Path(path)
    if "\0" in str(path):
        raise InputError("a file name cannot hold a NUL character", file=repr(str(path)))
    if path.is_dir():
        raise InputError("is a directory, expected a CSV file", file=path)
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise InputError("no such file", file=path) from None
    except OSError as exc:
        raise InputError(f"cannot read: {exc.strerror}", file=path) from None
    if b"\x00" in data:
        raise InputError("binary file (NUL bytes), expected a UTF-8 CSV file", file=path)
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise InputError(
            f"not UTF-8 text (byte {exc.start}), expected a UTF-8 CSV file", file=path
        ) from None
    return path, hashlib.sha256(data).hexdigest(), text


#: the separators a lab file may use, by the name a message gives them; tried in this
#: order (a tab or a semicolon in a header is a separator, a comma may be part of a name)
SEPARATORS = {"\t": "tabs", ";": "semicolons", ",": "commas"}

_DECIMAL_COMMA = re.compile(r"[+-]?(?:\d+,\d*|,\d+)(?:[eE][+-]?\d+)?")


def _fields(line, separator):
    try:
        return next(csv.reader([line], delimiter=separator, skipinitialspace=True), [])
    except csv.Error:  # a field over csv's size limit: one field, refused by its caller
        return [line]


def _rows(text, lines, separator, path, first_line):
    """The fields of each of ``lines``; line by line where a quote could run a field
    over lines (so that the line numbers hold)."""
    if '"' in text:
        return [_fields(line, separator) for line in lines]
    reader = csv.reader(lines, delimiter=separator, skipinitialspace=True)
    try:
        return list(reader)
    except csv.Error as exc:
        raise InputError(f"cannot split the line: {exc}", file=path,
                         row=first_line + reader.line_num - 1) from None


def _separator(header, first_row):
    """The separator of a file from its header line and first data row.

    A header that splits by one of :data:`SEPARATORS` only is split by it. When it
    splits by several (a comma inside a name of a semicolon file), the first of tab,
    semicolon, comma that splits the first data row into as many fields wins, else the
    first of them. A header of one column is read as comma separated.
    """
    present = [s for s in SEPARATORS if len(_fields(header, s)) > 1]
    if not present:
        return ","
    if first_row is not None:
        n = {s: len(_fields(header, s)) for s in present}
        for s in present:
            if len(_fields(first_row, s)) == n[s]:
                return s
    return present[0]


def _field_count_reason(line, separator, n, saw, decimal_comma):
    """Why a data line does not split into the header's ``n`` fields, naming the
    separators: the header's, and the one the line uses where that is clear."""
    others = [s for s in SEPARATORS if s != separator and s in line]
    for other in others:
        if len(_fields(line, other)) == n:
            reason = (f"header split by {SEPARATORS[separator]} ({n} fields), this line by "
                      f"{SEPARATORS[other]}: use one separator in the whole file")
            if other == "," and decimal_comma:
                reason += " (or, with decimal commas, a field is missing)"
            return reason
    reason = f"expected {n} fields, saw {saw} (split by {SEPARATORS[separator]})"
    if others and not (others == [","] and decimal_comma):
        reason += f"; the line also holds {' and '.join(SEPARATORS[s] for s in others)}"
    elif separator == "," and saw == 2 * n:
        reason += ("; decimal commas? then separate the fields by semicolons or tabs "
                   "(docs/formats.md)")
    return reason


def _first_cell(rows, char):
    """(row index, cell) of the first cell of ``rows`` that holds ``char``."""
    return next(((i, cell) for i, row in enumerate(rows) for cell in row if char in cell),
                (None, None))


def _parse_metadata_value(key, value, path, line, decimal_comma=False):
    """Suffixed keys are numbers in SI; the others stay text (provenance)."""
    try:
        _, factor = split_unit(key)
    except InputError:
        return value
    text = value.replace(",", ".") if decimal_comma and _DECIMAL_COMMA.fullmatch(value) \
        else value
    try:
        number = float(text)
    except ValueError:
        raise InputError(f"metadata value {value!r} is not a number", file=path, row=line,
                         key=key) from None
    if not np.isfinite(number):
        raise InputError(f"metadata value {value!r} is not finite", file=path, row=line,
                         key=key)
    return number * factor


def _normal(name):
    return " ".join(name.split()).casefold()


def _mapped_column(peachcal_name, name, allowed, path, row):
    """(quantity, factor) of the file's column ``name`` that the column map reads as
    ``peachcal_name`` (a suffixed name, or a bare quantity whose unit the header's
    brackets give)."""
    parts = bracketed(name)
    if peachcal_name in allowed:
        if parts is not None:
            return peachcal_name, bracket_factor(peachcal_name, parts[1], name=name,
                                                 file=path, row=row)
        if peachcal_name in DIMENSIONLESS:
            return peachcal_name, 1.0
        raise InputError(f"`columns` maps {peachcal_name} to {name!r}, whose header gives "
                         f"no unit: write {peachcal_name}_<unit>={name} (e.g. "
                         f"{_example(peachcal_name)}={name})", file=path, row=row, key=name)
    try:
        quantity, factor = split_unit(peachcal_name, quantities=allowed)
    except InputError as exc:
        raise InputError(f"`columns` {peachcal_name}={name}: {exc.reason}", file=path, row=row,
                         key=name) from None
    if quantity not in allowed:
        raise InputError(f"`columns` names {peachcal_name!r}: expected "
                         f"{', '.join(sorted(allowed))} with a unit suffix", file=path,
                         row=row, key=name)
    if parts is not None and parts[1] in BRACKET_UNITS:
        try:
            said = bracket_factor(quantity, parts[1], name=name)
        except InputError:
            said = None
        if said is not None and not np.isclose(said, factor, rtol=1e-12, atol=0.0):
            raise InputError(f"`columns` reads {name!r} as {peachcal_name}, but its header "
                             f"says {parts[1]}: write {quantity}={name} to take the "
                             "header's unit", file=path, row=row, key=name)
    return quantity, factor


def _example(quantity):
    """A suffixed name of ``quantity`` for a message."""
    unit = {"time": "s", "force": "N", "mass": "kg"}.get(quantity.rsplit("_", 1)[-1], "mm")
    return f"{quantity}_{unit}"


def _column(name, allowed, path, row):
    """(quantity, factor) of a header name: a suffixed name (units.py) or an instrument
    header with its unit in brackets (lab.columns)."""
    try:
        quantity, factor = split_unit(name, file=path, quantities=allowed)
    except InputError as exc:
        read = read_bracketed(name, allowed, file=path, row=row)
        if read is None:
            raise InputError(f"{exc.reason}; or a unit in brackets ('Time [s]'), or map the "
                             "column with `columns` (e.g. time_s=Time)", file=path,
                             key=name) from None
        return read
    if quantity not in allowed:
        raise InputError(
            f"unknown column {name!r}: expected {', '.join(sorted(allowed))} "
            "with a unit suffix",
            file=path, row=row, key=name,
        )
    return quantity, factor


def read_table(path, allowed, columns=None):
    """Parse ``path`` into a :class:`Table` whose columns are quantities in ``allowed``.

    Parameters
    ----------
    path : path
        A CSV file (docs/formats.md): fields separated by commas, semicolons or tabs
        (one of them throughout, told from the header and the first row), numbers with
        decimal points, or decimal commas in a semicolon or tab separated file.
    allowed : set of str
        The quantities the caller reads (``time``, ``displacement``, ...).
    columns : dict or str, optional
        The column map, ``{peachcal name: header}`` or ``"time_s=Time,strain=Strain"``
        (lab.columns.parse_column_map): each header named is read as that peachcal
        column (its unit from the peachcal name, or from the header's brackets for a
        bare quantity); the file's other columns are read when they read by themselves
        and left out when they do not. Without a map every column must read by itself:
        a peachcal column of ``allowed`` or an instrument header with its unit in
        brackets.

    Returns
    -------
    Table
        SI columns by quantity, metadata, line numbers, the header name of each
        quantity (``raw_names``), ``separator`` and ``decimal_comma``.

    Raises
    ------
    InputError
        The file cannot be read, its lines split differently from its header (the
        message names both separators), it mixes decimal commas and points, a column
        is unknown or without a known unit, a value is not a finite number, or the map
        is malformed or names a header the file lacks.
    """
    path, sha, text = read_text(path)
    mapping = parse_column_map(columns)
    lines = text.splitlines()
    metadata, header_index, deferred = {}, None, []
    for i, line in enumerate(lines):
        stripped = line.strip()
        if not stripped:
            continue
        if stripped.startswith("#"):
            match = _META.match(stripped)
            if match:
                key, value = match.groups()
                try:
                    metadata[key] = _parse_metadata_value(key, value, path, i + 1)
                except InputError:
                    if not _DECIMAL_COMMA.fullmatch(value):
                        raise
                    deferred.append((key, value, i + 1))  # a decimal comma, perhaps
            continue
        header_index = i
        break
    if header_index is None:
        raise InputError("empty file: no header row", file=path)
    while lines and not lines[-1].strip():
        lines.pop()
    data_lines = lines[header_index + 1:]
    separator = _separator(lines[header_index], data_lines[0] if data_lines else None)
    header = [name.strip() for name in _fields(lines[header_index], separator)]
    rows = _rows(text, data_lines, separator, path, header_index + 2)
    if len(header) > 1 and header[-1] == "" and rows and all(
            len(row) == len(header) and not row[-1].strip() for row in rows):
        # a separator at the end of every line (instruments write one): no column
        header, rows = header[:-1], [row[:-1] for row in rows]
    if (len(header) == 1 and len(header[0].split()) > 1 and rows
            and len(data_lines[0].split()) == len(header[0].split())):
        raise InputError(f"the header {header[0]!r} is one field: separate the fields by "
                         "commas, semicolons or tabs (spaces do not separate them)",
                         file=path, row=header_index + 1)
    # decimal commas: a comma inside a field of a semicolon or tab separated line
    decimal_comma = separator != "," and any(
        "," in line for line, row in zip(data_lines, rows, strict=True)
        if len(row) == len(header))
    for i, row in enumerate(rows):
        if len(row) != len(header):
            raise InputError(_field_count_reason(data_lines[i], separator, len(header),
                                                 len(row), decimal_comma),
                             file=path, row=header_index + 2 + i)
    first_data_line = header_index + 2
    if decimal_comma:
        point, point_cell = _first_cell(rows, ".")
        if point is not None:
            comma, comma_cell = _first_cell(rows, ",")
            raise InputError(f"decimal commas ({comma_cell.strip()!r}, line "
                             f"{first_data_line + comma}) and decimal points "
                             f"({point_cell.strip()!r}, line {first_data_line + point}) in "
                             f"one file split by {SEPARATORS[separator]}: write every "
                             "number one way", file=path,
                             row=first_data_line + max(comma, point))
    for key, value, line in deferred:
        metadata[key] = _parse_metadata_value(key, value, path, line,
                                              decimal_comma=separator != ",")
    if not rows:
        raise InputError("no data rows after the header", file=path, row=header_index + 1)
    frame = pd.DataFrame(rows, columns=range(len(header)), dtype=str)

    by_header = {}
    for peachcal_name, wanted in mapping.items():
        # the header as written, else the one header whose words before its unit in
        # brackets are those (time_s=Time reads 'Time (sec)')
        found = [name for name in header if _normal(name) == _normal(wanted)] or [
            name for name in header
            if (parts := bracketed(name)) and _normal(parts[0]) == _normal(wanted)]
        if len(found) > 1:
            raise InputError(f"`columns` maps {peachcal_name} to {wanted!r}, which names "
                             f"{len(found)} columns of this file: "
                             f"{', '.join(repr(n) for n in found)}", file=path,
                             row=header_index + 1, argument="columns")
        if not found:
            raise InputError(f"`columns` maps {peachcal_name} to {wanted!r}, which is not a "
                             f"column of this file (its header: "
                             f"{', '.join(repr(n) for n in header)})", file=path,
                             row=header_index + 1, argument="columns")
        by_header[found[0]] = peachcal_name

    columns, raw_names, left_out = {}, {}, []
    for position, name in enumerate(header):
        if not name:
            raise InputError("empty column name in the header", file=path, row=header_index + 1)
        if name in by_header:
            quantity, factor = _mapped_column(by_header[name], name, allowed, path,
                                              header_index + 1)
        elif mapping:
            try:
                quantity, factor = _column(name, allowed, path, header_index + 1)
            except InputError:
                left_out.append(name)  # with a map, a column that does not read by itself
                continue
        else:
            quantity, factor = _column(name, allowed, path, header_index + 1)
        if quantity in columns:
            raise InputError(f"{quantity} given twice ({raw_names[quantity]!r} and {name!r})",
                             file=path, row=header_index + 1, key=name)
        raw = frame[position].str.strip()
        numbers = raw.str.replace(",", ".", regex=False) if decimal_comma else raw
        values = pd.to_numeric(numbers, errors="coerce").to_numpy(dtype=float)
        bad = np.flatnonzero(~np.isfinite(values))
        if bad.size:
            i = bad[0]
            shown = raw.iloc[i]
            reason = "empty value" if shown == "" else f"{shown!r} is not a finite number"
            raise InputError(reason, file=path, row=first_data_line + i, key=name)
        columns[quantity] = values * factor
        raw_names[quantity] = name
    return Table(path, sha, columns, metadata, first_data_line, raw_names,
                 separator=separator, decimal_comma=decimal_comma, left_out=left_out)


def _require(table, quantity):
    if quantity not in table.columns:
        left_out = (f"; the column map left out {', '.join(repr(n) for n in table.left_out)}"
                    if table.left_out else "")
        raise InputError(f"missing column {quantity!r} (with a unit suffix, e.g. "
                         f"{_example(quantity)}){left_out}", file=table.path, key=quantity)
    return table.columns[quantity]


def _first_row(table, mask):
    return table.line_of(np.flatnonzero(mask)[0])


def _positive_metadata(table, key):
    value = table.metadata.get(key)
    if value is not None and (not isinstance(value, float) or value <= 0):
        raise InputError(f"{key} must be a positive number, got {value!r}", file=table.path,
                         key=key)
    return value


def _average_repeated_times(table, t, x, force):
    """Rows that repeat the time stamp of the row before are averaged into one sample
    (a :class:`PeachcalWarning` names the first such line); a time that goes back is an
    InputError."""
    step = np.diff(t)
    back = np.flatnonzero(step < 0)
    if back.size:
        i = back[0] + 1
        raise InputError(f"time must increase strictly: {t[i]:g} s after {t[i - 1]:g} s "
                         "(sort the rows by time)", file=table.path, row=table.line_of(i),
                         key=table.raw_names["time"])
    repeated = np.flatnonzero(step == 0)
    if not repeated.size:
        return t, x, force
    first = np.r_[True, step > 0]
    group = np.cumsum(first) - 1
    counts = np.bincount(group)
    i = repeated[0] + 1
    warnings.warn(f"{table.path}:{table.line_of(i)} [{table.raw_names['time']}]: "
                  f"{repeated.size} row(s) repeat the time stamp of the row before (first: "
                  f"t = {t[i]:g} s); the rows of each time stamp are averaged into one "
                  "sample", PeachcalWarning, stacklevel=3)
    return (t[first], np.bincount(group, weights=x) / counts,
            np.bincount(group, weights=force) / counts)


def read_creep_csv(path, columns=None):
    """Read a creep test (docs/formats.md) into a :class:`CreepTest` in SI.

    Protocol rules (docs/formats.md, "Protocols"): rows with zero force before the
    first loaded row of a force column are the baseline, those after the last loaded
    row the recovery; a sample at t = 0 of a declared step (``# force_N:``) may lie
    before or after the jump, and the fit takes it on the side it lies nearer; rows
    that repeat a time stamp are averaged into one sample (with a PeachcalWarning); a
    time that goes back is an error.

    Parameters
    ----------
    path : path
        The CSV file: ``time_s`` and ``displacement_mm`` / ``displacement_m`` or
        ``strain`` [1] (with ``# specimen_height_m:``), the load as ``# force_N:`` (a step
        at t = 0) or a ``force_N`` column; any unit suffix of units.py, converted to SI.
        Commas, semicolons or tabs separate the fields; decimal commas are read in a
        semicolon or tab separated file; an instrument header with its unit in brackets
        (``Time (sec)``, ``Distance (mm)``, ``Force (g)``) reads as that quantity.
    columns : dict or str, optional
        The column map, ``{peachcal name: header}`` or ``"time_s=Time,strain=Strain"``
        (:func:`read_table`).

    Returns
    -------
    CreepTest
        Time t [s], displacement x [m] (positive in compression), force [N] per
        sample, ``step_load``, the file's sha256 and metadata (suffixed keys in SI), the
        specimen's height [m] and diameter [m] when given.

    Raises
    ------
    InputError
        The file cannot be read as UTF-8 CSV, a column or metadata value is missing,
        unknown or not a finite number, displacement and strain (or ``# force_N:`` and
        a force column) are both given, a force is negative, time goes back, or a step
        load has negative times; names the file, line and column or key.
    """
    table = read_table(path, CREEP_QUANTITIES, columns)
    t = _require(table, "time")
    height = _positive_metadata(table, "specimen_height_m")
    diameter = _positive_metadata(table, "specimen_diameter_m")
    if "displacement" in table.columns and "strain" in table.columns:
        raise InputError("give displacement or strain, not both", file=table.path, key="strain")
    if "strain" in table.columns:
        if height is None:
            raise InputError("strain needs '# specimen_height_m: ...' to become a displacement",
                             file=table.path, key="strain")
        x = table.columns["strain"] * height
    elif "displacement" in table.columns:
        x = table.columns["displacement"]
    else:
        raise InputError("missing column: displacement_mm, displacement_m or strain",
                         file=table.path, key="displacement")

    header_force = table.metadata.get("force_N")
    if "force" in table.columns:
        if header_force is not None:
            raise InputError("both '# force_N:' and a force_N column: keep one",
                             file=table.path, key="force_N")
        force = table.columns["force"]
        if np.any(force < 0):
            raise InputError(f"negative force {force[force < 0][0]:g} N", file=table.path,
                             row=_first_row(table, force < 0), key=table.raw_names["force"])
        step = False
    else:
        if header_force is None:
            raise InputError("no load: add '# force_N: <value>' (a step at t = 0) or a "
                             "force_N column", file=table.path, key="force_N")
        if not isinstance(header_force, float) or header_force <= 0:
            raise InputError(f"force_N must be positive, got {header_force!r}",
                             file=table.path, key="force_N")
        if np.any(t < 0):
            raise InputError("a step load is applied at t = 0: negative times need a force_N "
                             "column", file=table.path, row=_first_row(table, t < 0),
                             key=table.raw_names["time"])
        force = np.full_like(t, header_force)
        step = True
    t, x, force = _average_repeated_times(table, t, x, force)
    return CreepTest(t=t, x=x, force=force, step_load=step, source=table.path,
                     sha256=table.sha256, metadata=table.metadata, specimen_height=height,
                     specimen_diameter=diameter)


def read_friction_csv(path, columns=None):
    """Read a shear-box test (docs/formats.md) into a :class:`FrictionTest` in SI.

    Raw masses (the paper's method): N = normal_mass * g, F = hanging_mass * g;
    ``# container_mass_kg:`` adds the container to every hanging mass. ``# tare_N:``
    is subtracted from F in both forms.

    Parameters
    ----------
    path : path
        The CSV file, one row per trial: ``normal_force_N`` and ``shear_force_N``, or
        ``normal_mass_kg`` and ``hanging_mass_kg`` (any unit suffix of units.py); an
        optional ``trial`` column. Metadata: ``# g_m_s2:`` (gravity [m/s^2], default
        units.G0), ``# tare_N:`` [N] and ``# container_mass_kg:`` [kg]. Separators,
        decimal commas and instrument headers as :func:`read_creep_csv` reads them.
    columns : dict or str, optional
        The column map (:func:`read_table`), e.g. ``"normal_force_N=Normal,shear_force_N=Pull"``.

    Returns
    -------
    FrictionTest
        Normal force N [N] and shear force F [N] (net of the tare) per trial, whether
        they came from masses, the tare [N], g [m/s^2], the file's sha256 and metadata.

    Raises
    ------
    InputError
        The file cannot be read, force and mass columns are mixed or one is missing, a
        value is not a finite number, a normal load is not positive, a shear force is
        negative after the tare, ``tare_N`` is negative, or there are fewer than 2
        trials.
    """
    table = read_table(path, FRICTION_QUANTITIES, columns)
    cols, meta = table.columns, table.metadata
    g = _positive_metadata(table, "g_m_s2") or G0
    tare = meta.get("tare_N", 0.0)
    if not isinstance(tare, float) or tare < 0:
        raise InputError(f"tare_N must be >= 0, got {tare!r}", file=table.path, key="tare_N")
    forces = {"normal_force", "shear_force"} & cols.keys()
    masses = {"normal_mass", "hanging_mass"} & cols.keys()
    if forces and masses:
        raise InputError("mixes force and mass columns: use normal_force_N and shear_force_N, "
                         "or normal_mass_kg and hanging_mass_kg", file=table.path)
    if masses:
        container = meta.get("container_mass_kg", 0.0)
        normal = _require(table, "normal_mass") * g
        shear = (_require(table, "hanging_mass") + container) * g - tare
        names = table.raw_names["normal_mass"], table.raw_names["hanging_mass"]
    else:
        normal, shear = _require(table, "normal_force"), _require(table, "shear_force")
        shear = shear - tare
        names = table.raw_names["normal_force"], table.raw_names["shear_force"]
    if np.any(normal <= 0):
        raise InputError("normal load must be positive", file=table.path,
                         row=_first_row(table, normal <= 0), key=names[0])
    if np.any(shear < 0):
        raise InputError("shear force below zero after the tare is subtracted",
                         file=table.path, row=_first_row(table, shear < 0), key=names[1])
    return FrictionTest(normal=normal, shear=shear, source=table.path, sha256=table.sha256,
                        from_masses=bool(masses), tare=tare, g=g, metadata=meta)
