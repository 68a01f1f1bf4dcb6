"""Measured box deformations (docs/formats.md): per fruit
(``duration_s, pct, layer, position, deformation_mm[, replicate]``) or the paper's
published ranges (``duration_s, pct, exp_min_mm, exp_max_mm[, sim_min_mm,
sim_max_mm]``), with ``# measured_after_s`` (the time from the end of the test to the
measurement; absent or 0: under load). Deformations stay in mm, as the column names
say."""

import csv

import numpy as np
import pandas as pd

from peachcal.errors import InputError
from peachcal.lab.load import read_text

__all__ = ["PER_FRUIT_COLUMNS", "RANGE_COLUMNS", "read_measured", "with_position"]


PER_FRUIT_COLUMNS = ("duration_s", "pct", "layer", "position", "deformation_mm")
RANGE_COLUMNS = ("duration_s", "pct", "exp_min_mm", "exp_max_mm")
OPTIONAL_COLUMNS = ("replicate", "sim_min_mm", "sim_max_mm")
#: metadata read as numbers: the time between the end of the test and the measurement
#: (0 or absent: measured under load, at the end of the test)
NUMERIC_METADATA = ("measured_after_s",)


def read_measured(path):
    """(kind, DataFrame) of a measured box file: kind "per-fruit" or "ranges"; the
    ``# key: value`` metadata in ``frame.attrs["metadata"]`` (``measured_after_s``, the
    time from the end of the test to the measurement, as a number).

    Deformations stay in mm here, as the paper and deformations.csv report them
    (the column names say so)."""
    path, _, text = read_text(path)
    metadata = {}
    for i, line in enumerate(text.splitlines()):
        stripped = line.strip()
        if stripped.startswith("#") and ":" in stripped:
            key, value = (part.strip() for part in stripped[1:].split(":", 1))
            metadata[key] = value
            if key in NUMERIC_METADATA:
                try:
                    number = float(value)
                except ValueError:
                    number = float("nan")
                if not (np.isfinite(number) and number >= 0):
                    raise InputError(f"metadata value {value!r} is not a number >= 0",
                                     file=path, row=i + 1, key=key)
                metadata[key] = number
    lines = [(i + 1, line) for i, line in enumerate(text.splitlines())
             if line.strip() and not line.lstrip().startswith("#")]
    if not lines:
        raise InputError("empty file: no header row", file=path)
    rows = list(csv.reader([line for _, line in lines], skipinitialspace=True))
    header = [h.strip() for h in rows[0]]
    kind = "ranges" if "exp_min_mm" in header else "per-fruit"
    needed = RANGE_COLUMNS if kind == "ranges" else PER_FRUIT_COLUMNS
    for name in header:
        if name not in needed + OPTIONAL_COLUMNS:
            raise InputError(f"unknown column {name!r}: expected {', '.join(needed)}",
                             file=path, row=lines[0][0], key=name)
    for name in needed:
        if name not in header:
            raise InputError(f"missing column {name!r}", file=path, key=name)
    if len(rows) < 2:
        raise InputError("no data rows after the header", file=path, row=lines[0][0])
    records = []
    for (line_no, _), row in zip(lines[1:], rows[1:], strict=True):
        if len(row) != len(header):
            raise InputError(f"expected {len(header)} fields, saw {len(row)}", file=path,
                             row=line_no)
        record = {}
        for name, cell in zip(header, row, strict=True):
            cell = cell.strip()
            if name == "pct":
                value = cell.upper().replace("PTC", "PCT")  # the paper's table says PTC1
                if value not in ("PCT1", "PCT2", "PCT3"):
                    raise InputError(f"{cell!r}: expected PCT1, PCT2 or PCT3", file=path,
                                     row=line_no, key=name)
            else:
                try:
                    value = float(cell)
                except ValueError:
                    value = float("nan")
                if not np.isfinite(value) or (name != "replicate" and value < 0):
                    raise InputError(f"{cell!r} is not a finite number >= 0", file=path,
                                     row=line_no, key=name)
            record[name] = value
        records.append(record)
    frame = pd.DataFrame(records)
    frame.attrs["metadata"] = metadata
    return kind, frame


def with_position(frame):
    """deformations.csv rows with the position in the layer (1-12 row by row, the
    paper's Figure 2) that measured files use."""
    return frame.assign(position=(frame.row - 1) * frame.col.max() + frame.col)
