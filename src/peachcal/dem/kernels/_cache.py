"""Numba's on-disk cache of the kernels, keyed to the whole package.

Numba keys a cached function to the source of the file that defines it, not of the files
whose functions it calls (or inlines): an edit of law.py would leave step.advance's
cached machine code, with the old law in it, in use. The locators below give every
function of this package the hash of all its modules as its source stamp, so that an
edit of any of them recompiles them all. They are Numba's own locators (a cache dir of
the user's, __pycache__ beside the source, the user-wide one) with that one change,
put first in its list of locators; functions of other packages are left to Numba's.
"""

import hashlib
from pathlib import Path

from numba.core import caching

PACKAGE = Path(__file__).resolve().parent


def _package_stamp():
    digest = hashlib.sha256()
    for path in sorted(PACKAGE.glob("*.py")):
        digest.update(path.name.encode())
        digest.update(path.read_bytes())
    return digest.digest()


STAMP = _package_stamp()


class _PackageStamped:
    """A locator for this package's functions, with the package's stamp."""

    @classmethod
    def from_function(cls, py_func, py_file):
        if Path(py_file).resolve().parent != PACKAGE:
            return None
        return super().from_function(py_func, py_file)

    def get_source_stamp(self):
        return STAMP


class _UserProvided(_PackageStamped, caching.UserProvidedCacheLocator):
    pass


class _InTree(_PackageStamped, caching.InTreeCacheLocator):
    pass


class _UserWide(_PackageStamped, caching.UserWideCacheLocator):
    pass


if _UserProvided not in caching.CacheImpl._locator_classes:
    caching.CacheImpl._locator_classes[:0] = [_UserProvided, _InTree, _UserWide]
