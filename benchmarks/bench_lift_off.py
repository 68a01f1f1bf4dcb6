"""Two packed layers with friction lifting off at 1.55 g: how well posed the YADE
cross-check is, and peachcal against YADE by statistics over perturbed starts.

    python benchmarks/bench_lift_off.py [--replicates 12] [--seed 2026]

The scene is tests/packed.py's 2 x 2 x 2 packed box (ks = 2/7 kn, Coulomb at the
measured mu, no tangential dashpot) on a 12 Hz, 2.6 mm table, over 2 s; YADE 2023.02a
at 2e-6 s. First YADE against itself, as the largest overlap difference over the
contacts and the record times (0.5, 1, 1.5, 2 s), as a share of the largest overlap
(the measure of tests/test_55_yade.py): at 1e-6 s, with the fruit's mu 1 % higher,
with the amplitude 1 % higher, and with one top fruit 1 um sideways. Then
``--replicates`` starts, every fruit moved sideways by a normal draw of sd 1 um
(numpy.random.default_rng(seed), synthetic), run by YADE and by peachcal at the truck
scene's step (1/1024 s), at 1/16384 s and at YADE's 2e-6 s: the mean over the four
bottom-top pairs of their overlap, its mean and standard deviation over the
replicates at each record time, and the difference to YADE's mean in standard
errors. docs/damage.md, "Accuracy
with friction", reads the figures. Printed, never asserted.
"""

import argparse
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from peachcal.dem.run import Simulation  # noqa: E402
from peachcal.dem.yade import run_yade, yade_executable  # noqa: E402
from tests.packed import packed_box  # noqa: E402

TIMES = [0.5, 1.0, 1.5, 2.0]
AMPLITUDE = 2.6e-3  # [m]: 1.55 g at 12 Hz
YADE_DT = 2e-6
STEPS = {"peachcal at the truck step (1/1024 s)": 1 / 1024,
         "peachcal at 1/16384 s": 1 / 16384,
         "peachcal at YADE's step (2e-6 s)": YADE_DT}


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


def pair_overlaps_yade(records):
    return [np.mean([r[(i, i + 4, False)] for i in range(4)]) for r in records]


def pair_overlaps_peachcal(packed_scene, dt):
    sim = Simulation(packed_scene, dt=dt)
    out = []
    for t in TIMES:
        sim.run_until(t)
        out.append(np.mean([sim.packed.overlap(i, i + 4) for i in range(4)]))
    return out


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--replicates", type=int, default=12)
    parser.add_argument("--seed", type=int, default=2026)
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
    rng = np.random.default_rng(args.seed)
    runs = {"YADE at 2e-6 s": [], **{label: [] for label in STEPS}}
    for _ in range(args.replicates):
        shifts = rng.normal(0.0, 1e-6, (8, 3)) * np.array([1.0, 1.0, 0.0])
        records, _ = run_yade(scene(shifts=shifts), YADE_DT, TIMES)
        runs["YADE at 2e-6 s"].append(pair_overlaps_yade(records))
        for label, dt in STEPS.items():
            runs[label].append(pair_overlaps_peachcal(scene(shifts=shifts), dt))
    yade = 1e6 * np.array(runs["YADE at 2e-6 s"])
    print(f"{args.replicates} starts with every fruit moved sideways by N(0, 1 um) "
          f"(seed {args.seed}); mean bottom-top pair overlap [um] at {TIMES} s:")
    for label, values in runs.items():
        a = 1e6 * np.array(values)
        mean, sd = a.mean(0), a.std(0, ddof=1)
        line = "  ".join(f"{m:.1f} +- {s:.1f}" for m, s in zip(mean, sd, strict=True))
        print(f"  {label}: {line} (mean +- sd)")
        if values is not runs["YADE at 2e-6 s"]:
            se = np.sqrt(sd**2 / len(a) + yade.std(0, ddof=1) ** 2 / len(yade))
            z = "  ".join(f"{d:+.1f}" for d in (mean - yade.mean(0)) / se)
            print(f"      difference to YADE's mean in standard errors: {z}")


if __name__ == "__main__":
    main()
