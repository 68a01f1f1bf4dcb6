"""Error and warning classes.

Every error the user can cause is an :class:`InputError`; the CLI prints it on one
line (the arguments it names spelled as the command's options) and exits with status
2. Implausible but usable values raise a :class:`PeachcalWarning` and are never
silently corrected.
"""

import re

__all__ = ["FitError", "InputError", "PeachcalError", "PeachcalWarning", "SimulationError"]


class PeachcalError(Exception):
    """Base class of every peachcal error."""


class InputError(PeachcalError, ValueError):
    """Bad input: names the file, the row (1-based line number) and the key.

    ``key`` is where in a document or table the value is (``dem.cn.value``, a column);
    ``argument``, for a value a function was given rather than read, the name of that
    argument (``dt``), shown when there is no key. A reason names the arguments it
    speaks of in backquotes (``"`replicates` must be 1 or more"``): ``str`` prints them
    bare, and :meth:`spelled` lets a caller that took them under other names (the
    command line's options) print its own.
    """

    def __init__(self, reason, *, file=None, row=None, key=None, argument=None):
        super().__init__(reason)
        self.reason, self.file, self.row, self.key = reason, file, row, key
        self.argument = argument

    def spelled(self, names=None):
        """The one-line message with each argument spelled as ``names`` ({argument:
        spelling}) has it; an argument not in ``names`` keeps its own name."""
        names = names or {}
        where = ":".join(str(p) for p in (self.file, self.row) if p is not None)
        key = self.key or (names.get(self.argument, self.argument) if self.argument else None)
        reason = _ARGUMENT.sub(lambda m: names.get(m[1], m[1]), str(self.reason))
        return f"{where or '<input>'}{f' [{key}]' if key else ''}: {reason}"

    def __str__(self):
        return self.spelled()

    def __reduce__(self):
        return _rebuild, (type(self), self.reason, self.file, self.row, self.key,
                          self.argument)


#: an argument named in a reason
_ARGUMENT = re.compile(r"`([A-Za-z_]\w*)`")


def _rebuild(cls, reason, file, row, key, argument=None):
    return cls(reason, file=file, row=row, key=key, argument=argument)


class FitError(PeachcalError, RuntimeError):
    """A fit that could not be evaluated at all (non-convergence is reported, not raised)."""


class SimulationError(PeachcalError, RuntimeError):
    """A simulation that went wrong (non-finite state, energy growth)."""


class PeachcalWarning(UserWarning):
    """Implausible but usable input or result; the value is kept as given."""
