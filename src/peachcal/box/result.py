"""A box run's result in memory, and the one writer of the run folder.

:func:`box.run.simulate` returns a :class:`BoxResult`: the deformation snapshots, the
fruit table, the damage tables, summary.json's document, a random vibration's record
of the table acceleration and, when asked, the bodies at the settled start and at
every snapshot (:class:`BodyFrame`, the VTK series of box.vtk). Ensemble, sensitivity
and close-loop take the result as it is; :func:`write_run` puts it in a run folder
(docs/formats.md), every file through ``files.write_atomic``, ``files.open_atomic`` or
``files.atomic_path`` (a temporary file in the folder, moved into place, with the
umask's permissions). The folder readers here serve what reads a folder a user names:
validate, close-loop's ``before_run``, a run folder given to box.observable.

A consumer in memory reads the tables as the folder holds them (:func:`as_written`: the
floats to the CSV files' 6 significant digits), so that it computes the numbers it
computed when it read the files back.
"""

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from peachcal.box.excitation import ExcitationRecord
from peachcal.box.scene import BoxConfig
from peachcal.errors import InputError
from peachcal.files import dump_json, open_atomic, write_atomic

__all__ = ["FLOAT_FORMAT", "RUN_FILES", "VTK_FOLDER", "BodyFrame", "BoxResult",
           "ExcitationRecord", "as_written", "read_deformations", "read_fruits", "write_run"]

#: the number format of the run folder's CSV files
FLOAT_FORMAT = "%.6g"
#: the data files of a run folder, in the order write_run writes them (the figures of a
#: ``render`` hook and the VTK folder follow)
RUN_FILES = ("excitation.parquet", "excitation_psd.csv", "deformations.csv", "fruits.csv",
             "damage.csv", "contacts.csv", "contact_episodes.parquet", "summary.json")
#: the run folder's sub-folder of the VTK time series (box.vtk)
VTK_FOLDER = "vtk"


@dataclass(frozen=True, slots=True)
class BodyFrame:
    """The box at one time of the vibration, for the VTK series: ``time`` [s] from the
    start of the vibration (0: the settled start); per fruit (fruit_id order)
    ``position`` (n, 3) [m], ``velocity`` (n, 3) [m/s], ``dissipated`` (n,) [J], its share
    of its contacts' dissipation since the vibration started (damage.csv's
    ``dissipated_J`` at that time), ``deformation`` (n,) [mm] at its bottom contact
    (PCT1 on the box bottom, PCT3 on the fruit below), ``deformation_max`` (n,) [mm], the
    largest at its contact points (PCT1-PCT3, as deformations.csv has them); ``walls``
    (walls, 4, 3) [m]: the corners of each wall's quad where the wall is then."""

    time: float
    position: np.ndarray
    velocity: np.ndarray
    dissipated: np.ndarray
    deformation: np.ndarray
    deformation_max: np.ndarray
    walls: np.ndarray

    def to_dict(self):
        """The frame as plain data (a checkpoint's metadata carries it as JSON)."""
        return {name: (getattr(self, name) if name == "time" else getattr(self, name).tolist())
                for name in self.__dataclass_fields__}

    @classmethod
    def from_dict(cls, doc):
        """The frame of :meth:`to_dict`'s data."""
        return cls(time=float(doc["time"]), **{name: np.asarray(doc[name], float)
                                               for name in cls.__dataclass_fields__
                                               if name != "time"})


@dataclass(frozen=True, slots=True)
class BoxResult:
    """What a box run gives (docs/formats.md names the columns and keys):
    ``deformations``, deformations.csv's rows (one per fruit contact and snapshot, mm);
    ``fruits``, fruits.csv (the fruit table, SI units in the names); ``damage``,
    ``contacts`` and ``episodes``, damage.csv, contacts.csv and contact_episodes.parquet;
    ``summary``, summary.json's document; ``config``, the scene as run (the figures and
    the VTK series read it); ``excitation``, a psd run's acceleration record (None for
    other excitations, or when not kept); ``frames``, the bodies at the settled start
    and at every snapshot when the run kept them (box.run.simulate's ``frames``), else
    empty. ``contacts``, ``episodes`` are None where the result travels without them (an
    ensemble's replicate)."""

    config: BoxConfig
    deformations: pd.DataFrame
    fruits: pd.DataFrame
    damage: pd.DataFrame
    summary: dict
    contacts: pd.DataFrame | None = None
    episodes: pd.DataFrame | None = None
    excitation: ExcitationRecord | None = None
    frames: tuple = ()


def as_written(frame):
    """A copy of ``frame`` with every float as the run folder's CSV files hold it
    (:data:`FLOAT_FORMAT`, 6 significant digits): the values a reader of the folder
    gets back, for a consumer that takes the result in memory."""
    out = frame.copy()
    for column in out.columns:
        if out[column].dtype.kind == "f":
            out[column] = np.array([float(FLOAT_FORMAT % v) for v in out[column].to_numpy()])
    return out


def _csv(frame):
    return frame.to_csv(index=False, float_format=FLOAT_FORMAT)


def _write_excitation_record(path, record):
    """excitation.parquet: ``time_s`` and ``accel_<axis>_m_s2`` (float32) per shaking axis,
    one row group per block of the record, zstd-compressed."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    schema = pa.schema([("time_s", pa.float64())]
                       + [(f"accel_{axis}_m_s2", pa.float32()) for axis in record.axes])
    with (open_atomic(path, "wb") as fh,
          pq.ParquetWriter(fh, schema, compression="zstd", use_dictionary=False,
                           use_byte_stream_split=True) as writer):
        for start, accel in record.blocks:
            columns = [pa.array((start + np.arange(accel.shape[1])) / record.fs)]
            columns += [pa.array(axis) for axis in accel]
            writer.write_table(pa.Table.from_arrays(columns, schema=schema))


def _write_parquet(path, frame):
    with open_atomic(path, "wb") as fh:
        frame.to_parquet(fh, index=False)


def write_run(result, folder, *, render=None, files=None, vtk=False):
    """Write the box run ``result`` into the run folder ``folder`` (made if missing).

    Parameters
    ----------
    result : BoxResult
        The run (box.run.simulate).
    folder : path
        The run folder.
    render : callable, optional
        ``render(deformations, config, damage=damage)``: {file name: bytes or text} of
        figures written beside the data (report.files.box_run_figures gives the run
        folder's); none by default, and none for a run without snapshots.
    files : sequence of str, optional
        The data files to write, among :data:`RUN_FILES` (default: every one the result
        holds: the excitation's only for a psd run). An ensemble's replicate folder
        takes four.
    vtk : bool
        Also write the VTK time series into ``folder/vtk`` (box.vtk.write_vtk); the
        result must hold its frames.

    Returns
    -------
    Path
        The folder.
    """
    folder = Path(folder)
    unknown = [name for name in files or () if name not in RUN_FILES]
    if unknown:
        raise ValueError(f"not a run folder's data file: {unknown[0]!r} (one of "
                         f"{', '.join(RUN_FILES)})")
    writers = {
        "deformations.csv": lambda path: write_atomic(path, _csv(result.deformations)),
        "fruits.csv": lambda path: write_atomic(path, _csv(result.fruits)),
        "damage.csv": lambda path: write_atomic(path, _csv(result.damage)),
        "summary.json": lambda path: write_atomic(path, dump_json(result.summary)),
    }
    if result.contacts is not None:
        writers["contacts.csv"] = lambda path: write_atomic(path, _csv(result.contacts))
    if result.episodes is not None:
        writers["contact_episodes.parquet"] = lambda path: _write_parquet(path, result.episodes)
    record = result.excitation
    if record is not None:
        writers["excitation.parquet"] = lambda path: _write_excitation_record(path, record)
        if record.psd is not None:
            writers["excitation_psd.csv"] = lambda path: write_atomic(path, _csv(record.psd))
    missing = [name for name in files or () if name not in writers]
    if missing:
        raise ValueError(f"the result holds no {missing[0]} (a replicate's result travels "
                         "without its contact tables and excitation record)")
    folder.mkdir(parents=True, exist_ok=True)
    for name in RUN_FILES:
        if name in writers and (files is None or name in files):
            writers[name](folder / name)
    if render is not None and len(result.deformations):
        for name, data in render(result.deformations, result.config,
                                 damage=result.damage).items():
            write_atomic(folder / name, data)
    if vtk:
        from peachcal.box.vtk import write_vtk

        write_vtk(result, folder / VTK_FOLDER)
    return folder


def read_deformations(folder):
    """deformations.csv of the run folder ``folder``; InputError when it has none."""
    folder = Path(folder)
    path = folder / "deformations.csv"
    if not path.exists():
        raise InputError("no deformations.csv: not a simulate-box run folder", file=folder)
    return pd.read_csv(path)


def read_fruits(folder):
    """fruits.csv of the run folder ``folder``; InputError when it lacks the contact
    columns a reader needs (a folder written by another version)."""
    path = Path(folder) / "fruits.csv"
    frame = pd.read_csv(path)
    missing = [name for name in ("kn_N_m", "cn_N_s_m") if name not in frame]
    if missing:
        raise InputError(f"no column {', '.join(missing)} (written by another version of "
                         "peachcal): run the box again", file=path, key=missing[0])
    return frame
