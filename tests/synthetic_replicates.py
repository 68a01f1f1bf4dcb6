"""Synthetic replicates, shaped like ``box.ensemble.run_replicate``'s, and the
driver's peak memory while it stores and aggregates them: shared by the ensemble's
memory test and ``benchmarks/bench_ensemble.py --memory``. No DEM box is run.

A synthetic result is the paper box (two layers of 3 x 4 fruits; PCT1 and PCT2 rows
for a bottom fruit, PCT3 for an upper one, as box/run.py writes them) at the shipped
scene's three snapshots, with log-normal deformations around 1 mm.
"""

import json
import subprocess
import sys
import tracemalloc
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow as pa

from peachcal.box import ensemble as ens
from peachcal.box.result import BoxResult

#: the synthetic box: layers, rows, columns, snapshots [s]
LAYERS, ROWS, COLUMNS = 2, 4, 3
SNAPSHOTS_S = (3600.0, 5400.0, 7200.0)
#: the seed of the synthetic results
SEED = 20240611
ROOT = Path(__file__).resolve().parents[1]


def synthetic_result(index, rng):
    """Replicate ``index`` as a worker returns it (box.ensemble.Replicate: its tables in
    memory, no scene), its numbers drawn from ``rng``."""
    per_layer = ROWS * COLUMNS
    rows = []
    for snap in SNAPSHOTS_S:
        for fruit in range(LAYERS * per_layer):
            layer, cell = divmod(fruit, per_layer)
            base = {"snapshot_s": snap, "fruit_id": fruit + 1, "layer": layer + 1,
                    "row": cell // COLUMNS + 1, "col": cell % COLUMNS + 1}
            for pct in (("PCT1", "PCT2") if layer == 0 else ("PCT3",)):
                rows.append({**base, "pct": pct,
                             "deformation_mm": rng.lognormal(0.0, 0.3) * snap / 7200,
                             "permanent_mm": 0.0})
    n = LAYERS * per_layer
    fruits = pd.DataFrame({"layer": np.repeat(np.arange(1, LAYERS + 1), per_layer),
                           "row": np.tile(np.arange(per_layer) // COLUMNS + 1, LAYERS),
                           "col": np.tile(np.arange(per_layer) % COLUMNS + 1, LAYERS),
                           "position": np.tile(np.arange(1, per_layer + 1), LAYERS),
                           "diameter_m": rng.normal(0.06, 0.003, n),
                           "kn_N_m": rng.lognormal(np.log(1044.0), 0.1, n),
                           "cn_N_s_m": rng.lognormal(np.log(38750.0), 0.1, n),
                           "c_flow_N_s_m": np.zeros(n),
                           "below": np.r_[-np.ones(per_layer, int), np.arange(per_layer)]})
    damage = pd.DataFrame({"fruit_id": np.arange(1, n + 1), "layer": fruits.layer,
                           "row": fruits.row, "col": fruits.col,
                           "dissipated_J": rng.lognormal(np.log(1e-3), 0.3, n)})
    seed = int(rng.integers(2**32))
    summary = {"peachcal_version": "synthetic", "seed": seed, "steps": 1000, "dt_s": 1e-4,
               "wall_time_s": 1.0}
    return ens.Replicate(index=index, seed=seed, result=BoxResult(
        config=None, deformations=pd.DataFrame(rows), fruits=fruits, damage=damage,
        summary=summary))


def driver_peak(out_dir, n, seed=SEED):
    """Store ``n`` synthetic results in ``out_dir`` and aggregate them with the
    functions run_ensemble uses (store_replicate as each arrives, then
    deformation_parts, ensemble_quantiles, write_deformations_csv), and measure the
    peak memory of that work: {n, python_B (tracemalloc's peak: Python objects, NumPy
    and pandas), arrow_B (the peak of Arrow's default memory pool, since the process
    started: run this in a fresh process, :func:`measure_driver`), peak_B (their sum,
    an upper bound), quantiles}. Each result arrives as the driver stores the one before
    (a worker made it: it is drawn here, and counts while the driver holds it)."""
    rng = np.random.default_rng(seed)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    tracemalloc.start()
    try:
        for i in range(n):
            ens.store_replicate(out_dir, synthetic_result(i, rng))
        deformations = ens.deformation_parts(out_dir, n)
        quantiles = ens.ensemble_quantiles(deformations)
        ens.write_deformations_csv(deformations, out_dir / "deformations.csv")
        python_peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    arrow_peak = pa.default_memory_pool().max_memory()
    return {"n": n, "python_B": python_peak, "arrow_B": arrow_peak,
            "peak_B": python_peak + arrow_peak, "quantiles": quantiles}


def measure_driver(n, out_dir, seed=SEED):
    """:func:`driver_peak` in a fresh Python process (so that Arrow's peak is this
    work's alone); its document."""
    result = subprocess.run([sys.executable, "-m", "tests.synthetic_replicates", str(n),
                             str(out_dir), str(seed)], cwd=ROOT, capture_output=True,
                            text=True, timeout=600, check=False)
    if result.returncode != 0:
        raise RuntimeError(f"driver_peak({n}) failed:\n{result.stderr}")
    return json.loads(result.stdout)


if __name__ == "__main__":
    n, out_dir, seed = int(sys.argv[1]), Path(sys.argv[2]), int(sys.argv[3])
    print(json.dumps(driver_peak(out_dir, n, seed)))
