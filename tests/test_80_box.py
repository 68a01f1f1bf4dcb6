"""simulate-box and validate: scenes, physics limits, resume, metrics."""

import json
import math
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pandas as pd
import pytest

from peachcal import paper
from peachcal.box.build import build_box
from peachcal.box.observable import retardation_times
from peachcal.box.run import run_box
from peachcal.box.scene import load_scene
from peachcal.box.validate import validate
from peachcal.errors import InputError
from tests.population import calibrated_population

G = 9.80665


@pytest.fixture(scope="module")
def params():
    """A calibrated params document from five synthetic specimens (a population)."""
    return calibrated_population(3, 0.12)


@pytest.fixture
def scene_file(data_dir):
    return data_dir / "scenes" / "pinto2018.yaml"


def _short(config, settle=200.0, snapshots=(5.0,), every=2.5):
    config.settle, config.snapshots, config.checkpoint_every = settle, list(snapshots), every
    return config


def test_shipped_scene_loads_with_its_assumptions(scene_file):
    c = load_scene(scene_file)
    assert (c.columns, c.rows, c.layers) == (3, 4, 2)
    assert c.frequency == 12.0 and c.amplitude == 0.001 and c.snapshots == [3600, 5400, 7200]
    for key in ("box_inner_size", "arrangement", "tangential_terms", "density", "settling"):
        assert key in c.assumptions


@pytest.mark.parametrize(("change", "key"), [
    ("fruit:\n  diameter_mean_m: -0.05\n", "fruit.diameter_mean_m"),
    ("fruit:\n  diameters: random\n", "fruit.diameters"),
    ("run:\n  snapshots_s: [7200, 3600]\n", "run.snapshots_s"),
    ("excitation:\n  kind: trace\n", "excitation.trace_csv"),
    ("box:\n  layout: {columns: 0}\n", "box.layout.columns"),
    ("lid: {}\n", "lid"),
])
def test_scene_errors_name_the_key(write, change, key):
    with pytest.raises(InputError) as info:
        load_scene(write("scene.yaml", change))
    assert info.value.key == key


def test_per_fruit_material_needs_a_population(scene_file, params):
    config = load_scene(scene_file)
    config.material = "per-fruit"
    single = {k: v for k, v in params.items() if k != "creep"}
    with pytest.raises(InputError, match="population"):
        build_box(config, single)


def _static_expected(params, config):
    kn = params["dem"]["kn"]["value"]
    m = params["dem"]["density"]["value"] * math.pi / 6 * config.diameter_mean**3
    share_wall = (1 / kn) / (1 / kn + 1 / config.wall_kn)
    return {"PCT1": 2 * m * G / (kn * config.wall_kn / (kn + config.wall_kn)) * share_wall,
            "PCT2": m * G / (kn / 2) / 2, "PCT3": m * G / (kn / 2) / 2}


def test_static_limit_is_load_over_k(tmp_path, params, scene_file):
    config = _short(load_scene(scene_file), settle=900.0, snapshots=(1.0,), every=100.0)
    config.excitation = "none"
    # no excitation and bodies placed touching: a long step is accurate (creep error
    # ~0.18 dt / t_rel) and ~20 retardation times settle the column to < 1e-5
    run_box(params, config, tmp_path, dt=0.02)
    frame = pd.read_csv(tmp_path / "deformations.csv")
    for pct, expected in _static_expected(params, config).items():
        got = frame[frame.pct == pct].deformation_mm.to_numpy() / 1e3
        np.testing.assert_allclose(got, expected, rtol=1e-4)
    assert (frame.permanent_mm == 0).all()
    # fruits.csv carries its units in the names; a folder without them is refused
    fruits = pd.read_csv(tmp_path / "fruits.csv")
    assert list(fruits.columns) == ["layer", "row", "col", "position", "diameter_m", "kn_N_m",
                                    "cn_N_s_m", "c_flow_N_s_m", "below"]
    tau = retardation_times(tmp_path, params)
    assert tau[1] == pytest.approx(fruits.cn_N_s_m[0] / fruits.kn_N_m[0])
    fruits.rename(columns={"kn_N_m": "kn", "cn_N_s_m": "cn"}).to_csv(tmp_path / "fruits.csv")
    with pytest.raises(InputError, match="kn_N_m"):
        retardation_times(tmp_path, params)


def test_symmetric_layout_gives_symmetric_deformations(tmp_path, params, scene_file):
    run_box(params, _short(load_scene(scene_file)), tmp_path)
    frame = pd.read_csv(tmp_path / "deformations.csv")
    for _, group in frame.groupby("pct"):
        assert np.ptp(group.deformation_mm) < 1e-6 * group.deformation_mm.mean()
    # after 205 s (about 5 retardation times) within 2 % of the static value, below it
    expected = _static_expected(params, load_scene(scene_file))
    for pct, value in expected.items():
        got = frame[frame.pct == pct].deformation_mm.mean() / 1e3
        assert 0.98 * value < got < value


def test_same_seed_same_result_and_per_fruit_spread(tmp_path, params, scene_file):
    def run(seed, folder):
        config = _short(load_scene(scene_file), settle=100.0, snapshots=(2.0,), every=1.0)
        config.diameters, config.material = "sampled", "per-fruit"
        summary = run_box(params, config, tmp_path / folder, seed=seed)
        return pd.read_csv(tmp_path / folder / "deformations.csv"), summary

    a, _ = run(7, "a")
    b, _ = run(7, "b")
    c, _ = run(8, "c")
    pd.testing.assert_frame_equal(a, b)
    assert not np.allclose(a.deformation_mm, c.deformation_mm)
    assert a[a.pct == "PCT1"].deformation_mm.std() > 0.01  # biological spread [mm]


def test_trace_excitation_matches_the_sine_it_records(tmp_path, params, scene_file):
    t = np.arange(0, 2.0 + 1e-9, 1 / 2000)
    accel = -(2 * math.pi * 12) ** 2 * 1e-3 * np.sin(2 * math.pi * 12 * t)
    trace = tmp_path / "table.csv"
    pd.DataFrame({"time_s": t, "accel_m_s2": accel}).to_csv(trace, index=False)
    results = {}
    for kind in ("sine", "trace"):
        config = _short(load_scene(scene_file), settle=50.0, snapshots=(4.0,), every=2.0)
        config.excitation, config.trace_csv = kind, str(trace)
        run_box(params, config, tmp_path / kind)
        results[kind] = pd.read_csv(tmp_path / kind / "deformations.csv").deformation_mm
    np.testing.assert_allclose(results["trace"], results["sine"], rtol=1e-3)


def _cli(*args, **kwargs):
    return subprocess.run([sys.executable, "-m", "peachcal.cli", *map(str, args)],
                          capture_output=True, text=True, timeout=600, **kwargs)


def _write_params(tmp_path, params):
    from peachcal.files import dump_yaml

    path = tmp_path / "params.yaml"
    path.write_text(dump_yaml(params))
    return path


def test_resume_after_a_kill_gives_the_uninterrupted_result(tmp_path, params, scene_file):
    p = _write_params(tmp_path, params)
    scene = tmp_path / "scene.yaml"
    scene.write_text(scene_file.read_text().replace("checkpoint_every_s: 600.0",
                                                    "checkpoint_every_s: 5.0"))
    args = ["simulate-box", p, "--scene", scene, "--settle", "20", "--snapshots", "40,80",
            "--quiet"]
    assert _cli(*args, "--out", tmp_path / "whole").returncode == 0
    proc = subprocess.Popen([sys.executable, "-m", "peachcal.cli", *map(str, args), "--out",
                             str(tmp_path / "killed")], stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    checkpoint = tmp_path / "killed" / "checkpoint.npz"
    deadline = time.time() + 120
    while time.time() < deadline and proc.poll() is None:
        if checkpoint.exists() and checkpoint.stat().st_mtime > 0:
            meta = json.loads(str(np.load(checkpoint)["meta"]))
            if meta["phase"] == "vibrate" and meta["time_s"] > 30:
                break
        time.sleep(0.05)
    assert proc.poll() is None, "the run ended before it could be killed"
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    assert not (tmp_path / "killed" / "deformations.csv").exists()
    r = _cli("simulate-box", "--resume", tmp_path / "killed", "--quiet")
    assert r.returncode == 0, r.stderr
    whole = pd.read_csv(tmp_path / "whole" / "deformations.csv")
    resumed = pd.read_csv(tmp_path / "killed" / "deformations.csv")
    pd.testing.assert_frame_equal(whole, resumed)


def _fake_run(folder, values, permanent=0.0):
    rows = [{"snapshot_s": 3600.0, "fruit_id": i + 1, "layer": 1, "row": i // 3 + 1,
             "col": i % 3 + 1, "pct": "PCT1", "deformation_mm": v, "permanent_mm": permanent}
            for i, v in enumerate(values)]
    folder.mkdir()
    pd.DataFrame(rows).to_csv(folder / "deformations.csv", index=False)
    # a Kelvin-Voigt contact of the paper's retardation time (37.1 s) on every fruit
    pd.DataFrame({"kn_N_m": [1044.0] * len(values), "cn_N_s_m": [38750.0] * len(values)}).to_csv(
        folder / "fruits.csv", index=False)


def test_validate_metrics_by_hand(tmp_path):
    sim = [0.50, 0.60, 0.70, 0.80]
    exp = [0.45, 0.95, 0.70, 0.30]  # diffs: +0.05, -0.35, 0, +0.50
    run = tmp_path / "run"
    _fake_run(run, sim + [0.5] * 8)
    measured = tmp_path / "measured.csv"
    lines = ["duration_s,pct,layer,position,deformation_mm,replicate"]
    for i, v in enumerate(exp):
        lines += [f"3600,PCT1,1,{i + 1},{v - 0.01},1", f"3600,PCT1,1,{i + 1},{v + 0.01},2"]
    measured.write_text("\n".join(lines) + "\n")
    doc, _ = validate(run, measured)
    m = doc["metrics"]["PCT1"]["3600"]
    diff = np.array(sim) - np.array(exp)
    assert m["n"] == 4
    assert m["rmse_mm"] == pytest.approx(math.sqrt(np.mean(diff**2)))
    exp_a = np.array(exp)
    assert m["r2"] == pytest.approx(1 - np.sum(diff**2) / np.sum((exp_a - exp_a.mean()) ** 2))
    assert m["r2_trend"] == pytest.approx(np.corrcoef(exp, sim)[0, 1] ** 2)
    assert (m["share_within_0.2mm"], m["share_under_0.2mm"], m["share_over_0.2mm"]) == \
        (0.5, 0.25, 0.25)
    assert m["events"]["measured_mm"] == pytest.approx(sorted(exp))  # sorted events


def test_validate_against_the_papers_ranges(tmp_path, data_dir):
    run = tmp_path / "run"
    _fake_run(run, [0.2] + [0.6] * 11)
    doc, _ = validate(run, data_dir / "box" / "pinto2018_ranges.csv")
    assert doc["measured_after_s"] == 86400.0  # the paper measured 24 h after the test
    m = doc["under_load_metrics"]["PCT1"]["3600"]  # the paper's comparison
    assert (m["sim_min_mm"], m["sim_max_mm"]) == (0.2, 0.6)
    assert not m["inside_measured_range"]
    assert m["measured_range_covered"] == pytest.approx((0.6 - 0.29) / (1.16 - 0.29))
    assert m["paper_sim_measured_range_covered"] == pytest.approx((0.96 - 0.56) / 0.87)
    # like for like: a Kelvin-Voigt contact has recovered fully 24 h later
    m = doc["metrics"]["PCT1"]["3600"]
    assert (m["sim_min_mm"], m["sim_max_mm"]) == (0.0, 0.0)
    assert m["measured_range_covered"] == 0.0
    assert m["paper_sim_measured_range_covered"] == pytest.approx((0.96 - 0.56) / 0.87)
    assert doc["durations_not_simulated_s"] == [5400.0, 7200.0]


def test_validate_without_fruits_csv_needs_them_only_after_the_test(tmp_path, write):
    run = tmp_path / "run"
    _fake_run(run, [0.5] * 12)
    (run / "fruits.csv").unlink()
    rows = "duration_s,pct,exp_min_mm,exp_max_mm\n3600,PCT1,0.3,0.9\n"
    doc, _ = validate(run, write("under_load.csv", rows))
    assert doc["metrics"]["PCT1"]["3600"]["sim_max_mm"] == 0.5
    with pytest.raises(InputError, match=r"fruits\.csv"):
        validate(run, write("after.csv", "# measured_after_s: 60\n" + rows))


@pytest.mark.parametrize(("content", "fragment"), [
    ("duration_s,pct,layer,position\n3600,PCT1,1,1\n", "missing column 'deformation_mm'"),
    ("duration_s,pct,layer,position,deformation_mm\n3600,PCT7,1,1,0.5\n", "PCT7"),
    ("duration_s,pct,layer,position,deformation_mm\n3600,PCT1,1,1,-0.5\n", "'-0.5'"),
])
def test_validate_bad_measured_files(tmp_path, write, content, fragment):
    run = tmp_path / "run"
    _fake_run(run, [0.5] * 12)
    with pytest.raises(InputError, match=fragment):
        validate(run, write("m.csv", content))


def test_simulate_and_validate_end_to_end(tmp_path, params, data_dir):
    p = _write_params(tmp_path, params)
    # a coarser step than the automatic 2.5 ms keeps this CLI check short
    r = _cli("simulate-box", p, "--out", tmp_path / "run", "--settle", "150",
             "--snapshots", "3600", "--dt", "0.008", "--json")
    assert r.returncode == 0, r.stderr
    summary = json.loads(r.stdout)
    assert set(summary) >= {"steps", "dt_s", "sim_time_s", "wall_time_s", "snapshots"}
    assert summary["dt_s"] > 100 * paper.DT_YADE
    files = {f.name for f in (tmp_path / "run").iterdir()}
    assert {"deformations.csv", "summary.json", "checkpoint.npz", "deformation_map.png",
            "deformation_ranges.png"} <= files
    r = _cli("validate", tmp_path / "run", "--measured", data_dir / "box" / "pinto2018_ranges.csv",
             "--json", "--plot", tmp_path / "validation.png")
    assert r.returncode == 0, r.stderr
    doc = json.loads(r.stdout)
    assert set(doc["metrics"]) == {"PCT1", "PCT2", "PCT3"}
    assert (tmp_path / "validation.png").exists()


def test_simulate_box_refuses_params_without_dem(tmp_path):
    p = tmp_path / "params.yaml"
    p.write_text("fruit:\n  density: {value: 1030.0, stderr: null, unit: kg/m^3}\n")
    r = _cli("simulate-box", p, "--out", tmp_path / "run")
    assert r.returncode == 2 and "[dem]" in r.stderr and "calibrate-dem" in r.stderr
