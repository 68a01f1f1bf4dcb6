"""The cost of a step against the box's size: the packed truck box from 24 to 1536 fruits.

    python benchmarks/bench_scaling.py [--layouts 3x4x2,6x8x2,12x16x2,16x24x4]
                                       [--settle S] [--quick] [--no-yade]

Each layout (columns x rows x layers) is data/scenes/truck_d4169.yaml's packed box with
the shipped material (LabPipeline: fit-creep, fit-friction, calibrate-dem), one step per
excitation sample (1/1024 s). The fruits settle under gravity (--settle, default 20 s:
the contacts of the packing are all engaged by then), then the truck trip runs from the
settled state, one core, timed at 10 s and at 30 s of trip so that start-up cancels: the
marginal cost is (t30 - t10) over the steps between, per fruit-step and per
contact-step (the contacts carrying force, averaged over the window), with the CG
iterations and velocity solves per step. Target: the marginal cost per fruit-step at
1536 fruits <= 1.2x that at 96.

Against YADE 2023.02a, in this run on one thread, the same settled box at its stable step
(2e-6 s; its runner drives walls with sines only, so the table moves with the sine of the
profile's Grms at 12 Hz: its cost per step does not depend on the motion) for a window
of simulated time: its cost per fruit-step and the ratio of the simulated seconds per
wall second, peachcal's (at its step, marginal) over YADE's. --quick: trips of 3 and
9 s, YADE's window shorter. Printed, never asserted.
"""

import argparse
import time
import warnings
from dataclasses import replace

import numpy as np

from peachcal.box.build import settled_box
from peachcal.box.excitation import psd_profile
from peachcal.box.scene import load_scene
from peachcal.dem.run import Simulation
from peachcal.dem.yade import run_yade, yade_executable
from peachcal.demo import LabPipeline
from peachcal.files import shipped_data_dir
from peachcal.transport.profiles import sine_amplitude

YADE_DT = 2e-6
TARGET = 1.2  # marginal cost per fruit-step at the largest box over that at 96 fruits


def layouts(text):
    return [tuple(int(k) for k in item.split("x")) for item in text.split(",")]


def trip_cost(scene, dt, first, second):
    """(marginal CPU seconds per step between ``first`` and ``second`` s of trip, mean
    contacts carrying force there, CG iterations and velocity solves per step there)."""
    sim = Simulation(scene, dt=dt)
    sim.run_until(first)
    cpu0, steps0, counters0 = time.process_time(), sim.steps, sim.packed.counters.copy()
    contacts = []
    while sim.time < second - 1e-9:
        sim.run_until(min(sim.time + 0.5, second))
        contacts.append(int(np.sum(sim.packed.fprev > 0)))
    cpu = time.process_time() - cpu0
    steps = sim.steps - steps0
    counters = sim.packed.counters - counters0
    return cpu / steps, float(np.mean(contacts)), counters[1] / steps, counters[2] / steps


def yade_cost(scene, grms, window):
    """YADE's wall seconds per step on the scene, its table on a sine of ``grms`` [g]."""
    amplitude = sine_amplitude(grms, 12.0)
    for wall in scene.walls:
        wall.kind, wall.amplitude, wall.frequency, wall.feed = "sine", (0, 0, amplitude), \
            12.0, None
    _, info = run_yade(scene, YADE_DT, [window], timeout=3600)
    return info["wall_seconds"] / info["steps"]


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--layouts", type=layouts, default=layouts("3x4x2,6x8x2,12x16x2,16x24x4"))
    parser.add_argument("--settle", type=float, default=20.0)
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--no-yade", action="store_true")
    args = parser.parse_args()
    warnings.simplefilter("ignore")
    params = LabPipeline().params
    base = load_scene(shipped_data_dir() / "scenes" / "truck_d4169.yaml")
    first, second = (3.0, 9.0) if args.quick else (10.0, 30.0)
    yade = not args.no_yade and yade_executable() is not None
    print(f"packed truck box, {base.dt:.4g} s steps, settled {args.settle:g} s, marginal cost "
          f"between {first:g} and {second:g} s of trip, one core")
    print(f"{'fruits':>6} {'contacts':>8} {'us/fruit-step':>13} {'us/contact-step':>15} "
          f"{'CG it/step':>10} {'solves/step':>11}" + (f" {'YADE us/fruit-step':>18} "
                                                       f"{'sim-s/s ratio':>7}" if yade else ""))
    per_fruit = {}
    for columns, rows, layers in args.layouts:
        config = replace(base, columns=columns, rows=rows, layers=layers)
        n = columns * rows * layers
        scene, _ = settled_box(config, params, seed=1, dt=config.dt, settle=args.settle)
        cost, contacts, iterations, solves = trip_cost(scene, config.dt, first, second)
        per_fruit[n] = cost / n
        line = (f"{n:>6} {contacts:>8.0f} {1e6 * cost / n:>13.3f} {1e6 * cost / contacts:>15.3f} "
                f"{iterations:>10.2f} {solves:>11.2f}")
        if yade:
            scene, _ = settled_box(config, params, seed=1, dt=config.dt, settle=args.settle)
            window = (0.005 if args.quick else 0.02) * min(1.0, 96 / n) ** 0.5
            grms = psd_profile(config).grms_g()
            yade_step = yade_cost(scene, grms, window)
            # simulated seconds per wall second, peachcal's over YADE's
            ratio = config.dt / cost / (YADE_DT / yade_step)
            line += f" {1e6 * yade_step / n:>18.3f} {ratio:>7,.0f}x"
        print(line, flush=True)
    if 96 in per_fruit and len(per_fruit) > 1:
        largest = max(per_fruit)
        print(f"marginal cost per fruit-step at {largest} fruits over that at 96: "
              f"{per_fruit[largest] / per_fruit[96]:.2f} (target <= {TARGET})")


if __name__ == "__main__":
    main()
