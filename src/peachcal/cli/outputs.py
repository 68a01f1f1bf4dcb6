"""What the commands write: --out and --plot checked before any work, the YAML document
and the figure rendered first and written atomically together, and a run folder that a
failed command made removed again, so that nothing is written unless the whole command
succeeds."""

import contextlib
import logging
import shutil
from pathlib import Path

from peachcal.errors import InputError, PeachcalError

__all__ = ["FIGURE_SUFFIXES", "check_output", "merged", "output_folder", "print_result",
           "write_outputs"]

log = logging.getLogger("peachcal")

FIGURE_SUFFIXES = (".png", ".pdf", ".svg")


def check_output(path, *, figure=False, option="--out"):
    """``path`` of a file to write (None: none), checked: not a folder, in a folder that
    exists, a figure format matplotlib writes."""
    if path is None:
        return None
    path = Path(path)
    if path.is_dir():
        raise InputError(f"{option} names a directory, expected a file", file=path)
    if not path.parent.is_dir():
        raise InputError(f"{option}: folder {str(path.parent)!r} does not exist", file=path)
    if figure and path.suffix.lower() not in FIGURE_SUFFIXES:
        raise InputError(f"{option}: figure format {path.suffix or '(none)'!r} not supported; "
                         f"use {', '.join(FIGURE_SUFFIXES)}", file=path)
    return path


def write_outputs(out, document, plot, figure):
    """Render the YAML document and the figure, then write both atomically: a failure
    while rendering (a malformed params file to merge into, say) leaves no file.

    ``document()`` and ``figure()`` are called only for the outputs asked for.
    """
    from peachcal.files import dump_yaml, write_atomic

    payload = dump_yaml(document()) if out is not None else None
    image = None
    if plot is not None:
        from peachcal.report.figures import figure_bytes

        image = figure_bytes(figure(), plot)
    if payload is not None:
        write_atomic(out, payload)
        log.info("wrote %s", out)
    if image is not None:
        write_atomic(plot, image)
        log.info("wrote %s", plot)


def merged(out, sections):
    """The params document at ``out`` with ``sections`` merged in (for --out), when
    called."""
    from peachcal.params import merge_params

    return lambda: merge_params(out, sections)


@contextlib.contextmanager
def output_folder(folder):
    """A folder the command writes: one it made is removed again when the command fails
    on bad input, so that nothing is left behind."""
    created = not Path(folder).exists()
    try:
        yield
    except PeachcalError:
        if created:
            shutil.rmtree(folder, ignore_errors=True)
        raise


def print_result(doc, *, as_json, summary):
    """A command's result: the document as JSON on stdout with ``--json``, else the text
    ``summary()`` returns (report.summaries) on stderr."""
    import sys

    import click

    from peachcal.files import emit

    emit(doc, as_json=as_json, stream=sys.stdout)
    if not as_json:
        click.echo(summary(), err=True)
