"""The progress bar of the commands: one tqdm bar on stderr, shown on a terminal only,
fed by the ``progress`` callbacks the library calls."""

import contextlib
import sys

__all__ = ["progress_bar"]


@contextlib.contextmanager
def progress_bar(unit, *, show=True, total=None, leave=True, whole=False):
    """A bar counting ``unit`` on stderr while the block runs, when ``show`` and stderr is
    a terminal; closed at the end. Yields ``update(done, total=None, label=None)``: the
    count so far, the total when it is known or changes, and a ``label`` that starts the
    bar again under that name when it changes (one bar for the stages of a command).
    ``whole``: the counts are printed as whole numbers (seconds simulated, say)."""
    bar = None
    if show and sys.stderr.isatty():
        from tqdm import tqdm

        style = {"bar_format": "{l_bar}{bar}| {n:.0f}/{total:.0f} " + unit
                               + " [{elapsed}<{remaining}, {rate_fmt}]"} if whole else {}
        bar = tqdm(total=total, unit=unit, file=sys.stderr, dynamic_ncols=True, leave=leave,
                   **style)

    def update(done, total=None, label=None):
        if bar is None:
            return
        if label is not None and bar.desc != label:
            bar.reset(total=total)
            bar.set_description_str(label)
        elif total is not None:
            bar.total = total
        bar.update(done - bar.n)

    try:
        yield update
    finally:
        if bar is not None:
            bar.close()
