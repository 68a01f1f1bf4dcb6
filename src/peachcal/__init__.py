"""peachcal: from lab creep and friction tests to a calibrated fruit DEM.

The pipeline (see the repository README): ``load`` reads lab files into SI
records, ``fit`` turns them into contact parameters with standard errors,
``export`` writes the one hand-off document (params.yaml) every later step reads.
"""

__version__ = "0.1.0"

from peachcal.errors import FitError, InputError, PeachcalError, PeachcalWarning
from peachcal.fit import fit_creep, fit_friction
from peachcal.load import read_creep_csv, read_friction_csv

__all__ = [
    "FitError",
    "InputError",
    "PeachcalError",
    "PeachcalWarning",
    "__version__",
    "fit_creep",
    "fit_friction",
    "read_creep_csv",
    "read_friction_csv",
]
