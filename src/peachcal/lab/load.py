"""Readers: one lab CSV file (with ``# key: value`` metadata) -> one record in SI.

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
from peachcal.lab.records import CreepTest, FrictionTest
from peachcal.units import G0, split_unit

__all__ = ["read_creep_csv", "read_friction_csv", "read_table", "read_text"]

_META = re.compile(r"^#\s*([A-Za-z_][A-Za-z0-9_]*)\s*:\s*(.*?)\s*$")

CREEP_QUANTITIES = {"time", "displacement", "strain", "force"}
FRICTION_QUANTITIES = {"normal_force", "shear_force", "normal_mass", "hanging_mass", "trial"}


class Table:
    """A parsed CSV: SI columns by quantity, metadata, and line numbers for errors."""

    def __init__(self, path, sha256, columns, metadata, first_data_line, raw_names):
        self.path, self.sha256 = path, sha256
        self.columns, self.metadata = columns, metadata
        self.first_data_line, self.raw_names = first_data_line, raw_names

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


def _parse_metadata_value(key, value, path, line):
    """Suffixed keys are numbers in SI; the others stay text (provenance)."""
    try:
        _, factor = split_unit(key)
    except InputError:
        return value
    try:
        number = float(value)
    except ValueError:
        raise InputError(f"metadata value {value!r} is not a number", file=path, row=line,
                         key=key) from None
    if not np.isfinite(number):
        raise InputError(f"metadata value {value!r} is not finite", file=path, row=line,
                         key=key)
    return number * factor


def read_table(path, allowed):
    """Parse ``path`` into a :class:`Table` whose columns are quantities in ``allowed``."""
    path, sha, text = read_text(path)
    lines = text.splitlines()
    metadata, header_index = {}, None
    for i, line in enumerate(lines):
        stripped = line.strip()
        if not stripped:
            continue
        if stripped.startswith("#"):
            match = _META.match(stripped)
            if match:
                key, value = match.groups()
                metadata[key] = _parse_metadata_value(key, value, path, i + 1)
            continue
        header_index = i
        break
    if header_index is None:
        raise InputError("empty file: no header row", file=path)
    while lines and not lines[-1].strip():
        lines.pop()
    rows = list(csv.reader(lines[header_index:], skipinitialspace=True))
    header, rows = [name.strip() for name in rows[0]], rows[1:]
    for i, row in enumerate(rows):
        if len(row) != len(header):
            raise InputError(f"expected {len(header)} fields, saw {len(row)}", file=path,
                             row=header_index + 2 + i)
    first_data_line = header_index + 2
    if not rows:
        raise InputError("no data rows after the header", file=path, row=header_index + 1)
    frame = pd.DataFrame(rows, columns=range(len(header)), dtype=str)

    columns, raw_names = {}, {}
    for position, name in enumerate(header):
        if not name:
            raise InputError("empty column name in the header", file=path, row=header_index + 1)
        quantity, factor = split_unit(name, file=path)
        if quantity not in allowed:
            raise InputError(
                f"unknown column {name!r}: expected {', '.join(sorted(allowed))} "
                "with a unit suffix",
                file=path, row=header_index + 1, key=name,
            )
        if quantity in columns:
            raise InputError(f"{quantity} given twice ({raw_names[quantity]!r} and {name!r})",
                             file=path, row=header_index + 1, key=name)
        raw = frame[position].str.strip()
        values = pd.to_numeric(raw, errors="coerce").to_numpy(dtype=float)
        bad = np.flatnonzero(~np.isfinite(values))
        if bad.size:
            i = bad[0]
            shown = raw.iloc[i]
            reason = "empty value" if shown == "" else f"{shown!r} is not a finite number"
            raise InputError(reason, file=path, row=first_data_line + i, key=name)
        columns[quantity] = values * factor
        raw_names[quantity] = name
    return Table(path, sha, columns, metadata, first_data_line, raw_names)


def _require(table, quantity):
    if quantity not in table.columns:
        raise InputError(f"missing column {quantity!r} (with a unit suffix, e.g. "
                         f"{quantity}_{'s' if quantity == 'time' else 'mm'})",
                         file=table.path, key=quantity)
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


def read_creep_csv(path):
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
    table = read_table(path, CREEP_QUANTITIES)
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


def read_friction_csv(path):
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
        units.G0), ``# tare_N:`` [N] and ``# container_mass_kg:`` [kg].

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
    table = read_table(path, FRICTION_QUANTITIES)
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
