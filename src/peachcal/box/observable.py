"""What a measurement of a box run sees: the deformation under load at the end of the
test, or what remains ``measured_after_s`` after it (``# measured_after_s`` of a
measured file; the paper: 24 h). The flow dashpot's part stays; the recoverable part
decays no slower than the fruit's slowest retardation time τ:

    remaining = permanent + (deformation - permanent) · exp(-t_after / τ),

so a Kelvin–Voigt contact (τ ≈ 35 s) shows nothing 24 h later.
"""

from pathlib import Path

import numpy as np
import pandas as pd

from peachcal.params import as_params

__all__ = ["observable", "retardation_times"]


def retardation_times(run_dir, params):
    """Slowest retardation time [s] per fruit id of a run (fruits.csv; a second KV
    element from params counts as well)."""
    fruits = pd.read_csv(Path(run_dir) / "fruits.csv")
    # run folders before 0.1's units in the names wrote kn and cn
    kn = fruits["kn_N_m" if "kn_N_m" in fruits else "kn"].to_numpy(float)
    cn = fruits["cn_N_s_m" if "cn_N_s_m" in fruits else "cn"].to_numpy(float)
    tau = cn / kn
    dem = as_params(params).dem
    if dem is not None and dem.value("kn2") > 0:
        tau = np.maximum(tau, dem.value("cn2") / dem.value("kn2"))
    return dict(zip(range(1, len(tau) + 1), tau, strict=True))


def observable(run_dir, params, measured_after_s):
    """deformations.csv of a run with ``deformation_mm`` replaced by what the measurement
    sees ``measured_after_s`` after the test (module docstring); the deformation
    under load is kept as ``under_load_mm``."""
    frame = pd.read_csv(Path(run_dir) / "deformations.csv")
    frame["under_load_mm"] = frame.deformation_mm
    if measured_after_s:
        tau = frame.fruit_id.map(retardation_times(run_dir, params))
        recoverable = (frame.deformation_mm - frame.permanent_mm).clip(lower=0.0)
        frame["deformation_mm"] = (frame.permanent_mm
                                   + recoverable * np.exp(-measured_after_s / tau))
    return frame


# --------------------------------------------------------------------------- residual
