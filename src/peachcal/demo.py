"""``peachcal demo``: the whole pipeline on the shipped data, into one folder with
params.yaml, figures and report.md.

Every shipped creep specimen fitted with the paper's KV model and its residual
diagnosed, the shear-box friction fit, the DEM creep test calibrated against the
population fit, one params.yaml, the 7200 s box run with snapshots and its
validation against the paper's ranges, and the close-loop on the paper's
measurement (close_loop/: the residual traced to viscous flow, the flow added,
calibrated on 60 and 90 min and checked on 120 min), and a small ensemble of the box
(ensemble/: per-fruit materials and diameters drawn per replicate, the bands beside
the paper's ranges).
"""

import os
from pathlib import Path

from peachcal.box.close_loop import close_loop
from peachcal.box.ensemble import run_ensemble
from peachcal.box.run import run_box
from peachcal.box.scene import load_scene
from peachcal.box.validate import validate
from peachcal.calibrate import calibrate_dem, dem_sections
from peachcal.errors import InputError
from peachcal.files import dump_yaml, shipped_data_dir, write_atomic
from peachcal.lab.diagnose import diagnose_creep
from peachcal.lab.documents import creep_document, friction_document, fruit_section
from peachcal.lab.fit import fit_creep, fit_friction
from peachcal.lab.load import read_creep_csv, read_friction_csv
from peachcal.params import merge_params
from peachcal.report import figures
from peachcal.report.demo import (
    box_section,
    close_loop_section,
    ensemble_section,
    lab_section,
    truck_section,
)
from peachcal.report.files import box_run_figures, close_loop_files, ensemble_figures

__all__ = ["ENSEMBLE_REPLICATES", "TRUCK_TRIP_S", "LabPipeline", "run_demo"]

#: replicates of the demo's ensemble: enough for bands, few enough for the demo to stay
#: near 3 minutes on 2 cores (each replicate is the scene's whole run)
ENSEMBLE_REPLICATES = 8
#: the demo's truck trip [s] after its settling [s] (benchmarks/bench_truck.py runs 2 h)
TRUCK_TRIP_S = 300.0
TRUCK_SETTLE_S = 60.0


class LabPipeline:
    """The lab stage on a data folder: the creep tests and their KV fits, the friction
    fit, and params (creep, friction, fruit, dem, calibration sections)."""

    def __init__(self, data_dir=None):
        data = Path(data_dir) if data_dir is not None else shipped_data_dir()
        creep_files = sorted((data / "creep").glob("*.csv"))
        friction_files = sorted((data / "friction").glob("*.csv"))
        if not creep_files or not friction_files:
            raise InputError("no creep or friction CSV files in the data folder", file=data)
        self.data = data
        self.tests = [read_creep_csv(f) for f in creep_files]
        self.creep_fits = []
        for test in self.tests:
            fit = fit_creep(test, "kv")
            fit.diagnosis, _ = diagnose_creep(test, fit)
            self.creep_fits.append(fit)
        self.friction_fit = fit_friction([read_friction_csv(f) for f in friction_files])
        self.params = {"creep": creep_document(self.creep_fits),
                       "friction": friction_document(self.friction_fit),
                       "fruit": fruit_section(self.tests)}
        self.calibration = calibrate_dem(self.params)
        self.params.update(dem_sections(self.calibration, self.params))


def run_demo(out_dir, data_dir=None):
    """Run the pipeline on the shipped data and write the demo folder; returns a summary."""
    out_dir = Path(out_dir)
    if out_dir.exists() and not out_dir.is_dir():
        raise InputError("names a file, expected a folder", file=out_dir)
    lab = LabPipeline(data_dir)
    data, params, calibration = lab.data, lab.params, lab.calibration
    creep_fits, friction_fit = lab.creep_fits, lab.friction_fit
    creep_doc, friction_doc = params["creep"], params["friction"]
    files = {
        "creep_fit.png": figures.figure_bytes(figures.creep_figure(creep_fits),
                                               "creep_fit.png"),
        "friction_fit.png": figures.figure_bytes(figures.friction_figure(friction_fit),
                                                  "friction_fit.png"),
        "dem_calibration.png": figures.figure_bytes(figures.calibration_figure(calibration),
                                                     "dem_calibration.png"),
        "report.md": lab_section(creep_doc, friction_doc, params["calibration"], params["dem"],
                                 data),
    }
    out_dir.mkdir(parents=True, exist_ok=True)
    # the box: the paper's scene with per-fruit materials and sampled diameters (the
    # measured spread is biological), 7200 s, then validation against the ranges
    config = load_scene(data / "scenes" / "pinto2018.yaml")
    config.diameters, config.material = "sampled", "per-fruit"
    box = run_box(params, config, out_dir / "box_run", seed=2018, render=box_run_figures)
    validation, _ranges = validate(out_dir / "box_run", data / "box" / "pinto2018_ranges.csv")
    files["validation.png"] = figures.figure_bytes(figures.validation_figure(validation),
                                                    "validation.png")
    files["validation.yaml"] = dump_yaml(validation)
    files["report.md"] += box_section(box, validation)
    # close the loop on the paper's measurement, reusing the box run as the before run
    loop = close_loop(params, data / "box" / "pinto2018_ranges.csv", config,
                      out_dir / "close_loop", seed=2018, before_run=out_dir / "box_run",
                      render=close_loop_files, render_run=box_run_figures)
    files["report.md"] += close_loop_section(loop)
    # variability: a small ensemble of the box, its bands against the paper's ranges at
    # every measured duration
    ensemble = run_ensemble(params, config, out_dir / "ensemble", replicates=ENSEMBLE_REPLICATES,
                            seed=2018, vary=("population", "diameters"),
                            workers=os.cpu_count() or 1, render=ensemble_figures)
    ens_validation, _ = validate(out_dir / "ensemble", data / "box" / "pinto2018_ranges.csv")
    files["report.md"] += ensemble_section(ensemble, ens_validation)
    # transport: the same fruits packed, on a truck (ASTM D4169 level II), a short trip
    truck_config = load_scene(data / "scenes" / "truck_d4169.yaml")
    truck_config.settle, truck_config.snapshots = TRUCK_SETTLE_S, [TRUCK_TRIP_S]
    truck = run_box(params, truck_config, out_dir / "truck_run", seed=2018,
                    render=box_run_figures)
    files["report.md"] += truck_section(truck)
    # a fresh document each run: the demo never merges into an older one
    files = {"params.yaml": dump_yaml(merge_params(None, params)), **files}
    for name, payload in files.items():
        write_atomic(out_dir / name, payload)
    return {"out": str(out_dir), "files": list(files),
            "folders": ["box_run", "close_loop", "ensemble", "truck_run"],
            "creep": {"model": creep_doc["model"],
                      "parameters": creep_doc["parameters"],
                      "structured_specimens": creep_doc["diagnosis"]["structured_specimens"]},
            "friction": {"mu": friction_doc["parameters"]["mu"]},
            "calibration": {k: params["calibration"][k] for k in
                            ("iterations", "rmse_rel_initial", "rmse_rel", "converged")},
            "box": {"wall_time_s": box["wall_time_s"], "steps": box["steps"],
                    "snapshots": box["snapshots"]},
            "close_loop": {"effects": loop["effect"]["effects"],
                           "c_flow": loop["effect"].get("added", {}).get("c_flow"),
                           "before": {k: loop["before"][k] for k in ("calibration", "held_out")},
                           "after": None if loop["after"] is None else
                           {k: loop["after"][k] for k in ("calibration", "held_out")},
                           "wall_time_s": loop["wall_time_s"]},
            "ensemble": {"replicates": ensemble["completed"],
                         "wall_time_s": ensemble["wall_time_s"],
                         "coverage_under_load": ens_validation["ensemble"].get(
                             "under_load", ens_validation["ensemble"])["coverage_mean"]},
            "truck": {"trip_s": TRUCK_TRIP_S, "wall_time_s": truck["wall_time_s"],
                      "grms_g": truck["excitation"]["axes"]["z"]["grms_g"],
                      "impacts": truck["damage"]["impacts"]}}
