"""Errors and warnings on the command line: a peachcal error is one line on stderr and
exit status 2, the arguments it names spelled as the command's options (the library's
``dt`` is ``--dt`` here); warnings are one line each."""

import functools
import warnings
from pathlib import Path

import click

from peachcal.errors import InputError, PeachcalError

__all__ = ["BadInput", "guarded", "option_names"]


class BadInput(click.ClickException):
    """A bad input: ``peachcal: error: MESSAGE`` on stderr, exit status 2."""

    exit_code = 2

    def show(self, file=None):
        click.echo(f"peachcal: error: {self.message}", err=True)


def option_names(command):
    """{library argument: the spelling on the command line} of ``command``'s parameters:
    an option by its flag under its parameter name and under the flag's own words
    (``resume_dir`` and ``resume`` are ``--resume``), an argument by its metavar
    (``params_file`` is ``PARAMS``)."""
    names = {}
    for param in command.params:
        if isinstance(param, click.Option):
            flag = param.opts[0]
            names.setdefault(flag.lstrip("-").replace("-", "_"), flag)
            names[param.name] = flag
        else:
            names[param.name] = param.human_readable_name
    return names


def guarded(command):
    """Turn peachcal errors into exit 2 and print warnings as one line each on stderr."""

    @functools.wraps(command)
    def wrapper(*args, **kwargs):
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            try:
                return command(*args, **kwargs)
            except InputError as exc:
                names = option_names(click.get_current_context().command)
                raise BadInput(exc.spelled(names)) from None
            except PeachcalError as exc:
                raise BadInput(str(exc)) from None
            finally:
                _report_warnings(caught)

    return wrapper


def _report_warnings(caught):
    """Each warning that matters once, on one line: peachcal's own (implausible input,
    an assumption made) and the numerical libraries' runtime warnings (an overflow in a
    fit), with the library named; deprecations and the like are for developers."""
    seen = set()
    for w in caught:
        if not issubclass(w.category, UserWarning | RuntimeWarning) or issubclass(
                w.category, DeprecationWarning | PendingDeprecationWarning | FutureWarning):
            continue
        text = " ".join(str(w.message).split())
        origin = Path(w.filename).parts
        library = next((lib for lib in ("numpy", "scipy", "lmfit", "statsmodels", "pandas",
                                        "numba") if lib in origin), None)
        if library and "peachcal" not in origin:
            text = f"({library}) {text}"
        if text not in seen:
            seen.add(text)
            click.echo(f"peachcal: warning: {text}", err=True)
