"""Files at the boundary: YAML in and out, atomic writes that honour the umask, JSON on
stdout, and where the shipped data are.

Every problem reading a file is an :class:`InputError` naming the file (and the line of
a YAML syntax error). Writing goes through a temporary file in the same folder and
``os.replace``, so a failed command leaves no partial file behind; the file then gets
the permissions the user's umask gives a new file (0644 under the usual 022), not the
0600 of a temporary file.

A document (YAML or JSON) never holds inf or NaN: a quantity that is infinite or
undefined is ``null`` with a ``<key>_reason`` beside it (:func:`finite_or_null`), and
the writers here refuse a non-finite number, naming its key path
(:func:`check_finite`), so that none is ever written silently.
"""

import contextlib
import json
import math
import numbers
import os
import tempfile
from importlib import resources
from pathlib import Path

from peachcal.errors import InputError

__all__ = ["REASON_SUFFIX", "atomic_path", "check_finite", "default_scene", "dump_json",
           "dump_yaml", "emit", "finite_or_null", "open_atomic", "read_yaml", "shipped_data_dir",
           "write_atomic"]

#: the key beside a quantity written as null because it is infinite or undefined
#: (``weakest_sd: null``, ``weakest_sd_reason: "singular: ..."``) says why
REASON_SUFFIX = "_reason"
#: the suffixes of the document files that :func:`write_atomic` checks
_DOCUMENT_SUFFIXES = (".json", ".yaml", ".yml")


def read_yaml(path, what):
    """A YAML file as Python data. ``what`` names the expected file in the messages."""
    import yaml

    path = Path(path)
    if "\0" in str(path):
        raise InputError("a file name cannot hold a NUL character", file=repr(str(path)))
    if path.is_dir():
        raise InputError(f"is a directory, expected a {what} YAML file", file=path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise InputError("no such file", file=path) from None
    except UnicodeDecodeError:
        raise InputError(f"not UTF-8 text, expected a {what} YAML file", file=path) from None
    except OSError as exc:
        raise InputError(f"cannot read: {exc.strerror}", file=path) from None
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        row = mark.line + 1 if mark is not None else None
        problem = getattr(exc, "problem", None) or "malformed YAML"
        raise InputError(f"malformed YAML: {problem}", file=path, row=row) from None


def finite_or_null(key, value, reason):
    """``{key: value}`` when ``value`` is a finite number (or None); else
    ``{key: None, key + "_reason": reason}``, for a quantity that can be infinite or
    undefined (a singular model's sd): spread it into the entry, ``{**finite_or_null(...)}``.
    """
    if value is None or math.isfinite(value):
        return {key: value}
    return {key: None, key + REASON_SUFFIX: reason}


def _non_finite(doc, path):
    """(key path, value) of the first non-finite number in ``doc``, or None."""
    if isinstance(doc, numbers.Real) and not isinstance(doc, numbers.Integral):
        return None if math.isfinite(doc) else (path or "(the document)", doc)
    if isinstance(doc, dict):
        for key, value in doc.items():
            where = f"{path}.{key}" if path else str(key)
            found = _non_finite(key, where) or _non_finite(value, where)
            if found:
                return found
    elif isinstance(doc, list | tuple):
        for i, value in enumerate(doc):
            found = _non_finite(value, f"{path}[{i}]")
            if found:
                return found
    return None


def check_finite(doc, what="document"):
    """Refuse a document that holds inf or NaN anywhere: ValueError naming the key path
    (``creep.specimens[1].diagnosis.noise.phi``) and the value. A bug of the producer,
    not bad input: the producer writes null and a ``<key>_reason`` instead
    (:func:`finite_or_null`)."""
    found = _non_finite(doc, "")
    if found is not None:
        path, value = found
        raise ValueError(f"refusing to write a {what} with {value!r} at {path}: a document "
                         f"holds no inf or NaN (its producer writes null and a "
                         f"'<key>{REASON_SUFFIX}' beside it)")


def dump_yaml(doc):
    """The document as YAML text; refuses inf and NaN (:func:`check_finite`)."""
    import yaml

    check_finite(doc, "YAML document")
    return yaml.safe_dump(doc, sort_keys=False, allow_unicode=True, width=100)


def dump_json(doc, *, indent=2, default=None):
    """The document as JSON text with a final newline; refuses inf and NaN
    (:func:`check_finite`). ``default`` converts what JSON cannot hold (numpy scalars)."""
    check_finite(doc, "JSON document")
    return json.dumps(doc, indent=indent, allow_nan=False, default=default) + "\n"


def _check_document_text(path, data):
    """A YAML or JSON file's text read back and checked (:func:`check_finite`): the last
    guard for a document rendered without :func:`dump_yaml` or :func:`dump_json`."""
    suffix = Path(path).suffix.lower()
    if suffix not in _DOCUMENT_SUFFIXES:
        return
    text = data.decode("utf-8", "replace") if isinstance(data, bytes) else data
    if suffix == ".json":
        doc = json.loads(text)
    else:
        import yaml

        doc = yaml.load(text, Loader=getattr(yaml, "CSafeLoader", yaml.SafeLoader))
    check_finite(doc, f"document {Path(path).name}")


def _umask():
    mask = os.umask(0)
    os.umask(mask)
    return mask


@contextlib.contextmanager
def atomic_path(path):
    """A temporary file name in ``path``'s folder (with ``path``'s suffix) for a writer
    that takes only a file name (a library's, np.savez's, meshio's): the file written
    there replaces ``path`` when the block ends, with mode 0666 less the umask, as
    ``open`` would give it; it is removed if the block raises. The one place that moves
    a written file into place: :func:`open_atomic` and :func:`write_atomic` go through it."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=path.suffix,
                               dir=path.parent or ".")
    os.close(fd)
    try:
        yield Path(tmp)
        os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


@contextlib.contextmanager
def open_atomic(path, mode="w"):
    """A file open for writing (``mode`` "w" or "wb") on a temporary file in ``path``'s
    folder that replaces ``path`` when the block ends, and is removed if it raises
    (:func:`atomic_path`). For a file written piece by piece (a table streamed in
    batches, a Parquet or npz writer given a file object)."""
    with (atomic_path(path) as tmp,
          open(tmp, mode, **({} if "b" in mode else {"encoding": "utf-8"})) as fh):
        yield fh


def write_atomic(path, data):
    """Write text or bytes to ``path`` through a temporary file in the same folder
    (:func:`open_atomic`). A ``.json``, ``.yaml`` or ``.yml`` file is read back first,
    and refused, naming the key path, when it holds inf or NaN (:func:`check_finite`)."""
    _check_document_text(path, data)
    with open_atomic(path, "wb" if isinstance(data, bytes) else "w") as fh:
        fh.write(data)


def emit(doc, *, as_json, stream):
    """Print the document as JSON on ``stream`` when asked (nothing else goes there)."""
    if as_json:
        stream.write(dump_json(doc))


def shipped_data_dir():
    """The shipped ``data/`` folder: inside the installed wheel, or the source checkout's."""
    packaged = Path(str(resources.files("peachcal"))) / "shipped_data"
    if packaged.is_dir():
        return packaged
    checkout = Path(__file__).resolve().parents[2] / "data"
    if checkout.is_dir():
        return checkout
    raise InputError("shipped data not found: reinstall peachcal (pip install .)")


def default_scene():
    """The shipped scene of the paper's box."""
    return shipped_data_dir() / "scenes" / "pinto2018.yaml"
