"""validate honours the measured file's measured_after_s (like for like, as close-loop);
the demo report's box section is computed from its inputs."""

import copy
import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from peachcal.box.run import run_box
from peachcal.box.scene import load_scene
from peachcal.box.validate import validate
from peachcal.report.demo import box_section, close_loop_section, growth
from tests.population import calibrated_population

DATA = Path(__file__).resolve().parents[1] / "data"
RANGES = ("duration_s,pct,exp_min_mm,exp_max_mm,sim_min_mm,sim_max_mm\n"
          "2,PCT1,0.29,1.16,0.56,0.96\n2,PCT2,0.23,1.22,0.42,0.73\n2,PCT3,0.15,0.87,0.28,0.50\n")


@pytest.fixture(scope="module")
def params():
    return calibrated_population(3, 0.12)


@pytest.fixture(scope="module")
def run(tmp_path_factory, params):
    """A short box run from Python (no run.json): per-fruit Kelvin-Voigt contacts."""
    folder = tmp_path_factory.mktemp("box") / "run"
    config = load_scene(DATA / "scenes" / "pinto2018.yaml")
    config.settle, config.snapshots, config.checkpoint_every = 100.0, [2.0], 1.0
    config.diameters, config.material = "sampled", "per-fruit"
    summary = run_box(params, config, folder, seed=5)
    return folder, summary


def test_measured_after_the_test_compares_like_for_like(run, write):
    folder, _ = run
    assert not (folder / "run.json").exists()  # fruits.csv alone gives the τ
    under_load, _ = validate(folder, write("under_load.csv", RANGES))
    after, _ = validate(folder, write("after.csv", "# measured_after_s: 86400\n" + RANGES))
    # without the metadata: the old behaviour, under load, nothing beside it
    assert under_load["measured_after_s"] == 0.0
    assert "under_load_metrics" not in under_load
    assert under_load["observable"].startswith("the deformation under load")
    assert under_load["metrics"]["PCT1"]["2"]["sim_max_mm"] > 0.1
    # 24 h later a Kelvin-Voigt contact (τ ≈ 37 s) has recovered: nothing remains
    assert after["measured_after_s"] == 86400.0
    assert "86400 s after the test" in after["observable"]
    assert after["retardation_s"] == pytest.approx(37.1, rel=0.2)
    for pct, per in after["metrics"].items():
        m = per["2"]
        assert abs(m["sim_min_mm"]) < 1e-9 and abs(m["sim_max_mm"]) < 1e-9, pct
        assert m["measured_range_covered"] == 0.0 and not m["inside_measured_range"]
    # the paper's comparison is the old numbers
    assert after["under_load_metrics"] == under_load["metrics"]


def test_run_json_params_add_the_second_retardation(run, params, write, tmp_path):
    folder, _ = run
    copy_dir = tmp_path / "run"
    shutil.copytree(folder, copy_dir)
    slow = copy.deepcopy(params)
    slow["dem"]["kn2"] = {"value": 100.0, "stderr": None, "unit": "N/m"}
    slow["dem"]["cn2"] = {"value": 100.0 * 86400, "stderr": None, "unit": "N s/m"}
    (copy_dir / "run.json").write_text(json.dumps({"params": slow}))
    doc, _ = validate(copy_dir, write("after.csv", "# measured_after_s: 86400\n" + RANGES))
    assert doc["retardation_s"] == pytest.approx(86400.0)
    for pct, per in doc["metrics"].items():
        u = doc["under_load_metrics"][pct]["2"]
        assert per["2"]["sim_max_mm"] == pytest.approx(u["sim_max_mm"] * np.exp(-1), rel=1e-6)


def test_validate_cli_echoes_both_comparisons(run, write):
    folder, _ = run
    measured = write("after.csv", "# measured_after_s: 86400\n" + RANGES)
    r = subprocess.run([sys.executable, "-m", "peachcal.cli", "validate", str(folder),
                        "--measured", str(measured)], capture_output=True, text=True,
                       timeout=300)
    assert r.returncode == 0, r.stderr
    assert "observable: what remains 86400 s after the test" in r.stderr
    assert "PCT1 2 s: simulated 0.00-0.00 mm" in r.stderr
    assert "PCT1 2 s under load (the paper's comparison): simulated" in r.stderr
    r = subprocess.run([sys.executable, "-m", "peachcal.cli", "validate", str(folder),
                        "--measured", str(write("plain.csv", RANGES))], capture_output=True,
                       text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert "under load (the paper's comparison)" not in r.stderr


def test_validation_figure_draws_both(run, write):
    from peachcal.report.figures import validation_figure

    folder, _ = run
    doc, _ = validate(folder, write("after.csv", "# measured_after_s: 86400\n" + RANGES))
    fig = validation_figure(doc)
    labels = fig.axes[0].get_legend_handles_labels()[1]
    assert "simulated under load (range)" in labels
    assert any("86400 s after" in label for label in labels)


# ----------------------------------------------------------------- the demo's report


def _box(snapshots, kind="sine", frequency=12.0, amplitude=0.001):
    return {"scene": "pinto2018", "seed": 2018, "steps": 1000, "dt_s": 0.0025,
            "wall_time_s": 12.0, "settle_s": 150.0, "sim_time_s": 150.0 + max(snapshots),
            "excitation": {"kind": kind, "frequency_Hz": frequency, "amplitude_m": amplitude},
            "fruit": {"diameters": "sampled", "material": "per-fruit", "n": 24},
            "permanent_note": "zero: a Kelvin-Voigt contact recovers fully when unloaded",
            "snapshots": {f"{t:g}": {p: {"min_mm": 0.5, "mean_mm": 0.6 + 1e-6 * t,
                                         "max_mm": 0.7, "permanent_max_mm": 0.0}
                                     for p in ("PCT1", "PCT2")} for t in snapshots}}


def _validation(exp_max, after_s=86400.0):
    """A ranges validation document: exp_max {duration: max}, the same for two PCTs."""
    def entry(sim_lo, sim_hi, hi):
        return {"sim_min_mm": sim_lo, "sim_max_mm": sim_hi, "exp_min_mm": 0.2,
                "exp_max_mm": hi, "inside_measured_range": False,
                "measured_range_covered": 0.0, "range_overlap": 0.0}

    metrics = {p: {f"{d:g}": entry(0.0, 0.0, hi) for d, hi in exp_max.items()}
               for p in ("PCT1", "PCT2")}
    doc = {"kind": "ranges", "measured": "/somewhere/measured.csv",
           "measured_after_s": after_s, "metrics": metrics,
           "observable": "what remains after the test"}
    if after_s:
        doc["under_load_metrics"] = {p: {d: entry(0.5, 0.7, m["exp_max_mm"])
                                         for d, m in per.items()}
                                     for p, per in metrics.items()}
    return doc


def test_growth_is_the_trend_over_the_durations():
    assert growth({"PCT1": {3600.0: 0.7, 5400.0: 0.6, 7200.0: 0.9}}) == \
        {"PCT1": pytest.approx(0.2)}
    assert growth({"PCT1": {3600.0: 0.7}}) == {"PCT1": None}


def test_box_section_sentences_follow_the_inputs():
    box = _box([3600.0, 5400.0, 7200.0])
    growing = box_section(box, _validation({3600.0: 1.0, 5400.0: 1.4, 7200.0: 1.8}))
    flat = box_section(box, _validation({3600.0: 1.0, 5400.0: 1.0, 7200.0: 1.01}))
    assert "The measured values (taken 24 h after the test; range midpoints) grow with " \
           "duration (PCT1 +0.40, PCT2 +0.40 mm from 3600 to 7200 s)" in growing
    assert "The measured values (taken 24 h after the test; range midpoints) do not grow" \
           in flat
    assert growing != flat
    # the simulated ones do not grow (0.0072 mm over the run)
    assert "the simulated ones under load (the run's snapshots, mean per contact point) " \
           "do not grow with duration" in growing
    assert "7200 s at 12 Hz, 1 mm" in growing and "snapshots at 3600, 5400 and 7200 s" \
        in growing
    # both columns when the measurement was taken after the test
    assert "simulated, 24 h after [mm]" in growing and "simulated under load [mm]" in growing
    assert "| PCT1 | 3600 | 0.20–1.00 | 0.00–0.00 | no | 0% | 0.50–0.70 | no | 0% |" in growing
    # other inputs, other sentences
    other = box_section(_box([60.0], frequency=8.0, amplitude=0.002),
                        _validation({60.0: 1.0}, after_s=0.0))
    assert "60 s at 8 Hz, 2 mm" in other
    assert "taken under load at the end of the test" in other
    assert "at one duration only (60 s)" in other
    assert "under load [mm]" not in other and "24 h" not in other
    assert "12 Hz" not in other


def test_close_loop_section_says_when_the_measurement_was_taken():
    loop = {"kind": "ranges", "measured": "/x/pinto2018_ranges.csv", "observable": "o",
            "measured_after_s": 3600.0, "durations_s": [3600.0], "calibrate_on_s": [3600.0],
            "held_out_s": [], "before": {"run": "/out/box_run"},
            "effect": {"effects": [], "ambiguous_with": [], "evidence": ["e"]},
            "comparison": [], "after": None}
    text = close_loop_section(loop)
    assert "The box run above (`box_run/`) is the before run" in text
    assert "taken 1 h after the test (`pinto2018_ranges.csv`)" in text
    assert "nothing was added" in text
