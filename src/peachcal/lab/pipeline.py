"""The lab stage on test files, end to end: read, fit, diagnose, and the params
sections of the result (what ``fit-creep`` and ``fit-friction`` run).

Every specimen's Kelvin–Voigt residual is diagnosed whatever the model asked for
(the diagnosis is a document of its own, formats.md §5); ``auto`` keeps the model the
diagnosis chooses.
"""

from peachcal.lab.diagnose import diagnose_creep, diagnose_friction
from peachcal.lab.documents import creep_document, friction_document, fruit_section
from peachcal.lab.fit import fit_creep, fit_friction
from peachcal.lab.load import read_creep_csv, read_friction_csv
from peachcal.lab.threads import one_blas_thread

__all__ = ["fit_creep_files", "fit_friction_files"]


@one_blas_thread
def fit_creep_files(files, model="kv", *, progress=None, columns=None):
    """(fits, sections) of creep-test CSV ``files``: each read, fitted with ``model`` (a
    name of lab.creep.CREEP_MODELS, or ``auto``) and diagnosed; ``sections``: the
    ``creep`` and ``fruit`` sections of params.yaml. ``progress(done, total)`` is called
    after each fit. ``columns``: the column map of every file (lab.load.read_table)."""
    tests = [read_creep_csv(f, columns) for f in files]
    fits = []
    for test in tests:
        base = fit_creep(test, "kv")
        diagnosis, best = diagnose_creep(test, base)
        fit = {"auto": best, "kv": base}.get(model) or fit_creep(test, model)
        fit.diagnosis = diagnosis
        fits.append(fit)
        if progress is not None:
            progress(len(fits), len(tests))
    return fits, {"creep": creep_document(fits), "fruit": fruit_section(tests)}


@one_blas_thread
def fit_friction_files(files, model="coulomb", *, columns=None):
    """(fit, section) of shear-box CSV ``files``, their trials pooled: fitted with
    ``model`` (a name of lab.fit.FRICTION_FIT_MODELS, or ``auto``) and diagnosed;
    ``section``: the ``friction`` section of params.yaml; ``columns``: the column map of
    every file (lab.load.read_table)."""
    tests = [read_friction_csv(f, columns) for f in files]
    base = fit_friction(tests, "coulomb")
    diagnosis, best = diagnose_friction(tests, base)
    fit = {"auto": best, "coulomb": base}.get(model) or fit_friction(tests, model)
    fit.diagnosis = diagnosis
    return fit, friction_document(fit)
