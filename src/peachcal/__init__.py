"""peachcal: from lab creep and friction tests to a calibrated fruit DEM, a box of
peaches on a vibrating table, and the loop closed on the measurement.

The package reads as the pipeline (docs/architecture.md): ``lab`` (readers, creep and
friction fits, diagnosis), ``dem`` (the engine), ``calibrate`` (the DEM creep test),
``box`` (the box run, its validation, close-loop), ``report`` (figures, Markdown),
``demo`` and ``cli`` on top. The public names below are imported on first use, so that
``import peachcal`` (and the command line's start-up) loads no numerical library.
"""

import importlib

__version__ = "0.1.0"

#: public name -> the module that defines it
_PUBLIC = {
    "FitError": "peachcal.errors",
    "InputError": "peachcal.errors",
    "PeachcalError": "peachcal.errors",
    "PeachcalWarning": "peachcal.errors",
    "SimulationError": "peachcal.errors",
    "read_creep_csv": "peachcal.lab.load",
    "read_friction_csv": "peachcal.lab.load",
    "fit_creep": "peachcal.lab.fit",
    "fit_friction": "peachcal.lab.fit",
    "load_params": "peachcal.params",
    "calibrate_dem": "peachcal.calibrate",
    "load_scene": "peachcal.box.scene",
    "run_box": "peachcal.box.run",
    "simulate": "peachcal.box.run",
    "write_run": "peachcal.box.result",
    "validate": "peachcal.box.validate",
    "close_loop": "peachcal.box.close_loop",
}

__all__ = ["__version__", *sorted(_PUBLIC)]


def __getattr__(name):
    if name in _PUBLIC:
        value = getattr(importlib.import_module(_PUBLIC[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'peachcal' has no attribute {name!r}")


def __dir__():
    return __all__
