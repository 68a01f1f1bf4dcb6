"""A 2 h truck trip of the packed 24-fruit box at ASTM D4169 level II: peachcal's wall
time, and YADE's throughput on the same box.

    python benchmarks/bench_truck.py [--quick] [--no-yade]

Pipeline on the shipped data (LabPipeline: fit-creep, fit-friction, calibrate-dem),
then simulate-box on data/scenes/truck_d4169.yaml (packed, ks = 2/7 kn, Coulomb
friction at the measured mu, content to 200 Hz, one step per excitation sample): the
wall time of the 7200 s trip (target <= 2 min on one core) and of the whole run
(settling included), us per step, contacts per step, the synthesized Grms and PSD
deviation, the energy ledger's balance, the impacts. Against YADE 2023.02a, in this
run on one thread, the same packed box from the same settled state at a YADE-stable
step (2e-6 s; the explicit dashpot's limit 2 m_eff/C is 2.9e-6 s) for a window of
simulated time: YADE's runner drives walls with sines only, so its table moves with
the sine of the same Grms at 12 Hz (its cost per step does not depend on the
motion). --quick: a 600 s trip and a shorter YADE window. Printed, never asserted.
"""

import argparse
import tempfile
import time
import warnings
from dataclasses import replace
from pathlib import Path

import numpy as np

from peachcal.box.build import settled_box
from peachcal.box.run import run_box
from peachcal.box.scene import load_scene
from peachcal.dem.run import Simulation
from peachcal.dem.yade import run_yade, yade_executable
from peachcal.demo import LabPipeline
from peachcal.files import shipped_data_dir
from peachcal.transport.profiles import sine_amplitude

YADE_DT = 2e-6


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--no-yade", action="store_true")
    args = parser.parse_args()
    warnings.simplefilter("ignore")
    params = LabPipeline().params
    config = load_scene(shipped_data_dir() / "scenes" / "truck_d4169.yaml")
    trip = 600.0 if args.quick else 7200.0
    config = replace(config, snapshots=[trip / 2, trip])
    with tempfile.TemporaryDirectory() as tmp:
        start = time.process_time()
        summary = run_box(params, config, Path(tmp) / "run", seed=1)
        cpu = time.process_time() - start
    steps = summary["steps"]
    dt = summary["dt_s"]
    trip_steps = round(trip / dt)
    per_step = summary["wall_time_s"] / steps
    trip_wall = summary["wall_time_s"] - summary["settle_wall_time_s"]
    z = summary["excitation"]["axes"]["z"]
    energy, damage = summary["energy"], summary["damage"]
    print(f"peachcal: {trip:g} s trip at level II ({z['grms_g']:.3f} Grms synthesized, target "
          f"{summary['excitation']['target_grms_g']:.3f}; PSD within "
          f"{z['psd_max_deviation_dB']:.2f} dB over {summary['excitation']['checked_band_Hz']} Hz)")
    print(f"          {steps} steps of {dt:.4g} s ({config.settle:g} s settling + the trip), "
          f"{summary['wall_time_s']:.1f} s in the kernel, {cpu:.1f} s CPU for the whole run "
          f"(synthesis, checks and files included); {1e6 * per_step:.2f} us/step")
    print(f"          the trip alone: {trip_wall:.1f} s in the kernel ({trip_wall / 60:.2f} min; "
          f"target <= 2 min for 7200 s), {1e6 * trip_wall / trip_steps:.2f} us/step, "
          f"{trip / trip_wall:.0f} sim-s/s")
    print(f"          energy: work in {energy['work_in_J']:.4g} J, dissipated "
          f"{energy['dissipated_J']:.4g} J, scheme {energy['scheme_J']:.4g} J, change "
          f"{energy['change_J']:.4g} J, balance {energy['balance_rel']:.2e}")
    print(f"          damage: {damage['impacts']} impacts in {damage['episodes']} contact "
          f"episodes; by layer: " + ", ".join(
              f"layer {k} {v['impacts_mean']:.0f} impacts/fruit, damage index "
              f"{v['damage_index_mean']:.2f}" for k, v in damage["by_layer"].items()))
    # contacts per step and the cost of a step from the settled state, and YADE there
    scene, _ = settled_box(config, params, seed=1, dt=config.dt)
    window = 1.0 if args.quick else 4.0
    ours = Simulation(scene, dt=config.dt)
    contacts = []
    while ours.time < window - 1e-9:
        ours.run_until(min(ours.time + 0.05, window))
        contacts.append(int(np.sum(ours.packed.fprev > 0)))
    ours_rate = window / ours.wall_time
    print(f"          from the settled state: {np.mean(contacts):.0f} contacts carrying force "
          f"per step (of {len(ours.packed.slot_a)} slots), {1e6 * ours.wall_time / ours.steps:.2f} "
          f"us/step over {window:g} s, {ours.packed.counters[1] / ours.packed.counters[0]:.1f} "
          f"CG iterations and {ours.packed.counters[2] / ours.packed.counters[0]:.2f} solves "
          f"per step")
    if args.no_yade or yade_executable() is None:
        print("no YADE run" if args.no_yade else "yade not installed: no peer figures")
        return
    amplitude = sine_amplitude(z["grms_g"], 12.0)
    for wall in scene.walls:
        wall.kind, wall.amplitude, wall.frequency, wall.feed = "sine", (0, 0, amplitude), 12.0, \
            None
    span = 0.2 if args.quick else 1.0
    _, info = run_yade(scene, YADE_DT, [span], timeout=3600)
    yade_rate = span / info["wall_seconds"]
    print(f"YADE at {YADE_DT:g} s (stable), the same packed box on a {z['grms_g']:.2f} Grms sine: "
          f"{info['steps'] / info['wall_seconds']:.3g} steps/s, {yade_rate:.3g} sim-s/s; the "
          f"{trip:g} s trip would take it {trip / yade_rate / 3600:.1f} h")
    print(f"          ratio peachcal / YADE: {trip / trip_wall / yade_rate:,.0f}x over the trip, "
          f"{ours_rate / yade_rate:,.0f}x over the window")


if __name__ == "__main__":
    main()
