"""A calibrated params document of known truth, shared by the box and close-loop tests."""

import numpy as np

from peachcal.calibrate import calibrate_dem, dem_sections
from peachcal.lab.documents import creep_document
from peachcal.lab.fit import fit_creep
from peachcal.lab.synthetic import creep_test


def calibrated_population(rng_seed, cv, n=5):
    """KV fits of ``n`` synthetic specimens (k log-normal around the paper's 1044 N/m
    with ``cv``, t_rel = 37.1 s), a 1032 kg/m^3 fruit, and the DEM calibration."""
    rng = np.random.default_rng(rng_seed)
    fits = []
    for seed in range(n):
        k = 1044.0 * rng.lognormal(0, cv)
        fits.append(fit_creep(creep_test({"k": k, "b": k * 37.1}, seed=seed), "kv"))
    doc = {"creep": creep_document(fits),
           "fruit": {"density": {"value": 1032.0, "stderr": None, "unit": "kg/m^3"}}}
    doc.update(dem_sections(calibrate_dem(doc), doc))
    return doc
