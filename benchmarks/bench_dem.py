"""DEM throughput: peachcal at its automatic dt against YADE 2023.02a, same scenes.

    python benchmarks/bench_dem.py [--quick]

Scenes (peachcal.dem.builders, the paper's materials, density 1032 kg/m^3):
  creep  one sphere pressed on a wood plate by 2.5 N, gravity off
  box24  24 spheres, 2 layers of 3 x 4 stacked in columns, in a box on a table
         vibrating at 12 Hz, 1 mm
Prints steps/s and simulated seconds per wall second for each engine and step, the
ratio peachcal / YADE-at-the-paper's-dt (8e-6 s), and how far each result is from
the reference (the analytical creep curve; for the box, YADE below its stability
limit). YADE runs on one thread (-j1), measured in this same run; it is skipped
where ``yade`` is not installed. Printed, never asserted.
"""

import argparse
import math
import time

import numpy as np

from peachcal import paper
from peachcal.dem.builders import PAPER_FRUIT, PAPER_WOOD, fruit_box, pressed_sphere
from peachcal.dem.contact import combine
from peachcal.dem.run import Simulation
from peachcal.dem.yade import run_yade, yade_executable

PAPER_DT = paper.DT_YADE  # the paper ran YADE at this step [s]


def peachcal_run(scene, duration, probe, dt=None):
    sim = Simulation(scene, dt=dt)
    sim.step(1)  # JIT / cache load outside the timing
    start = time.perf_counter()
    steps0 = sim.steps
    sim.run_until(duration)
    wall = time.perf_counter() - start
    return probe(sim.packed), {"steps": sim.steps - steps0, "wall": wall, "dt": sim.dt,
                               "sim": duration - sim.dt}


def row(name, engine, info, error_text):
    steps_s = info["steps"] / info["wall"]
    sim_s = info["sim"] / info["wall"]
    print(f"{name:<6} {engine:<22} dt {info['dt']:9.3g} s  {steps_s:11.3g} steps/s  "
          f"{sim_s:10.3g} sim-s/s  {error_text}")
    return sim_s


def creep(quick):
    scene = pressed_sphere()
    law = combine(PAPER_FRUIT, PAPER_WOOD)
    duration = 300.0

    def exact(t):
        return 2.5 / law.kn * (1 - math.exp(-t * law.kn / law.cn))

    overlap, info = peachcal_run(scene, duration, lambda p: p.overlap(0, 0, wall=True))
    ours = row("creep", "peachcal (auto dt)", info,
               f"error vs analytical at {duration:g} s: "
               f"{abs(overlap - exact(duration)) / (2.5 / law.kn):.1e} of F/K")
    print(f"{'':<6} one 300 s creep run: {info['wall']:.4f} s wall (target <= 0.5 s)")
    if yade_executable() is None:
        print("       yade not installed: no peer figures")
        return
    window = 2.0 if quick else 10.0
    for dt, label in ((PAPER_DT, "YADE (paper's dt)"), (5e-6, "YADE (stable dt)")):
        overlaps, yinfo = run_yade(scene, dt, [window])
        got = overlaps[0].get((0, 0, True), float("nan"))
        sim_s = row("creep", label, {"steps": yinfo["steps"], "wall": yinfo["wall_seconds"],
                                      "dt": dt, "sim": window},
                    f"error vs analytical at {window:g} s: "
                    f"{abs(got - exact(window)) / exact(window):.1e} of the exact overlap")
        if dt == PAPER_DT:
            print(f"{'':<6} ratio peachcal / YADE at the paper's dt: {ours / sim_s:,.0f}x "
                  "in simulated seconds per wall second")


def box(quick):
    scene = fruit_box()
    duration = 10.0 if not quick else 2.0

    def overlaps(p):
        return np.array([p.overlap(i, 0, wall=True) for i in range(12)]
                        + [p.overlap(i, i + 12) for i in range(12)])

    _, info = peachcal_run(scene, duration, overlaps)
    ours = row("box24", "peachcal (auto dt)", info, "")
    if yade_executable() is None:
        print("       yade not installed: no peer figures")
        return
    window = 0.5 if not quick else 0.2
    mine, _ = peachcal_run(scene, window, overlaps)
    for dt, label in ((PAPER_DT, "YADE (paper's dt)"), (2e-6, "YADE (stable dt)")):
        records, yinfo = run_yade(scene, dt, [window])
        theirs = np.array([records[0].get((i, 0, True), np.nan) for i in range(12)]
                          + [records[0].get((i, i + 12, False), np.nan) for i in range(12)])
        lost = int(np.sum(~np.isfinite(theirs)))
        kept = np.isfinite(theirs)
        agreement = np.max(np.abs(mine[kept] - theirs[kept]) / np.abs(theirs[kept])) \
            if kept.any() else float("nan")
        text = (f"largest per-contact overlap difference to peachcal at {window:g} s: "
                f"{agreement:.3g}" + (f"; {lost} of 24 load-bearing contacts lost" if lost
                                      else ""))
        sim_s = row("box24", label, {"steps": yinfo["steps"], "wall": yinfo["wall_seconds"],
                                      "dt": dt, "sim": window}, text)
        if dt == PAPER_DT:
            print(f"{'':<6} ratio peachcal / YADE at the paper's dt: {ours / sim_s:,.1f}x "
                  "in simulated seconds per wall second")


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="shorter YADE windows")
    args = parser.parse_args()
    creep(args.quick)
    box(args.quick)


if __name__ == "__main__":
    main()
