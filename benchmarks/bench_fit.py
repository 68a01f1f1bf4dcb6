"""Time of fit-creep on a 100 000-point creep curve, for each model.

    python benchmarks/bench_fit.py

Target: under 1 s per model on the project machine (2 cores). The
curves are synthetic (peachcal.synthetic, seed 0): each model fitted to its own
data, 300 s at 333 Hz with 2 µm noise, once as a declared step load (closed
form) and once as a load history with baseline, ramp and recovery (Boltzmann
superposition). Printed, never asserted. The first call of each path is not
timed (Numba compiles the superposition kernel once, then caches it).
"""

import tempfile
import time
import warnings
from pathlib import Path

from peachcal.lab.fit import fit_creep
from peachcal.lab.load import read_creep_csv
from peachcal.lab.synthetic import creep_test, write_creep_csv

TRUTH = {
    "kv": {"k": 1044.0, "b": 38750.0},
    "kv-instant": {"k_inst": 6000.0, "k": 1044.0, "b": 38750.0},
    "burgers": {"k": 1044.0, "b": 38750.0, "b_flow": 3.9e6},
    "kv2": {"k": 2000.0, "b": 16000.0, "k2": 2000.0, "b2": 160000.0},
}
N_POINTS = 100_000
REPEATS = 3


def best_time(fn):
    times = []
    for _ in range(REPEATS):
        start = time.perf_counter()
        result = fn()
        times.append(time.perf_counter() - start)
    return min(times), result


def main():
    warnings.simplefilter("ignore")
    print(f"fit-creep on {N_POINTS} points, best of {REPEATS} (target < 1 s)")
    print(f"{'model':<11} {'load':<8} {'n':>7} {'fit [s]':>8} {'recovery':>20}")
    for model, truth in TRUTH.items():
        for label, kwargs in (("step", {"duration": 300.0}),
                              ("history", {"duration": 260.0, "baseline": 10.0,
                                           "recovery": 30.0, "ramp": 1.0})):
            span = kwargs["duration"] + kwargs.get("baseline", 0) + kwargs.get("recovery", 0)
            test = creep_test(truth, model=model, rate=(N_POINTS - 1) / span, seed=0, **kwargs)
            fit_creep(test, model)  # warm-up: JIT compile / cache load
            seconds, fit = best_time(lambda test=test, model=model: fit_creep(test, model))
            worst = max(abs(fit.parameters[n].value / v - 1) for n, v in truth.items())
            print(f"{model:<11} {label:<8} {len(test.t):>7} {seconds:>8.3f} "
                  f"{'max rel err ' + format(worst, '.1e'):>20}")
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "creep.csv"
        test = creep_test(TRUTH["kv"], rate=(N_POINTS - 1) / 300.0, seed=0)
        write_creep_csv(path, test)
        seconds, _ = best_time(lambda: read_creep_csv(path))
        print(f"reading the {N_POINTS}-row CSV file: {seconds:.3f} s")


if __name__ == "__main__":
    main()
