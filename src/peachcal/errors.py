"""Error and warning classes.

Every error the user can cause is an :class:`InputError`; the CLI prints
``str(exc)`` on one line and exits with status 2. Implausible but usable values
raise a :class:`PeachcalWarning` and are never silently corrected.
"""

__all__ = ["FitError", "InputError", "PeachcalError", "PeachcalWarning", "SimulationError"]


class PeachcalError(Exception):
    """Base class of every peachcal error."""


class InputError(PeachcalError, ValueError):
    """Bad input: names the file, the row (1-based line number) and the key."""

    def __init__(self, reason, *, file=None, row=None, key=None):
        super().__init__(reason)
        self.reason, self.file, self.row, self.key = reason, file, row, key

    def __str__(self):
        where = ":".join(str(p) for p in (self.file, self.row) if p is not None)
        key = f" [{self.key}]" if self.key else ""
        return f"{where or '<input>'}{key}: {self.reason}"

    def __reduce__(self):
        return _rebuild, (type(self), self.reason, self.file, self.row, self.key)


def _rebuild(cls, reason, file, row, key):
    return cls(reason, file=file, row=row, key=key)


class FitError(PeachcalError, RuntimeError):
    """A fit that could not be evaluated at all (non-convergence is reported, not raised)."""


class SimulationError(PeachcalError, RuntimeError):
    """A simulation that went wrong (non-finite state, energy growth)."""


class PeachcalWarning(UserWarning):
    """Implausible but usable input or result; the value is kept as given."""
