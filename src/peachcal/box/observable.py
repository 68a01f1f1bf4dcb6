"""What a measurement of a box run sees: the deformation under load at the end of the
test, or what remains ``measured_after_s`` after it (``# measured_after_s`` of a
measured file; the paper: 24 h). The flow dashpot's part stays; the recoverable part
decays no slower than the fruit's slowest retardation time τ:

    remaining = permanent + (deformation - permanent) · exp(-t_after / τ),

so a Kelvin–Voigt contact (τ ≈ 35 s) shows nothing 24 h later.

A run is a box.result.BoxResult in memory (its tables as the run folder holds them,
box.result.as_written) or a run folder (its files, for validate and a run a user
names).
"""

import numpy as np
import pandas as pd

from peachcal.box.result import BoxResult, as_written, read_deformations, read_fruits
from peachcal.params import as_params

__all__ = ["observable", "observed_replicates", "retardation_times"]


def _fruits(run):
    return as_written(run.fruits) if isinstance(run, BoxResult) else read_fruits(run)


def retardation_times(run, params):
    """Slowest retardation time [s] per fruit id of a run (a BoxResult or a run folder:
    its fruit table, fruits.csv; a second KV element from params counts as well).

    Parameters
    ----------
    run : BoxResult or path
        The run, in memory or its folder (fruits.csv: ``kn_N_m`` [N/m], ``cn_N_s_m``
        [N s/m]).
    params : dict or Params
        The params it was run with (its ``dem`` kn2 [N/m] and cn2 [N s/m]); {} for
        none.

    Returns
    -------
    dict
        {fruit id (1-based): cn / kn, or cn2 / kn2 when longer [s]}.

    Raises
    ------
    InputError
        fruits.csv lacks the contact columns (another version's run folder).
    """
    fruits = _fruits(run)
    kn = fruits["kn_N_m"].to_numpy(float)
    cn = fruits["cn_N_s_m"].to_numpy(float)
    tau = cn / kn
    dem = as_params(params).dem
    if dem is not None and dem.value("kn2") > 0:
        tau = np.maximum(tau, dem.value("cn2") / dem.value("kn2"))
    return dict(zip(range(1, len(tau) + 1), tau, strict=True))


def observable(run, params, measured_after_s):
    """deformations.csv of a run (a BoxResult or a run folder) with ``deformation_mm``
    replaced by what the measurement sees ``measured_after_s`` [s] after the test
    (module docstring); the deformation under load is kept as ``under_load_mm``.

    Parameters
    ----------
    run : BoxResult or path
        The run, in memory or its folder.
    params : dict or Params
        The params it was run with (for the retardation times).
    measured_after_s : float
        The time from the end of the test to the measurement [s]; 0: the deformation
        under load.

    Returns
    -------
    DataFrame
        deformations.csv's rows (``snapshot_s`` [s], fruit_id, layer, row, col, pct,
        ``deformation_mm``, ``permanent_mm`` [mm]) with ``deformation_mm`` what the
        measurement sees [mm] and ``under_load_mm`` [mm].

    Raises
    ------
    InputError
        A run folder without deformations.csv, or (with ``measured_after_s``) with
        a fruits.csv of another version.
    """
    frame = (as_written(run.deformations) if isinstance(run, BoxResult)
             else read_deformations(run))
    frame["under_load_mm"] = frame.deformation_mm
    if measured_after_s:
        tau = frame.fruit_id.map(retardation_times(run, params))
        recoverable = (frame.deformation_mm - frame.permanent_mm).clip(lower=0.0)
        frame["deformation_mm"] = (frame.permanent_mm
                                   + recoverable * np.exp(-measured_after_s / tau))
    return frame


def observed_replicates(runs, params, measured_after_s):
    """(every replicate's deformations as the measurement sees them, with ``replicate``
    first, in replicate order; the slowest retardation time [s] over the replicates, or
    None when ``measured_after_s`` is 0) of an ensemble's ``runs``: (replicate index,
    run) pairs, each run a BoxResult or a replicate's folder. None for no runs.

    Parameters
    ----------
    runs : iterable of (int, BoxResult or path)
        The replicates' indices and runs.
    params : dict or Params
        The params they were run with (for the retardation times).
    measured_after_s : float
        The time from the end of the test to the measurement [s].

    Returns
    -------
    members : DataFrame or None
        :func:`observable` of every run (deformations in mm), with ``replicate``.
    tau : float or None
        The slowest retardation time over the replicates [s].
    """
    frames, taus = [], []
    for index, run in sorted(runs, key=lambda pair: pair[0]):
        frame = observable(run, params, measured_after_s)
        frame.insert(0, "replicate", int(index))
        frames.append(frame)
        if measured_after_s:
            taus.append(float(np.max(list(retardation_times(run, params).values()))))
    if not frames:
        return None, None
    return pd.concat(frames, ignore_index=True), (max(taus) if taus else None)
