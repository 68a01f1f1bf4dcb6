"""The packed truck box's outputs against the step: impacts per fruit by layer, the
energy the contacts dissipate and the fruits' deformations at the end (mean per PCT),
with the excitation sampled at the step's rate.

    python benchmarks/bench_truck_steps.py [--trip 60] [--steps 1024,4096,16384,65536]
                                           [--seeds K] [--workers N]

The scene is data/scenes/truck_d4169.yaml (24 packed fruits, level II), settled for
60 s at the scene's step (seed 1), then a ``--trip`` s trip at each step 1/N s with
the level-II signal synthesized at N Hz (``excitation.sample_rate_Hz``: one step per
sample, a new realization of the same profile for each N), and once at 1/4096 s with
the scene's own 1024 Hz signal, whose linear interpolation between samples makes the
wall's velocity jump 1024 times a second (an artefact a smaller step must not be
given). With ``--seeds K`` > 1, every step instead runs K realizations of the signal
(excitation seeds 1..K, synthetic) and the figures are their mean and standard
deviation: one packed box's deformation after a trip is one outcome of a chaotic
motion (an upper fruit rides the one below or sinks into it), so a step is judged by
the spread over realizations, not by one. The realizations run on ``--workers``
processes (default: every core). docs/damage.md, "The energy the contacts dissipate,
against a smaller step", reads the figures. ``--support`` instead samples each trip
64 times a second and prints, over the realizations, where the upper fruits' weight
comes from (the lower fruits, the side walls, their neighbours: the time means of the
vertical forces as shares of the weight), the time-mean overlap between the layers and
the share of time that contact carries no force; ``--wall-mu`` sets the walls'
friction (0: frictionless). Printed, never asserted.
"""

import argparse
import os
import time
import warnings
from concurrent.futures import ProcessPoolExecutor
from dataclasses import replace

import numpy as np

from peachcal.box.build import settled_box
from peachcal.box.damage import damage_tables
from peachcal.box.run import deformations
from peachcal.box.scene import load_scene
from peachcal.dem.run import Simulation
from peachcal.demo import LabPipeline
from peachcal.files import shipped_data_dir
from peachcal.params import as_params


def settled(config, params, steps_per_s):
    """(the box settled for 60 s at the scene's step, seed 1, as a Simulation at
    dt = 1/steps_per_s; its fruit table)."""
    scene, table = settled_box(config, params, seed=1, dt=config.dt, settle=60.0)
    return Simulation(scene, dt=1.0 / steps_per_s), table


def trip(config, params, steps_per_s, seconds):
    """Impacts per fruit by layer, the contacts' and the scheme's dissipation [J], the
    mean deformation per PCT at the end [mm] and the wall time of a trip at
    dt = 1/steps_per_s."""
    sim, table = settled(config, params, steps_per_s)
    start = time.perf_counter()
    sim.run_until(seconds)
    wall = time.perf_counter() - start
    _, _, fruits = damage_tables(sim.packed, sim.episodes(open_too=True), table, config,
                                 params)
    by_layer = fruits.groupby("layer").impacts.mean().to_dict()
    ledger = sim.ledger()
    by_pct = {}
    for row in deformations(sim.packed, table, config, seconds):
        by_pct.setdefault(row["pct"], []).append(row["deformation_mm"])
    mean_pct = {pct: sum(v) / len(v) for pct, v in sorted(by_pct.items())}
    return by_layer, ledger["dissipated_J"], ledger["scheme_J"], mean_pct, wall


def realized(base, steps_per_s, seed):
    """The scene with its signal synthesized at steps_per_s Hz from excitation seed."""
    return replace(base, sample_rate=float(steps_per_s), excitation_seed=seed)


def realization(job):
    """trip() for one (scene, params, steps per second, trip, excitation seed) job."""
    base, params, steps_per_s, seconds, seed = job
    return trip(realized(base, steps_per_s, seed), params, steps_per_s, seconds)


def support(job):
    """(shares of the upper fruits' weight carried by the lower fruits, the walls and the
    neighbours; time-mean overlap between the layers [mm]; share of time that contact
    carries no force) over one trip (the job of :func:`realization`), sampled 64 times
    a second."""
    base, params, steps_per_s, seconds, seed = job
    sim, table = settled(realized(base, steps_per_s, seed), params, steps_per_s)
    p = sim.packed
    upper = np.asarray(table.layer) == 2
    below = np.asarray(table.below)
    layers = [p.slot_of(i, int(below[i])) for i in np.nonzero(below >= 0)[0]]
    shares = np.zeros(3)  # the lower fruits, the walls, the neighbours
    overlap = unloaded = 0.0
    every = max(1, steps_per_s // 64)
    samples = round(seconds * steps_per_s) // every
    for _ in range(samples):
        sim.step(every)
        for c in np.nonzero(p.state)[0]:
            a, b, wall = p.slot_a[c], p.slot_b[c], p.slot_wall[c]
            normal = p.w_normal[b] if wall else \
                (p.pos[a] - p.pos[b]) / np.linalg.norm(p.pos[a] - p.pos[b])
            up = p.fprev[c] * normal[2] + p.shear[c, 2]  # the contact's vertical force on a
            source = 1 if wall else (0 if c in layers else 2)
            shares[source] += up * upper[a] - (0.0 if wall else up * upper[b])
        overlap += np.mean([max(p.overlap(p.slot_a[c], p.slot_b[c], False), 0.0)
                            for c in layers])
        unloaded += np.mean([p.fprev[c] == 0.0 for c in layers])
    weight = p.mass[upper].sum() * np.linalg.norm(p.gravity)
    return shares / samples / weight, overlap / samples * 1e3, unloaded / samples


def over_seeds(job, base, params, steps, seconds, seeds, workers):
    """{steps per second: job's results over excitation seeds 1..seeds}, the jobs
    (:func:`realization`, :func:`support`) run on ``workers`` processes."""
    jobs = [(base, params, n, seconds, k) for n in steps for k in range(1, seeds + 1)]
    with ProcessPoolExecutor(max_workers=workers) as pool:
        results = list(pool.map(job, jobs))
    return {n: results[i * seeds:(i + 1) * seeds] for i, n in enumerate(steps)}


def spread(values, of_mean=False):
    """'mean +- sd' of values, or +- the standard error of the mean."""
    values = np.asarray(values, dtype=float)
    sd = values.std(ddof=1)
    return f"{values.mean():.4g} +- {sd / np.sqrt(len(values)) if of_mean else sd:.2g}"


def weight_support(base, params, steps, seconds, seeds, workers):
    """:func:`support` at every step over excitation seeds 1..seeds: mean +- standard
    error of each figure."""
    print(f"{seconds:g} s level-II trips after 60 s of settling, wall mu {base.wall_mu:g}, "
          f"{seeds} realizations each; mean +- standard error over them")
    for steps_per_s, runs in over_seeds(support, base, params, steps, seconds, seeds,
                                        workers).items():
        carried = ", ".join(f"{name} {spread([r[0][k] for r in runs], True)}" for k, name in
                            enumerate(("lower fruits", "walls", "neighbours")))
        print(f"dt 1/{steps_per_s} s: shares of the upper fruits' weight: {carried}; "
              f"overlap between the layers {spread([r[1] for r in runs], True)} mm, no force "
              f"{spread([r[2] for r in runs], True)} of the time")


def trips_over_seeds(base, params, steps, seconds, seeds, workers):
    """Every step over excitation seeds 1..seeds: mean +- sd of each figure."""
    print(f"{seconds:g} s level-II trips of the packed box after 60 s of settling, seed 1, "
          f"{seeds} realizations of the signal each (excitation seeds 1..{seeds}); "
          f"mean +- sd over them")
    for steps_per_s, runs in over_seeds(realization, base, params, steps, seconds, seeds,
                                        workers).items():
        layers = ", ".join(f"layer {k}: {spread([r[0][k] for r in runs])}"
                           for k in runs[0][0])
        pcts = ", ".join(f"{k} {spread([r[3][k] for r in runs])}" for k in runs[0][3])
        print(f"dt 1/{steps_per_s} s, signal at {steps_per_s} Hz: impacts per fruit {layers}; "
              f"contacts dissipated {spread([r[1] for r in runs])} J; mean deformation [mm] "
              f"{pcts}")


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trip", type=float, default=60.0, help="trip [s]")
    parser.add_argument("--steps", default="1024,4096,16384,65536",
                        help="steps per second, comma-separated")
    parser.add_argument("--seeds", type=int, default=1,
                        help="realizations of the signal per step")
    parser.add_argument("--workers", type=int, default=os.cpu_count())
    parser.add_argument("--support", action="store_true",
                        help="where the upper fruits' weight comes from (see above)")
    parser.add_argument("--wall-mu", type=float, default=None,
                        help="the walls' friction coefficient (default: the scene's)")
    args = parser.parse_args()
    warnings.simplefilter("ignore")
    params = as_params(LabPipeline().params)
    base = load_scene(shipped_data_dir() / "scenes" / "truck_d4169.yaml")
    if args.wall_mu is not None:
        base = replace(base, wall_mu=args.wall_mu)
    steps = [int(x) for x in args.steps.split(",")]
    if args.support:
        weight_support(base, params, steps, args.trip, max(args.seeds, 2), args.workers)
        return
    if args.seeds > 1:
        trips_over_seeds(base, params, steps, args.trip, args.seeds, args.workers)
        return
    runs = [(n, float(n)) for n in steps]
    runs.insert(min(2, len(runs)), (4096, None))
    print(f"{args.trip:g} s level-II trip of the packed box after 60 s of settling, seed 1")
    for steps_per_s, rate in runs:
        config = base if rate is None else replace(base, sample_rate=rate)
        by_layer, dissipated, scheme, mean_pct, wall = trip(config, params, steps_per_s,
                                                            args.trip)
        signal = "the scene's 1024 Hz signal, interpolated" if rate is None else \
            f"signal at {rate:g} Hz"
        layers = ", ".join(f"layer {k}: {v:.0f}" for k, v in by_layer.items())
        pcts = ", ".join(f"{k} {v:.4f}" for k, v in mean_pct.items())
        print(f"dt 1/{steps_per_s} s, {signal}: impacts per fruit {layers}; contacts "
              f"dissipated {dissipated:.3f} J, scheme {scheme:.3f} J; mean deformation "
              f"[mm] {pcts} ({wall:.0f} s)")


if __name__ == "__main__":
    main()
