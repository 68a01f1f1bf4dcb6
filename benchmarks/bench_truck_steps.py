"""The packed truck box's damage outputs against the step: impacts per fruit by layer
and the energy the contacts dissipate, with the excitation sampled at the step's rate.

    python benchmarks/bench_truck_steps.py [--trip 60] [--steps 1024,4096,16384,65536]

The scene is data/scenes/truck_d4169.yaml (24 packed fruits, level II), settled for
60 s at the scene's step (seed 1), then a ``--trip`` s trip at each step 1/N s with
the level-II signal synthesized at N Hz (``excitation.sample_rate_Hz``: one step per
sample, a new realization of the same profile for each N), and once at 1/4096 s with
the scene's own 1024 Hz signal, whose linear interpolation between samples makes the
wall's velocity jump 1024 times a second (an artefact a smaller step must not be
given). docs/damage.md, "The energy the contacts dissipate, against a smaller step",
reads the figures. Printed, never asserted.
"""

import argparse
import time
import warnings
from dataclasses import replace

from peachcal.box.build import settled_box
from peachcal.box.damage import damage_tables
from peachcal.box.scene import load_scene
from peachcal.dem.run import Simulation
from peachcal.demo import LabPipeline
from peachcal.files import shipped_data_dir
from peachcal.params import as_params


def trip(config, params, steps_per_s, seconds):
    """Impacts per fruit by layer, the contacts' and the scheme's dissipation [J] and
    the wall time of a trip at dt = 1/steps_per_s."""
    scene, table = settled_box(config, params, seed=1, dt=config.dt, settle=60.0)
    sim = Simulation(scene, dt=1.0 / steps_per_s)
    start = time.perf_counter()
    sim.run_until(seconds)
    wall = time.perf_counter() - start
    _, _, fruits = damage_tables(sim.packed, sim.episodes(open_too=True), table, config,
                                 params)
    by_layer = fruits.groupby("layer").impacts.mean().to_dict()
    ledger = sim.ledger()
    return by_layer, ledger["dissipated_J"], ledger["scheme_J"], wall


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trip", type=float, default=60.0, help="trip [s]")
    parser.add_argument("--steps", default="1024,4096,16384,65536",
                        help="steps per second, comma-separated")
    args = parser.parse_args()
    warnings.simplefilter("ignore")
    params = as_params(LabPipeline().params)
    base = load_scene(shipped_data_dir() / "scenes" / "truck_d4169.yaml")
    runs = [(n, float(n)) for n in (int(x) for x in args.steps.split(","))]
    runs.insert(min(2, len(runs)), (4096, None))
    print(f"{args.trip:g} s level-II trip of the packed box after 60 s of settling, seed 1")
    for steps_per_s, rate in runs:
        config = base if rate is None else replace(base, sample_rate=rate)
        by_layer, dissipated, scheme, wall = trip(config, params, steps_per_s, args.trip)
        signal = "the scene's 1024 Hz signal, interpolated" if rate is None else \
            f"signal at {rate:g} Hz"
        layers = ", ".join(f"layer {k}: {v:.0f}" for k, v in by_layer.items())
        print(f"dt 1/{steps_per_s} s, {signal}: impacts per fruit {layers}; contacts "
              f"dissipated {dissipated:.3f} J, scheme {scheme:.3f} J ({wall:.0f} s)")


if __name__ == "__main__":
    main()
