"""Detection power of the diagnosis: how long must a creep test be to see a
flow of a given size, and how large must a box's permanent deformation be to be
traced to viscous flow.

    python benchmarks/bench_detection.py [--replicates 20]

Creep: Burgers specimens (k = 1044 N/m, b = 38750 N s/m, the paper's 2.5 N step,
10 Hz, no baseline or recovery: the shipped files' form), flow size = flow over
300 s as a share of F/k, seeded replicates; printed: the share in which
viscous-flow is named. Box: a 2 x 2 x 2 box of the paper's fruit (600/900/1200 s at
12 Hz), truth with a flow dashpot c_flow on every fruit, measured 24 h later with
three replicates of white gauge noise; printed: the share in which the box trace
names viscous-flow, and for no flow the false-alarm share. All data synthetic
(peachcal.synthetic), seeds 0..replicates-1. Wall times are printed, not asserted.
"""

import argparse
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np

from peachcal.lab.detection import flow_detection_power

ROOT = Path(__file__).resolve().parents[1]


def creep_power(replicates):
    start = time.perf_counter()
    table = flow_detection_power([0.0025, 0.005, 0.01, 0.02, 0.04], [100, 200, 300, 600],
                                 [2e-6, 1e-5], replicates=replicates)
    wall = time.perf_counter() - start
    for noise, part in table.groupby("noise_m"):
        grid = part.pivot(index="flow_share", columns="duration_s", values="named")
        print(f"\ncreep: share of {replicates} replicates with viscous-flow named, "
              f"noise {noise * 1e6:g} um (rows: flow over 300 s / (F/k); columns: test "
              "length [s])")
        print(grid.to_string(float_format=lambda v: f"{v:.2f}"))
    print(f"({len(table) * replicates} diagnoses in {wall:.0f} s)")


def box_power(replicates):
    from peachcal.box.measured import with_position
    from peachcal.box.observable import observable
    from peachcal.box.run import run_box
    from peachcal.box.scene import load_scene
    from peachcal.box.synthetic import noisy_box_measurements
    from peachcal.box.trace import trace
    from peachcal.calibrate import calibrate_dem, dem_sections
    from peachcal.lab.documents import creep_document
    from peachcal.lab.fit import fit_creep
    from peachcal.lab.synthetic import creep_test

    fit = fit_creep(creep_test({"k": 1044.0, "b": 38750.0}, seed=0), "kv")
    params = {"creep": creep_document([fit]),
              "fruit": {"density": {"value": 1032.0, "stderr": None, "unit": "kg/m^3"}}}
    params.update(dem_sections(calibrate_dem(params), params))
    config = load_scene(ROOT / "data" / "scenes" / "pinto2018.yaml")
    config.columns = config.rows = 2
    config.snapshots, config.settle, config.checkpoint_every = [600.0, 900.0, 1200.0], 100.0, 600.0
    noises = (0.05, 0.1, 0.2)
    start = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        run_box(params, config, Path(tmp) / "kv")
        kv = observable(Path(tmp) / "kv", params, 86400.0)
        print(f"\nbox: share of {replicates} noise replicates traced to viscous-flow "
              "(measured 24 h after; c_flow = none: the false-alarm share)")
        print("c_flow [N s/m]  permanent PCT1 at 1200 s [mm]  " +
              "  ".join(f"noise {n:g} mm" for n in noises))
        for c_flow in (None, 4e7, 2e7, 1e7, 5e6):
            truth = params if c_flow is None else {
                **params, "dem": {**params["dem"], "c_flow": {"value": c_flow, "unit": "N s/m"}}}
            run_box(truth, config, Path(tmp) / "truth")
            seen = observable(Path(tmp) / "truth", truth, 86400.0)
            seen = with_position(seen)
            pct1 = seen[(seen.pct == "PCT1") & (seen.snapshot_s == 1200.0)].deformation_mm.mean()
            shares = []
            for noise in noises:
                named = 0
                for seed in range(replicates):
                    frame = noisy_box_measurements(seen, noise=noise, seed=seed)
                    named += trace("per-fruit", frame, kv, measured_after_s=86400.0,
                                   retardation_s=40.0)["effects"] == ["viscous-flow"]
                shares.append(named / replicates)
            print(f"{'none' if c_flow is None else f'{c_flow:.0e}':>14}  {pct1:29.3f}  "
                  + "  ".join(f"{s:13.2f}" for s in shares))
    print(f"({time.perf_counter() - start:.0f} s)")


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--replicates", type=int, default=20)
    args = parser.parse_args()
    warnings.simplefilter("ignore")
    np.seterr(all="ignore")
    creep_power(args.replicates)
    box_power(max(args.replicates, 100))


if __name__ == "__main__":
    main()
