"""Relaxation tests as records: the :class:`RelaxationTest` (SI arrays, metadata,
checksum) and its reader :func:`read_relaxation_csv` on lab/load.read_table (the file
format in docs/formats.md).
"""

import inspect
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from peachcal.errors import InputError
from peachcal.lab.load import read_table

__all__ = ["MIN_ROWS", "QUANTITIES", "RelaxationTest", "read_relaxation_csv"]

QUANTITIES = {"time", "force", "displacement"}
#: fewest rows a relaxation fit takes
MIN_ROWS = 12


@dataclass(frozen=True, slots=True, eq=False)
class RelaxationTest:
    """One relaxation test.

    t : time [s], strictly increasing; a held deformation is applied at t = 0
    force : force on the specimen [N], positive in compression
    displacement : the displacement at each sample [m] (constant d0 when ``held``)
    held : True for a deformation declared as held from t = 0 (``# displacement_mm:``),
        False for a per-row displacement history (a ramp and hold)
    """

    t: np.ndarray
    force: np.ndarray
    displacement: np.ndarray
    held: bool
    source: Path
    sha256: str
    metadata: dict = field(default_factory=dict)
    specimen_height: float | None = None
    specimen_diameter: float | None = None

    def __post_init__(self):
        n = len(self.t)
        if not (len(self.force) == len(self.displacement) == n):
            raise InputError("time, force and displacement differ in length", file=self.source)
        if np.any(np.diff(self.t) <= 0):
            raise InputError("time must increase strictly", file=self.source, key="time")
        if not np.max(self.displacement) > 0:
            raise InputError("no row holds a positive displacement", file=self.source,
                             key="displacement")

    @property
    def sample_id(self):
        return str(self.metadata.get("sample_id", Path(self.source).stem))

    @property
    def d0(self):
        """The held displacement [m] (the largest, for a ramp and hold)."""
        return float(np.max(self.displacement))

    @property
    def hold_start(self):
        """Time the hold begins [s]: 0 for a held test, else the first sample at d0."""
        if self.held:
            return 0.0
        return float(self.t[np.flatnonzero(self.displacement >= 0.999 * self.d0)[0]])

    @property
    def hold_duration(self):
        """Time from the start of the hold to the last sample [s]."""
        return float(self.t[-1] - self.hold_start)

    @property
    def baseline(self):
        """Mask of the samples before any displacement (only a displacement history
        has them)."""
        if self.held:
            return np.zeros(len(self.t), bool)
        return np.cumsum(self.displacement > 0) == 0


def read_relaxation_csv(path, columns=None):
    """Read a relaxation test (docs/formats.md) into a :class:`RelaxationTest` in SI.

    Parameters
    ----------
    path : path
        The CSV file: ``time_s`` and ``force_N`` columns, the held deformation as
        ``# displacement_mm:`` (or ``# displacement_m:``; held from t = 0) or a
        ``displacement_mm`` column (a ramp and hold); any unit suffix of units.py.
    columns : dict, optional
        Column map for instrument headers, passed to the table reader where it has one.

    Returns
    -------
    RelaxationTest
        Time [s], force [N], displacement [m] per sample, ``held``, the file's sha256
        and metadata (suffixed keys in SI), the specimen's height and diameter [m].

    Raises
    ------
    InputError
        The file cannot be read, a column is missing, unknown or not a finite number,
        the displacement is given both ways or not at all, the held displacement is
        not positive, a displacement is negative, the force is not positive (median),
        time goes back or repeats, a held test has negative times, or there are fewer
        than 12 rows.
    """
    if columns is not None and "columns" in inspect.signature(read_table).parameters:
        table = read_table(path, QUANTITIES, columns=columns)
    else:
        table = read_table(path, QUANTITIES)
    for quantity, example in (("time", "time_s"), ("force", "force_N")):
        if quantity not in table.columns:
            raise InputError(f"missing column {quantity!r} (with a unit suffix, e.g. "
                             f"{example})", file=table.path, key=quantity)
    t, force = table.columns["time"], table.columns["force"]
    declared = [key for key in ("displacement_mm", "displacement_m", "displacement_um")
                if key in table.metadata]
    if "displacement" in table.columns:
        if declared:
            raise InputError(f"both '# {declared[0]}:' and a displacement column: keep one",
                             file=table.path, key=declared[0])
        d = table.columns["displacement"]
        if np.any(d < 0):
            bad = np.flatnonzero(d < 0)[0]
            raise InputError(f"negative displacement {d[bad]:g} m", file=table.path,
                             row=table.line_of(bad), key=table.raw_names["displacement"])
        held = False
    else:
        if not declared:
            raise InputError("no displacement: add '# displacement_mm: <held value>' or a "
                             "displacement_mm column (a ramp and hold)", file=table.path,
                             key="displacement_mm")
        d0 = table.metadata[declared[0]]
        if not isinstance(d0, float) or not d0 > 0:
            raise InputError(f"{declared[0]} must be a positive number, got {d0!r}",
                             file=table.path, key=declared[0])
        if np.any(t < 0):
            raise InputError("a held deformation is applied at t = 0: negative times need "
                             "a displacement column", file=table.path,
                             row=table.line_of(np.flatnonzero(t < 0)[0]),
                             key=table.raw_names["time"])
        d = np.full_like(t, d0)
        held = True
    if not np.median(force) > 0:
        raise InputError("the force must be positive in compression (its median is "
                         f"{np.median(force):g} N): flip the sign of a tension-positive "
                         "load cell", file=table.path, key=table.raw_names["force"])
    step = np.diff(t)
    if np.any(step <= 0):
        i = int(np.flatnonzero(step <= 0)[0]) + 1
        raise InputError(f"time must increase strictly: {t[i]:g} s after {t[i - 1]:g} s",
                         file=table.path, row=table.line_of(i), key=table.raw_names["time"])
    if len(t) < MIN_ROWS:
        raise InputError(f"{len(t)} rows are too few for a relaxation fit (at least "
                         f"{MIN_ROWS})", file=table.path)
    height, diameter = (table.metadata.get(k) for k in ("specimen_height_m",
                                                         "specimen_diameter_m"))
    return RelaxationTest(t=t, force=force, displacement=d, held=held, source=table.path,
                          sha256=table.sha256, metadata=table.metadata,
                          specimen_height=height if isinstance(height, float) else None,
                          specimen_diameter=diameter if isinstance(diameter, float) else None)
