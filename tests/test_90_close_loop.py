"""close-loop (box level): box data with an undeclared effect in them.

A small box (2 x 2 columns, two layers, 600/900/1200 s) keeps the DEM runs to a few
seconds; the truth is a DEM run of known parameters, measured with noise by
:func:`peachcal.box.synthetic.box_measurements`, and nothing in the file says what
effect it carries."""

import json
import subprocess
import sys

import pytest

from peachcal.box.close_loop import close_loop
from peachcal.box.flow import creep_flow_viscosity
from peachcal.box.measured import read_measured, with_position
from peachcal.box.observable import observable
from peachcal.box.run import run_box
from peachcal.box.scene import load_scene
from peachcal.box.synthetic import box_measurements, noisy_box_measurements, write_box_csv
from peachcal.box.trace import trace
from peachcal.errors import InputError
from peachcal.lab.documents import creep_document
from peachcal.lab.fit import fit_creep
from peachcal.lab.synthetic import creep_test
from peachcal.report.files import close_loop_files
from tests.population import calibrated_population

TRUE_C_FLOW = 5e6  # N s/m: about 0.5 mm of permanent dent at PCT1 after 1200 s


@pytest.fixture(scope="module")
def params():
    """Calibrated KV params from five synthetic specimens."""
    return calibrated_population(5, 0.1)


@pytest.fixture
def config(data_dir):
    c = load_scene(data_dir / "scenes" / "pinto2018.yaml")
    c.columns, c.rows = 2, 2
    c.snapshots, c.settle, c.checkpoint_every = [600.0, 900.0, 1200.0], 100.0, 600.0
    c.diameters = "sampled"
    return c


def _measured(tmp_path, params, config, name, **kwargs):
    after = kwargs.get("measured_after_s", 86400.0)
    frame, _ = box_measurements(params, config, seed=3, **kwargs)
    return write_box_csv(tmp_path / f"{name}.csv", frame, measured_after_s=after,
                         metadata={"generator": "peachcal.box.synthetic.box_measurements",
                                   "seed": 3})


def test_flow_measured_after_24h_is_named_fitted_and_predicts_the_held_out(
        tmp_path, params, config):
    path = _measured(tmp_path, params, config, "flow", c_flow=TRUE_C_FLOW, noise=0.03)
    assert "flow" not in path.read_text()  # undeclared
    doc = close_loop(params, path, config, tmp_path / "out", seed=3, render=close_loop_files)
    effect = doc["effect"]
    assert effect["effects"] == ["viscous-flow"] and effect["ambiguous_with"] == []
    c = effect["added"]["c_flow"]
    assert abs(c["value"] - TRUE_C_FLOW) < max(3 * c["stderr"], 0.03 * TRUE_C_FLOW)
    assert c["stderr"] < 0.05 * c["value"]
    for part in ("calibration", "held_out"):
        before, after = doc["before"][part], doc["after"][part]
        assert after["rmse_mm"] < 0.25 * before["rmse_mm"]
        assert after["share_within_0.2mm"] == 1.0
    assert doc["held_out_s"] == [1200.0]
    assert doc["after"]["remaining"]["effects"] == []
    assert doc["after"]["linearity_max_dev_mm"] < 1e-3
    out = sorted(p.name for p in (tmp_path / "out").iterdir())
    assert out == ["close_loop.json", "close_loop.md", "close_loop.png", "params_closed.yaml",
                   "runs"]
    assert json.loads((tmp_path / "out" / "close_loop.json").read_text())["effect"][
        "effects"] == ["viscous-flow"]
    assert "viscous-flow" in (tmp_path / "out" / "close_loop.md").read_text()


def test_flow_measured_under_load_is_ambiguous_with_a_slow_element(tmp_path, params, config):
    frame, _ = box_measurements(params, config, c_flow=TRUE_C_FLOW, measured_after_s=0.0,
                                noise=0.03, seed=3)
    kv_dir = tmp_path / "kv"
    run_box(params, config, kv_dir, seed=3)
    result = trace("per-fruit", frame, observable(kv_dir, params, 0.0), measured_after_s=0.0)
    assert result["effects"] == ["viscous-flow"]
    assert result["ambiguous_with"] == ["second-retardation"]


def test_clean_box_data_gets_no_effect_in_95_percent(tmp_path, params, config):
    """200 seeded noise replicates of a KV box measured under load at 0.05 mm: the
    traced effects are [] in at least 95 % of them."""
    kv_dir = tmp_path / "kv"
    run_box(params, config, kv_dir, seed=3)
    predicted = observable(kv_dir, params, 0.0)
    seen = with_position(predicted)
    named = []
    for seed in range(200):
        frame = noisy_box_measurements(seen, noise=0.05, seed=seed)
        named.append(trace("per-fruit", frame, predicted)["effects"])
    clean = sum(e == [] for e in named)
    assert clean >= 190, {tuple(e) for e in named}


def test_clean_box_data_through_close_loop_adds_nothing(tmp_path, params, config):
    path = _measured(tmp_path, params, config, "clean", measured_after_s=0.0, noise=0.05)
    doc = close_loop(params, path, config, tmp_path / "out", seed=3)
    assert doc["effect"]["effects"] == [] and doc["after"] is None
    assert sorted(p.name for p in (tmp_path / "out" / "runs").iterdir()) == ["before"]


def test_a_constant_set_outside_the_catalogue_is_unexplained(tmp_path, params, config):
    """A 0.3 mm dent on every fruit (handling, say) that does not grow with duration:
    structured, but no box effect explains it."""
    path = _measured(tmp_path, params, config, "set", offset=0.3, noise=0.03)
    doc = close_loop(params, path, config, tmp_path / "out", seed=3)
    assert doc["effect"]["effects"] == ["unexplained"]
    assert doc["after"] is None


def test_the_papers_ranges_trace_to_viscous_flow(tmp_path, params, data_dir):
    """The shipped ranges (measured 24 h after): on the KV box the residual grows with
    duration (slope 0.345 mm/h from the midpoints) and the KV leaves nothing."""
    config = load_scene(data_dir / "scenes" / "pinto2018.yaml")
    kind, ranges = read_measured(data_dir / "box" / "pinto2018_ranges.csv")
    assert kind == "ranges" and ranges.attrs["metadata"]["measured_after_s"] == 86400
    config.columns = config.rows = 1
    config.snapshots, config.settle = [3600.0, 5400.0, 7200.0], 100.0
    run_box(params, config, tmp_path / "kv", seed=0)
    result = trace(kind, ranges, observable(tmp_path / "kv", params, 86400.0),
                   measured_after_s=86400.0, retardation_s=40.0)
    assert result["effects"] == ["viscous-flow"]
    assert result["growth"]["slope_mm_per_h"] == pytest.approx(0.345, abs=1e-9)
    assert result["growth"]["p_growth"] < 0.05


def test_creep_flow_viscosity_maps_the_specimen_onto_the_contact(params):
    assert creep_flow_viscosity(params)[0] is None
    fit = fit_creep(creep_test({"k": 1044.0, "b": 38750.0, "b_flow": 4e6}, model="burgers",
                               seed=1), "kv")
    from peachcal.lab.diagnose import diagnose_creep

    fit.diagnosis, _ = diagnose_creep(creep_test({"k": 1044.0, "b": 38750.0, "b_flow": 4e6},
                                                 model="burgers", seed=1), fit)
    doc = {**params, "creep": creep_document([fit])}
    c, note = creep_flow_viscosity(doc)
    factor = params["dem"]["kn"]["value"] / doc["creep"]["parameters"]["k"]["value"]
    assert c == pytest.approx(4e6 * factor, rel=0.02) and "1 of 1" in note


def test_bad_calibration_durations_and_before_runs(tmp_path, params, config, write):
    path = write("m.csv", "# measured_after_s: 86400\nduration_s,pct,layer,position,"
                 "deformation_mm\n600,PCT1,1,1,0.2\n900,PCT1,1,1,0.3\n")
    with pytest.raises(InputError, match="calibrate_on 700"):
        close_loop(params, path, config, tmp_path / "out", calibrate_on=[700.0])
    with pytest.raises(InputError, match="before run has no snapshot"):
        run_box(params, config.__class__(**{**config.__dict__, "snapshots": [600.0]}),
                tmp_path / "short")
        close_loop(params, path, config, tmp_path / "out", before_run=tmp_path / "short")
    assert not (tmp_path / "out").exists()
    bad = write("b.csv", "# measured_after_s: a day\nduration_s,pct,layer,position,"
                "deformation_mm\n600,PCT1,1,1,0.2\n")
    with pytest.raises(InputError, match=r"b.csv:1 \[measured_after_s\]"):
        read_measured(bad)


def test_close_loop_command(tmp_path, params, config):
    import yaml

    path = _measured(tmp_path, params, config, "flow", c_flow=TRUE_C_FLOW, noise=0.03)
    scene = tmp_path / "scene.yaml"
    scene.write_text(yaml.safe_dump({
        "scene": "small", "box": {"layout": {"columns": 2, "rows": 2, "layers": 2}},
        "fruit": {"diameters": "sampled"},
        "run": {"settle_s": 100.0, "snapshots_s": [600.0, 900.0, 1200.0],
                "checkpoint_every_s": 600.0}}))
    params_file = tmp_path / "params.yaml"
    params_file.write_text(yaml.safe_dump(params))
    run = [sys.executable, "-m", "peachcal.cli", "close-loop", str(params_file), "--measured",
           str(path), "--scene", str(scene), "--seed", "3", "--out", str(tmp_path / "cl")]
    r = subprocess.run([*run, "--json"], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    doc = json.loads(r.stdout)
    assert doc["effect"]["effects"] == ["viscous-flow"]
    closed = yaml.safe_load((tmp_path / "cl" / "params_closed.yaml").read_text())
    assert closed["dem"]["c_flow"]["value"] == pytest.approx(
        doc["effect"]["added"]["c_flow"]["value"])
    bad = subprocess.run([*run[:-1], str(tmp_path / "cl2"), "--calibrate-on", "600,x"],
                         capture_output=True, text=True, timeout=120)
    assert bad.returncode == 2 and "--calibrate-on" in bad.stderr
    assert len(bad.stderr.strip().splitlines()) == 1 and not (tmp_path / "cl2").exists()


def test_a_model_with_too_little_flow_is_refitted(tmp_path, params, config):
    """params with a flow dashpot already (c_flow = 2x the truth): the residual still
    grows, viscous-flow is named again and c_flow refitted to the truth."""
    path = _measured(tmp_path, params, config, "flow", c_flow=TRUE_C_FLOW, noise=0.03)
    weak = {**params, "dem": {**params["dem"],
                              "c_flow": {"value": 2 * TRUE_C_FLOW, "unit": "N s/m"}}}
    doc = close_loop(weak, path, config, tmp_path / "out", seed=3)
    assert doc["effect"]["effects"] == ["viscous-flow"]
    c = doc["effect"]["added"]["c_flow"]
    assert c["before_c_flow"] == 2 * TRUE_C_FLOW
    assert abs(c["value"] - TRUE_C_FLOW) < max(3 * c["stderr"], 0.03 * TRUE_C_FLOW)


def test_before_runs_and_positions_are_checked_before_any_run(tmp_path, params, config,
                                                              write):
    path = _measured(tmp_path, params, config, "flow", c_flow=TRUE_C_FLOW, noise=0.03)
    run_box(params, config, tmp_path / "out" / "kv", seed=3)
    with pytest.raises(InputError, match="inside out_dir"):
        close_loop(params, path, config, tmp_path / "out", before_run=tmp_path / "out" / "kv")
    with pytest.raises(InputError, match=r"\[seed\]"):
        close_loop(params, path, config, tmp_path / "other", seed=4,
                   before_run=tmp_path / "out" / "kv")
    wrong = write("wrong.csv", "# measured_after_s: 86400\nduration_s,pct,layer,position,"
                  "deformation_mm\n600,PCT3,1,1,0.2\n900,PCT3,1,1,0.3\n")
    with pytest.raises(InputError, match="PCT3 at layer 1, position 1 is not a contact"):
        close_loop(params, wrong, config, tmp_path / "new")
    assert not (tmp_path / "other").exists() and not (tmp_path / "new").exists()


def test_one_duration_cannot_be_tested_for_growth(tmp_path, params, config):
    config.snapshots = [600.0]
    frame, _ = box_measurements(params, config, noise=0.03, offset=0.4, seed=3)
    kv_dir = tmp_path / "kv"
    run_box(params, config, kv_dir, seed=3)
    result = trace("per-fruit", frame, observable(kv_dir, params, 86400.0),
                   measured_after_s=86400.0, retardation_s=40.0)
    assert result["effects"] == ["unexplained"]
    assert any("cannot be tested" in e for e in result["evidence"])
