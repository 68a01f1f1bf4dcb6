"""Box replicates per hour on dask.distributed at 1 and 2 local worker processes, the
speed-up of 2 over 1 (target >= 1.7x), whether both give the same per-replicate
numbers, and the box run's microseconds per DEM step inside a replicate.

    python benchmarks/bench_ensemble.py [--replicates 32] [--vibrate 600] [--settle 60]
    python benchmarks/bench_ensemble.py --memory [--counts 100,1000]

The scene is the shipped paper box (24 peaches, 12 Hz, 1 mm), shortened to
``--settle`` s of settling and ``--vibrate`` s of vibration so that the benchmark runs
in about a minute (replicates of ~1 s each). The cluster's start-up, ~3 s, is in both
times, so a few replicates measure it more than the workers: with the kernel at
3.2 us/step, 16 replicates gave 1.46-1.71x in one session, so the default is 32 (an
ensemble of hundreds of 7200 s boxes sees none of it); per-fruit materials and
diameters vary (a synthetic five-specimen creep population, seed 3,
tests/population.py's generator, calibrated here). Figures are
printed, never asserted. On a shared machine the 2-worker figure needs two idle cores.

``--memory`` runs no box: it feeds synthetic replicate results (the paper box's 108
per-fruit rows each; tests/synthetic_replicates.py, its seed) through the driver's
storing and aggregating functions (store_replicate, then the quantiles and
deformations.csv from the Parquet parts), each count in a fresh process, and prints
the peak memory of that work: tracemalloc's (Python, NumPy, pandas) and Arrow's pool.
"""

import argparse
import sys
import tempfile
import time
from pathlib import Path

import pandas as pd

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from peachcal.box.ensemble import run_ensemble  # noqa: E402
from peachcal.box.scene import load_scene  # noqa: E402
from tests.population import calibrated_population  # noqa: E402
from tests.synthetic_replicates import SEED, measure_driver  # noqa: E402


def memory(counts):
    """Print the driver's peak memory for each count of synthetic replicates."""
    for n in counts:
        with tempfile.TemporaryDirectory() as tmp:
            start = time.perf_counter()
            doc = measure_driver(n, Path(tmp) / "e")
            wall = time.perf_counter() - start
        print(f"{n} synthetic replicates (seed {SEED}): driver peak "
              f"{doc['peak_B'] / 2**20:.2f} MiB (Python {doc['python_B'] / 2**20:.2f} MiB "
              f"+ Arrow {doc['arrow_B'] / 2**20:.2f} MiB) in {wall:.1f} s wall under "
              "tracemalloc")


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--replicates", type=int, default=32)
    parser.add_argument("--vibrate", type=float, default=600.0, help="vibration [s]")
    parser.add_argument("--settle", type=float, default=60.0, help="settling [s]")
    parser.add_argument("--memory", action="store_true",
                        help="the driver's peak memory for synthetic replicates (no box)")
    parser.add_argument("--counts", default="100,1000",
                        help="replicate counts of --memory, comma-separated")
    args = parser.parse_args()
    if args.memory:
        memory([int(n) for n in args.counts.split(",")])
        return
    params = calibrated_population(3, 0.12)
    config = load_scene(ROOT / "data" / "scenes" / "pinto2018.yaml")
    config.settle, config.snapshots = args.settle, [args.vibrate / 2, args.vibrate]
    config.checkpoint_every = args.vibrate
    # warm the Numba cache once, outside the timings
    with tempfile.TemporaryDirectory() as tmp:
        run_ensemble(params, config, Path(tmp) / "warm", replicates=1, workers=1,
                     vary=("population",))
    rates, frames = {}, {}
    for workers in (1, 2):
        with tempfile.TemporaryDirectory() as tmp:
            start = time.perf_counter()
            doc = run_ensemble(params, config, Path(tmp) / "e", replicates=args.replicates,
                               seed=11, workers=workers, vary=("population", "diameters"))
            wall = time.perf_counter() - start
            frames[workers] = pd.read_csv(Path(tmp) / "e" / "deformations.csv")
            summaries = [pd.read_json(p, typ="series") for p in
                         sorted((Path(tmp) / "e" / "replicates").glob("*/summary.json"))]
        rates[workers] = args.replicates / wall * 3600
        steps = sum(int(s["steps"]) for s in summaries)
        step_wall = sum(float(s["wall_time_s"]) for s in summaries)
        print(f"{workers} worker(s): {args.replicates} replicates in {wall:.1f} s wall "
              f"({doc['completed']} completed) = {rates[workers]:.0f} replicates/hour; "
              f"box run {step_wall / steps * 1e6:.2f} us per step inside the replicates "
              "(settling and vibration)")
    same = frames[1].equals(frames[2])
    print(f"2 workers / 1 worker: {rates[2] / rates[1]:.2f}x (target >= 1.7x); "
          f"per-replicate numbers identical: {same}")
    print(f"scene: {config.settle:g} s settling + {args.vibrate:g} s vibration of the paper "
          f"box per replicate")


if __name__ == "__main__":
    main()
