"""The paper's box, 7200 s of 12 Hz vibration: peachcal's wall time, and YADE's.

    python benchmarks/bench_box.py [--quick] [--no-yade]

Pipeline on the shipped data (fit-creep on all specimens, fit-friction,
calibrate-dem), then simulate-box on data/scenes/pinto2018.yaml, twice: prints the
faster run's wall time in the DEM kernel and of the whole call, files included (target
<= 10 s on one core), steps, dt, simulated seconds per wall second and the cost of a
step [us], and the CPU time of the call (the wall time of a shared machine includes
what it gave to others); then the cost of a step over a window with
one material and with per-fruit materials drawn from the creep population (target:
no dearer), and the kernel's cost of a step before its split into phases (the engine of
commit BEFORE_SPLIT, read from the repository's history) beside today's, with whether
the two end bit for bit in the same place. The whole `peachcal simulate-box` command
(a new process: start-up, imports, the run, its files and figures) is timed once.
Against YADE 2023.02a, same scene from the same settled state, measured in this run
on one thread: its throughput at the paper's dt (8e-6 s, the fastest of 3 runs), at a
stable dt (2e-6 s) and at a converged one (1e-6 s), the ratios (target: the whole
command >= 1000x YADE at the paper's dt; and the cost of a step that needs), and the per-fruit
overlap agreement with YADE over a common window (default 10 s; target within 2 %).
The window's cost of a step is the fastest of 5 runs of it. Also the energy
ledger (docs/dem.md, "Energy ledger") over the common window: peachcal's own run of
it from the settled state, as run_box keeps no ledger in its summary. --quick shortens
the vibration to 600 s and the windows; --no-yade skips the YADE runs.
Printed, never asserted.
"""

import argparse
import importlib.util
import json
import math
import subprocess
import sys
import tempfile
import time
import warnings
from dataclasses import replace
from pathlib import Path

import numpy as np
import yaml

from peachcal import paper
from peachcal.box.build import build_box, settled_box
from peachcal.box.run import run_box
from peachcal.box.scene import load_scene
from peachcal.dem import kernels
from peachcal.dem.run import Simulation
from peachcal.dem.yade import run_yade, yade_executable
from peachcal.demo import LabPipeline
from peachcal.errors import InputError
from peachcal.files import shipped_data_dir

PAPER_DT = paper.DT_YADE  # the paper ran YADE at this step [s]
TARGET_RATIO = 1000  # the target against YADE at the paper's dt, for the whole command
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


#: the last commit whose step was one function (dem/kernels.py's advance, before its
#: phases and the slots made as pairs come near)
BEFORE_SPLIT = "42f1d6a"


def engine_before_split():
    """The kernels module of BEFORE_SPLIT, read from the repository's history, or None
    outside a git clone."""
    root = Path(__file__).resolve().parents[1]
    try:
        source = subprocess.run(
            ["git", "-C", str(root), "show", f"{BEFORE_SPLIT}:src/peachcal/dem/kernels.py"],
            capture_output=True, text=True, check=True).stdout
    except (OSError, subprocess.CalledProcessError):
        return None
    path = Path(tempfile.mkdtemp()) / "kernels_before_split.py"
    path.write_text(source)
    spec = importlib.util.spec_from_file_location("kernels_before_split", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def dense_inputs(old, packed):
    """The old engine's inputs for the state of ``packed``: one slot per pair of spheres
    and per sphere and wall, in the order of the keys."""
    n, n_w = len(packed.radius), len(packed.w_kind)
    pairs = [(i, j, 0) for i in range(n) for j in range(i + 1, n)]
    pairs += [(i, j, 1) for i in range(n) for j in range(n_w)]
    a, b, wall = (np.array(column, np.int64) for column in zip(*pairs, strict=True))
    field = lambda name: packed.by_key(name).copy()  # noqa: E731
    bodies, walls, laws = (type(group)(*(np.array(x) for x in group))
                           for group in packed.kernel_inputs[:3])
    return (old.Bodies(*bodies), old.Walls(*walls), old.Laws(*laws),
            old.Slots(a, b, wall, field("state"), field("shear"), field("delta2"),
                      field("dflow"), field("fprev")),
            old.Clock(packed.time.copy(), packed.gravity.copy(), packed.u_prev.copy(),
                      packed.energy.copy(), packed.counters.copy()),
            old.Damage(field("dissipated"), field("apart"), field("episode"),
                       np.zeros((len(pairs) + 4096, 7)), np.zeros(1, np.int64)))


def split_costs(scene, window):
    """The kernel's cost of a step before the split (BEFORE_SPLIT) and now, over the same
    window from the same state, calls of 2000 steps, the fastest of REPEATS runs each,
    the two interleaved; and whether they end in the same positions, bit for bit."""
    old = engine_before_split()
    if old is None:
        return None
    best = {"before": math.inf, "now": math.inf}
    ends = {}
    for _ in range(REPEATS):
        for engine in best:
            sim = Simulation(scene)
            steps = math.floor(window / sim.dt)
            inputs = dense_inputs(old, sim.packed) if engine == "before" else None
            start = time.perf_counter()
            done = 0
            while done < steps:
                k = min(2000, steps - done)
                if engine == "before":
                    old.advance(k, sim.dt, *inputs)
                    inputs[5].n_events[0] = 0  # the episodes are not wanted here
                else:
                    kernels.advance(k, sim.dt, *sim.packed.kernel_inputs)
                    sim.packed.n_events[0] = 0
                done += k
            best[engine] = min(best[engine], (time.perf_counter() - start) / steps)
            ends[engine] = inputs[0].pos.copy() if engine == "before" else sim.packed.pos.copy()
    return best["before"], best["now"], np.array_equal(ends["before"], ends["now"])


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


def command_wall_time(params, folder):
    """Wall seconds of the whole ``peachcal simulate-box`` command on the paper's scene (a
    new process: start-up, imports, the kernels' cache, the run, its files and figures)."""
    params_file = Path(folder) / "params.yaml"
    params_file.write_text(yaml.safe_dump(json.loads(json.dumps(params, default=float))))
    start = time.perf_counter()
    subprocess.run([sys.executable, "-m", "peachcal.cli", "simulate-box", str(params_file),
                    "--out", str(Path(folder) / "command_run"), "--quiet"], check=True,
                   capture_output=True)
    return time.perf_counter() - start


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
        command = command_wall_time(params, tmp) if not args.quick else None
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
    split = split_costs(scene, window)
    if split is None:
        print("the engine before the split: not in this folder's history (a git clone has it)")
    else:
        before, now, same = split
        print(f"the kernel before the split ({BEFORE_SPLIT}, one function) and now, over the "
              f"same {window:g} s: {1e6 * before:.2f} and {1e6 * now:.2f} us/step "
              f"({now / before:.2f}x), fastest of {REPEATS}; the same end positions bit for "
              f"bit: {same}")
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
            if command is not None:
                print(f"          the whole simulate-box command took {command:.1f} s: "
                      f"{summary['sim_time_s'] / command / yade_rate:,.0f}x YADE at the "
                      f"paper's dt (target >= {TARGET_RATIO}x)")


if __name__ == "__main__":
    main()
