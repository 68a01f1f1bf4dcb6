"""Two packed layers with friction lifting off at 1.55 g: how well posed the YADE
cross-check is, and peachcal against YADE by statistics over perturbed starts.

    python benchmarks/bench_lift_off.py [--replicates 24] [--seed 2026] [--workers N]
                                        [--out overlaps.csv]

The scene is tests/packed.py's 2 x 2 x 2 packed box (ks = 2/7 kn, Coulomb at the
measured mu, no tangential dashpot) on a 12 Hz, 2.6 mm table, over 2 s; YADE 2023.02a.
First YADE against itself on the nominal (symmetric) start at 2e-6 s, as the largest
overlap difference over the contacts and the record times (0.5, 1, 1.5, 2 s), as a
share of the largest overlap (the measure of tests/test_55_yade.py): at 1e-6 s, with
the fruit's mu 1 % higher, with the amplitude 1 % higher, and with one top fruit 1 um
sideways. Then the step each engine needs once the symmetry is broken: the first
perturbed start's mean bottom-top overlap at 0.5 s from 2e-6 s down to 2.5e-7 s.
Then ``--replicates`` starts, every fruit moved sideways by a normal draw of sd 1 um
(numpy.random.default_rng(seed), synthetic), run by YADE at 2e-6 s and at 5e-7 s
(the reference: converged) and by peachcal at the truck scene's step (1/1024 s), at
1/16384 s, at 2e-6 s and at 5e-7 s: the mean over the four bottom-top pairs of their
overlap, its mean and standard deviation over the replicates at each record time,
the difference to the reference's mean in standard errors, and the two-sample
Kolmogorov-Smirnov test of each against the reference (scipy.stats.ks_2samp: its p
value; a small one says the distributions differ). ``--out`` writes the replicates'
overlaps as a CSV (replicate, run, time_s, overlap_um). The replicates run on
``--workers`` processes (default: every core); 24 replicates take about 18 min on 2
cores. docs/damage.md, "Accuracy with friction", reads the figures. Printed, never
asserted.
"""

import argparse
import os
import sys
from concurrent.futures import ProcessPoolExecutor
from dataclasses import replace
from pathlib import Path

import numpy as np
import pandas as pd
from scipy.stats import ks_2samp

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from peachcal.dem.run import Simulation  # noqa: E402
from peachcal.dem.yade import run_yade, yade_executable  # noqa: E402
from tests.packed import packed_box  # noqa: E402

TIMES = [0.5, 1.0, 1.5, 2.0]
AMPLITUDE = 2.6e-3  # [m]: 1.55 g at 12 Hz
YADE_DT = 2e-6  # YADE's stable step on the nominal start (it agrees with 1e-6 s there)
REFERENCE_DT = 5e-7  # YADE converged on the perturbed starts (the convergence lines)
REFERENCE = "YADE at 5e-7 s"
YADE_STEPS = {"YADE at 2e-6 s": YADE_DT, REFERENCE: REFERENCE_DT}
STEPS = {"peachcal at the truck step (1/1024 s)": 1 / 1024,
         "peachcal at 1/16384 s": 1 / 16384,
         "peachcal at 2e-6 s": 2e-6,
         "peachcal at 5e-7 s": 5e-7}


def scene(mu=0.512, amplitude=AMPLITUDE, shifts=None):
    packed = packed_box(amplitude, 2 / 7, layers=2)
    if mu != 0.512:
        packed.materials[0] = replace(packed.materials[0], mu=mu)
    if shifts is not None:
        packed.positions = packed.positions + shifts
    return packed


def largest_difference(ours, theirs):
    """Largest |overlap difference| over the contacts and times, as a share of the
    largest overlap (a contact missing in one is at zero overlap there)."""
    worst = 0.0
    for mine, other in zip(ours, theirs, strict=True):
        keys = set(mine) | set(other)
        worst = max(worst, max(abs(mine.get(k, 0.0) - other.get(k, 0.0)) for k in keys)
                    / max(other.values()))
    return worst


def pair_overlaps_yade(packed_scene, dt, times=TIMES):
    """Mean overlap [m] of the four bottom-top pairs at ``times``, by YADE at ``dt``."""
    records, _ = run_yade(packed_scene, dt, times)
    return [np.mean([r[(i, i + 4, False)] for i in range(4)]) for r in records]


def pair_overlaps_peachcal(packed_scene, dt, times=TIMES):
    """The same by peachcal."""
    sim = Simulation(packed_scene, dt=dt)
    out = []
    for t in times:
        sim.run_until(t)
        out.append(np.mean([sim.packed.overlap(i, i + 4) for i in range(4)]))
    return out


def replicate(shifts):
    """One perturbed start through every engine and step: label -> overlaps."""
    runs = {label: pair_overlaps_yade(scene(shifts=shifts), dt)
            for label, dt in YADE_STEPS.items()}
    runs.update({label: pair_overlaps_peachcal(scene(shifts=shifts), dt)
                 for label, dt in STEPS.items()})
    return runs


def perturbed_starts(seed, n):
    """Every fruit moved sideways by N(0, 1 um) (synthetic), n starts from ``seed``."""
    rng = np.random.default_rng(seed)
    return [rng.normal(0.0, 1e-6, (8, 3)) * np.array([1.0, 1.0, 0.0]) for _ in range(n)]


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--replicates", type=int, default=24)
    parser.add_argument("--seed", type=int, default=2026)
    parser.add_argument("--workers", type=int, default=os.cpu_count())
    parser.add_argument("--out", help="CSV of every replicate's overlaps")
    args = parser.parse_args()
    if yade_executable() is None:
        print("yade not installed (apt-get install -y yade): nothing to compare")
        return
    nominal, _ = run_yade(scene(), YADE_DT, TIMES)
    top_moved = np.zeros((8, 3))
    top_moved[7, 0] = 1e-6
    for label, variant, dt in (("at 1e-6 s", scene(), 1e-6),
                               ("fruit's mu 1 % higher", scene(mu=0.512 * 1.01), YADE_DT),
                               ("amplitude 1 % higher", scene(amplitude=AMPLITUDE * 1.01),
                                YADE_DT),
                               ("one top fruit 1 um sideways", scene(shifts=top_moved),
                                YADE_DT)):
        records, _ = run_yade(variant, dt, TIMES)
        print(f"YADE {label} against YADE nominal: largest overlap difference "
              f"{largest_difference(records, nominal):.3g} of the largest overlap")
    starts = perturbed_starts(args.seed, args.replicates)
    print("the first perturbed start's mean bottom-top overlap at 0.5 s [um], against the step:")
    for engine, run in (("YADE", pair_overlaps_yade), ("peachcal", pair_overlaps_peachcal)):
        line = "  ".join(f"{dt:g} s {1e6 * run(scene(shifts=starts[0]), dt, [0.5])[0]:.2f}"
                         for dt in (2e-6, 1e-6, 5e-7, 2.5e-7))
        print(f"  {engine}: {line}")
    with ProcessPoolExecutor(max_workers=args.workers) as pool:
        results = list(pool.map(replicate, starts))
    runs = {label: [r[label] for r in results] for label in results[0]}
    reference = 1e6 * np.array(runs[REFERENCE])
    print(f"{args.replicates} starts with every fruit moved sideways by N(0, 1 um) "
          f"(seed {args.seed}); mean bottom-top pair overlap [um] at {TIMES} s:")
    for label, values in runs.items():
        a = 1e6 * np.array(values)
        mean, sd = a.mean(0), a.std(0, ddof=1)
        line = "  ".join(f"{m:.1f} +- {s:.1f}" for m, s in zip(mean, sd, strict=True))
        print(f"  {label}: {line} (mean +- sd)")
        if label != REFERENCE:
            se = np.sqrt(sd**2 / len(a) + reference.std(0, ddof=1) ** 2 / len(reference))
            z = "  ".join(f"{d:+.1f}" for d in (mean - reference.mean(0)) / se)
            print(f"      difference to {REFERENCE}'s mean in standard errors: {z}")
            p = "  ".join(f"{ks_2samp(a[:, k], reference[:, k]).pvalue:.2g}"
                          for k in range(len(TIMES)))
            print(f"      Kolmogorov-Smirnov p against {REFERENCE}: {p}")
    if args.out:
        pd.DataFrame([{"replicate": i, "run": label, "time_s": t, "overlap_um": 1e6 * v}
                      for label, values in runs.items() for i, row in enumerate(values)
                      for t, v in zip(TIMES, row, strict=True)]).to_csv(args.out, index=False)


if __name__ == "__main__":
    main()
