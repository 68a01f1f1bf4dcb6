"""The paper's box, 7200 s of 12 Hz vibration: peachcal's wall time, and YADE's.

    python benchmarks/bench_box.py [--quick] [--no-yade]

Pipeline on the shipped data (fit-creep on all specimens, fit-friction,
calibrate-dem), then simulate-box on data/scenes/pinto2018.yaml, twice: prints the
faster run's wall time in the DEM kernel and of the whole call, files included (target
<= 10 s on one core), steps, dt, simulated seconds per wall second and the cost of a
step [us], and the CPU time of the call (the wall time of a shared machine includes
what it gave to others); then the cost of a step over a window with
one material and with per-fruit materials drawn from the creep population (target:
no dearer).
Against YADE 2023.02a, same scene from the same settled state, measured in this run
on one thread: its throughput at the paper's dt (8e-6 s, the fastest of 3 runs), at a
stable dt (2e-6 s) and at a converged one (1e-6 s), the ratios (target >= 600x
against the paper's dt, and the cost of a step that target needs), and the per-fruit
overlap agreement with YADE over a common window (default 10 s; target within 2 %).
The window's cost of a step is the fastest of 5 runs of it. Also the energy
ledger (docs/dem.md, "Energy ledger") over the common window: peachcal's own run of
it from the settled state, as run_box keeps no ledger in its summary. --quick shortens
the vibration to 600 s and the windows; --no-yade skips the YADE runs.
Printed, never asserted.
"""

import argparse
import tempfile
import time
import warnings
from dataclasses import replace
from pathlib import Path

import numpy as np

from peachcal import paper
from peachcal.box.build import build_box, settled_box
from peachcal.box.run import run_box
from peachcal.box.scene import load_scene
from peachcal.dem.run import Simulation
from peachcal.dem.yade import run_yade, yade_executable
from peachcal.demo import LabPipeline
from peachcal.errors import InputError
from peachcal.files import shipped_data_dir

PAPER_DT = paper.DT_YADE  # the paper ran YADE at this step [s]
TARGET_RATIO = 600  # the target against YADE at the paper's dt
REPEATS_RUN = 2  # whole runs, for the wall time
REPEATS = 5  # runs of the common window, for its cost of a step
REPEATS_YADE = 3  # YADE runs at the paper's dt, for its speed


def overlaps(packed, n_lower):
    bottom = [packed.overlap(i, 0, wall=True) for i in range(n_lower)]
    pairs = [packed.overlap(i, i + n_lower) for i in range(n_lower)]
    return np.array(bottom + pairs)


def step_cost(scene, window):
    """The cost of a step [s] over ``window`` s of the scene from its state: the fastest
    of REPEATS runs (a 10 s window is ~12 ms of wall time, and a shared machine only
    ever adds to it), and the last run's Simulation."""
    best = float("inf")
    for _ in range(REPEATS):
        sim = Simulation(scene)
        start = time.perf_counter()
        sim.run_until(window)
        best = min(best, (time.perf_counter() - start) / sim.steps)
    return best, sim


def per_fruit_cost(config, params, positions, window, one_material):
    """The cost of a step with per-fruit materials (drawn from the creep population)
    beside its cost with one material, over the same window from the same positions."""
    try:
        scene, _ = build_box(replace(config, material="per-fruit"), params, seed=1)
    except InputError as error:
        print(f"per-fruit materials: not run ({error})")
        return
    scene.positions = positions.copy()
    per_fruit, _ = step_cost(scene, window)
    print(f"per-fruit materials: {1e6 * per_fruit:.2f} us/step against {1e6 * one_material:.2f} "
          f"us/step with one material over the same {window:g} s, fastest of {REPEATS} "
          f"({per_fruit / one_material:.2f}x; target <= 1)")


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--no-yade", action="store_true")
    args = parser.parse_args()
    warnings.simplefilter("ignore")
    params = LabPipeline().params
    config = load_scene(shipped_data_dir() / "scenes" / "pinto2018.yaml")
    if args.quick:
        config.snapshots = [600.0]
    with tempfile.TemporaryDirectory() as tmp:
        # the whole run REPEATS_RUN times (the same result each time): the fastest
        box_runs = []
        for k in range(REPEATS_RUN):
            cpu_start = time.thread_time()  # the kernel runs in this thread
            summary = run_box(params, config, Path(tmp) / f"run{k}")
            box_runs.append((summary["wall_time_s"], time.thread_time() - cpu_start, k, summary))
        _, cpu, fastest, summary = min(box_runs, key=lambda run: run[0])
        wall_times = ", ".join(f"{run[0]:.1f}" for run in box_runs)
        # the energy ledger of the whole vibration: it restarts at the hand-over from
        # settling, and the last checkpoint holds the final state
        packed = build_box(config, params, vibrating=True)[0].pack()
        with np.load(Path(tmp) / f"run{fastest}" / "checkpoint.npz") as data:
            packed.restore({name: data[name] for name in packed.STATE_FIELDS})
        run_ledger = packed.ledger()
    vib = config.duration
    vib_steps = round(vib / summary["dt_s"])
    rate = summary["sim_time_s"] / summary["wall_time_s"]
    print(f"peachcal: {summary['sim_time_s']:g} sim-s ({config.settle:g} s settling + {vib:g} s "
          f"vibration) in {summary['wall_time_s']:.1f} s wall in the kernel, "
          f"{summary['run_wall_time_s']:.1f} s for the whole call (target <= 10 s), "
          f"{summary['steps']} steps, dt {summary['dt_s']:.3g} s (vibration ~{vib_steps} steps), "
          f"{rate:.0f} sim-s/s, {summary['steps'] / summary['wall_time_s']:.3g} steps/s, "
          f"{1e6 * summary['wall_time_s'] / summary['steps']:.2f} us/step; the fastest of "
          f"{REPEATS_RUN} runs ({wall_times} s)")
    print(f"          CPU time of the whole run_box call (files included; on one core, "
          f"not counting the time this shared machine gave to others): {cpu:.1f} s")
    print(f"          energy ledger over the {vib:g} s of vibration: work in "
          f"{run_ledger['work_in_J']:.4g} J, dissipated {run_ledger['dissipated_J']:.4g} J, "
          f"scheme {run_ledger['scheme_J']:.4g} J, change {run_ledger['change_J']:.4g} J, "
          f"balance {run_ledger['balance_rel']:.2e} of the work")
    final = summary["snapshots"][f"{vib:g}"]
    print("          deformations at the end: " + ", ".join(
        f"{pct} {v['min_mm']:.3f}-{v['max_mm']:.3f} mm" for pct, v in final.items()))
    # the same settled state for both engines, then a common window of vibration
    scene, table = settled_box(config, params)
    n_lower = int(np.sum(table.layer == 1))
    window = 2.0 if args.quick else 10.0
    one_material, ours = step_cost(scene, window)
    ours_rate = window / (one_material * ours.steps)
    mine = overlaps(ours.packed, n_lower)
    ledger = ours.ledger()
    print(f"energy ledger over {window:g} s of vibration from the settled positions "
          f"({ours.steps} steps, {1e6 * one_material:.2f} us/step, fastest of {REPEATS}): work in "
          f"{ledger['work_in_J']:.4g} J, dissipated {ledger['dissipated_J']:.4g} J, scheme "
          f"{ledger['scheme_J']:.4g} J, change {ledger['change_J']:.4g} J, balance "
          f"{ledger['balance_rel']:.2e} of the work")
    per_fruit_cost(config, params, scene.positions, window, one_material)
    if args.no_yade or yade_executable() is None:
        print("no YADE run" if args.no_yade else "yade not installed: no peer figures")
        return
    # 2e-6 s is stable for the stacked pair (explicit limit 2 m_eff/C = 2.9e-6 s) but
    # drifts; 1e-6 s is YADE converged (it agrees with 5e-7 s to 1e-9)
    for dt, label in ((PAPER_DT, "paper's dt"), (2e-6, "stable dt"), (1e-6, "converged dt")):
        span = min(window, 2.0) if dt == PAPER_DT else window
        # YADE's speed at the paper's dt, against which the target ratio is set: the
        # fastest of REPEATS_YADE runs (~1 s of stepping each), as for peachcal's window
        yade_runs = [run_yade(scene, dt, [span], timeout=3600)
                     for _ in range(REPEATS_YADE if dt == PAPER_DT else 1)]
        records, info = min(yade_runs, key=lambda run: run[1]["wall_seconds"])
        theirs = np.array([records[0].get((i, 0, True), np.nan) for i in range(n_lower)]
                          + [records[0].get((i, i + n_lower, False), np.nan)
                             for i in range(n_lower)])
        yade_rate = span / info["wall_seconds"]
        lost = int(np.sum(~np.isfinite(theirs)))
        text = f"{lost} of {2 * n_lower} load-bearing contacts lost"
        if span == window and not lost:
            agreement = np.max(np.abs(mine - theirs) / np.abs(theirs))
            text = f"largest per-contact overlap difference to peachcal after {window:g} s: " \
                   f"{agreement:.2e}"
        fastest = f", fastest of {len(yade_runs)}" if len(yade_runs) > 1 else ""
        print(f"YADE at the {label} ({dt:g} s): {info['steps'] / info['wall_seconds']:.3g} "
              f"steps/s{fastest}, {yade_rate:.3g} sim-s/s; {text}")
        print(f"          ratio peachcal / YADE ({label}): {rate / yade_rate:,.0f}x over the "
              f"whole run, {ours_rate / yade_rate:,.0f}x over the window; 7200 s would take "
              f"YADE {7200 / yade_rate / 3600:.1f} h")
        if dt == PAPER_DT:
            # the cost of a step that the target ratio asks for, against this YADE run
            needed = 1e6 * summary["sim_time_s"] / summary["steps"] / (TARGET_RATIO * yade_rate)
            print(f"          {TARGET_RATIO}x needs peachcal at <= {needed:.2f} us/step over the "
                  f"whole run (it took {1e6 * summary['wall_time_s'] / summary['steps']:.2f})")


if __name__ == "__main__":
    main()
