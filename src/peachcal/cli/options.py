"""The options the commands share, defined once: the decorators (``--out``, ``--json``,
``--plot``, ``--quiet``, ``--workers``/``--scheduler``, ``--scene``, ``--snapshots``,
``--settle``, ``--seed``, ``--dt``, ``--resume``, ``--vtk``, ``--columns``), a choice whose
names come from the library when first needed, and the parsing of the comma-separated values."""

from pathlib import Path

import click

from peachcal.errors import InputError

__all__ = ["LibraryChoice", "as_json", "columns", "dt", "files_argument", "given", "names_list",
           "out", "params_argument", "plot", "quiet", "resume", "scene", "seconds_list", "seed",
           "settle", "snapshots", "vtk", "workers"]

SCENE_HELP = "Scene YAML (default: the shipped data/scenes/pinto2018.yaml)."


class LibraryChoice(click.Choice):
    """A choice among names the library defines (``load()`` returns them), with
    ``extra`` names after them; loaded on first use, so that ``peachcal --help`` imports
    no numerical library."""

    def __init__(self, load, extra=()):
        self._load, self._extra, self._names = load, tuple(extra), None
        self.case_sensitive = True

    @property
    def choices(self):
        if self._names is None:
            self._names = (*self._load(), *self._extra)
        return self._names


def params_argument(required=True):
    return click.argument("params_file", metavar="PARAMS", required=required,
                          type=click.Path(path_type=Path))


def files_argument():
    return click.argument("files", nargs=-1, required=True, type=click.Path(path_type=Path))


def out(help, dest="out", **kwargs):
    """--out: the file or folder the command writes (parameter ``dest``)."""
    return click.option("--out", dest, type=click.Path(path_type=Path), help=help, **kwargs)


def as_json(help="Print the document as JSON on stdout."):
    return click.option("--json", "as_json", is_flag=True, help=help)


def plot(help="Figure file (.png, .pdf, .svg)."):
    return click.option("--plot", type=click.Path(path_type=Path), help=help)


def quiet():
    return click.option("--quiet", is_flag=True, help="No progress bar.")


def workers(workers_help="Local worker processes (default: all cores).",
            scheduler_help="Address of an existing Dask scheduler."):
    """--workers N | --scheduler ADDRESS: where the box runs go (box.ensemble.dask_client)."""
    def decorate(command):
        command = click.option("--scheduler", help=scheduler_help)(command)
        return click.option("--workers", type=int, help=workers_help)(command)

    return decorate


def scene(help=SCENE_HELP):
    return click.option("--scene", "scene_file", type=click.Path(path_type=Path), help=help)


def snapshots(help="Snapshot times [s] of vibration, e.g. 3600,5400,7200."):
    return click.option("--snapshots", help=help)


def settle():
    return click.option("--settle", type=float, help="Settling time before the vibration [s].")


def seed(help):
    return click.option("--seed", type=int, default=0, show_default=True, help=help)


def dt(help="DEM step [s] (default: automatic)."):
    return click.option("--dt", type=float, default=None, help=help)


def resume(help):
    return click.option("--resume", "resume_dir", type=click.Path(path_type=Path), help=help)


def vtk(help="Also write the fruits and walls at the settled start and every snapshot as a "
             "VTK time series for ParaView (RUN/vtk/fruits.pvd, walls.pvd)."):
    """--vtk: the box's VTK series (box.vtk); the parameter is the library's ``frames``
    (box.run.simulate), so that a message naming it says --vtk."""
    return click.option("--vtk", "frames", is_flag=True, help=help)


def columns(help="Column map for lab exports, PEACHCAL_NAME=HEADER,...: e.g. "
                 "time_s=Time,strain=Strain (docs/formats.md)."):
    """--columns: the column map of the input files (lab.columns.parse_column_map), given
    to the readers as ``columns`` ({peachcal name: header}, None when not given); a bad
    map is one line and exit status 2 before anything is read."""
    def parse(ctx, param, value):
        if not value:
            return None
        from peachcal.cli.errors import BadInput
        from peachcal.lab.columns import parse_column_map

        try:
            return parse_column_map(value)
        except InputError as exc:
            raise BadInput(exc.spelled({"columns": "--columns"})) from None

    return click.option("--columns", callback=parse, metavar="NAME=HEADER,...", help=help)


def seconds_list(text, option="--snapshots"):
    """The times [s] of a comma-separated option (None: not given): positive, increasing."""
    if not text:
        return None
    try:
        values = [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise InputError(f"{option} {text!r}: expected seconds separated by commas",
                         key=option) from None
    if not values or any(not v > 0 for v in values) or sorted(values) != values:
        raise InputError(f"{option} {text!r}: positive, increasing times", key=option)
    return values


def names_list(text):
    """The names of a comma-separated option."""
    return tuple(v.strip() for v in text.split(",") if v.strip())


def given(*names):
    """The command-line spellings of the options among ``names`` (parameter names)
    that the user gave, in that order."""
    ctx = click.get_current_context()
    spelled = {p.name: p.opts[0] for p in ctx.command.params}
    return [spelled[n] for n in names
            if ctx.get_parameter_source(n) == click.core.ParameterSource.COMMANDLINE]
