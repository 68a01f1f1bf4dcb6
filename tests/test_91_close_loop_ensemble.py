"""close-loop with an ensemble (``--replicates N``): c_flow with the uncertainty that the
fruit-to-fruit spread gives it, and the held-out duration against the after
ensemble's 90 % band.

A small box (2 x 2 columns, two layers, 300/450/600 s) keeps each DEM run to about two
seconds. The truth is one DEM box of known c_flow with per-fruit materials drawn from
the creep population, measured with noise by
:func:`peachcal.box.synthetic.box_measurements` (seed 3; labelled synthetic in the
file, which says nothing of the effect). The model's replicates draw their own fruits
from the same population (root seed 11), so they never hold the measured fruits."""

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from peachcal.box.close_loop import close_loop
from peachcal.box.flow import flow_uncertainty
from peachcal.box.scene import load_scene
from peachcal.box.synthetic import box_measurements, write_box_csv
from peachcal.box.validate import validate
from peachcal.errors import InputError
from peachcal.files import dump_yaml
from peachcal.report.files import close_loop_files
from tests.population import calibrated_population

TRUE_C_FLOW = 2.5e6  # N s/m: about 0.3 mm of permanent dent at PCT1 after 600 s
#: the spread of the flow viscosity from fruit to fruit. The creep specimens here are
#: KV fits (no flow in their 600 s tests), so the population's b_flow spread is set by
#: hand: a cv of 0.25, uncorrelated with k and b (an assumption of this synthetic case;
#: only the cv and the correlations enter the per-fruit draws)
B_FLOW_CV = 0.25
REPLICATES = 8
SNAPSHOTS = [300.0, 450.0, 600.0]
SETTLE = 50.0
GENERATOR = {"generator": "peachcal.box.synthetic.box_measurements", "seed": 3}
DATA = Path(__file__).resolve().parents[1] / "data"


def _params():
    doc = calibrated_population(5, 0.1)
    doc["creep"]["population"]["parameters"]["b_flow"] = {
        "mean": 1.25e6, "sd": B_FLOW_CV * 1.25e6, "cv": B_FLOW_CV, "unit": "N s/m"}
    return doc


def _config(data_dir):
    c = load_scene(data_dir / "scenes" / "pinto2018.yaml")
    c.columns, c.rows = 2, 2
    c.snapshots, c.settle, c.checkpoint_every = list(SNAPSHOTS), SETTLE, 600.0
    c.diameters, c.material = "sampled", "per-fruit"
    return c


@pytest.fixture(scope="module")
def params():
    return _params()


@pytest.fixture(scope="module")
def case(tmp_path_factory, params):
    """(measured file, close-loop document, its folder): one ensemble loop for the
    tests of this module, on an in-process Dask client."""
    from dask.distributed import Client

    tmp = tmp_path_factory.mktemp("ensemble_loop")
    config = _config(DATA)
    frame, _ = box_measurements(params, config, c_flow=TRUE_C_FLOW, noise=0.03, seed=3)
    path = write_box_csv(tmp / "flow.csv", frame, measured_after_s=86400.0,
                         metadata=GENERATOR)
    with Client(processes=False, n_workers=1, threads_per_worker=1,
                dashboard_address=":0") as client:
        doc = close_loop(params, path, config, tmp / "out", seed=11, replicates=REPLICATES,
                         client=client, render=close_loop_files)
    return path, doc, tmp / "out"


def test_the_flow_is_found_and_c_flow_carries_the_fruit_to_fruit_spread(case):
    path, doc, out = case
    assert "synthetic" in path.read_text() and "flow" not in path.read_text()
    assert doc["effect"]["effects"] == ["viscous-flow"]
    c = doc["effect"]["added"]["c_flow"]
    u = c["uncertainty"]
    assert u["replicates"] == REPLICATES and u["level"] == 0.9
    # population variation: the replicates' own fits differ
    values = u["replicate_values"]
    assert all(v is not None for v in values) and len(set(values)) == REPLICATES
    assert u["replicate_sd"] > 0.01 * c["value"]
    lo, hi = u["replicate_interval"]
    assert min(values) <= lo < u["replicate_median"] < hi <= max(values)
    # the two parts in quadrature; the truth inside the combined 90 % interval
    assert u["combined_stderr"] == pytest.approx(math.hypot(u["fit_stderr"],
                                                            u["replicate_sd"]))
    assert c["stderr"] == u["combined_stderr"]
    c_lo, c_hi = u["combined_interval"]
    assert c_lo < c["value"] < c_hi
    assert c_lo < TRUE_C_FLOW < c_hi
    closed = yaml.safe_load((out / "params_closed.yaml").read_text())
    assert closed["dem"]["c_flow"]["value"] == pytest.approx(c["value"])
    assert closed["dem"]["c_flow"]["stderr"] == pytest.approx(u["combined_stderr"])
    # replicate by replicate, the rerun is the probe's linear prediction
    assert doc["after"]["linearity_max_dev_mm"] < 1e-3
    for part in ("calibration", "held_out"):
        assert doc["after"][part]["rmse_mm"] < 0.5 * doc["before"][part]["rmse_mm"]


def test_the_held_out_duration_is_checked_against_the_band(case):
    path, doc, out = case
    check = doc["held_out_check"]
    assert check["kept"] == "after" and check["durations_s"] == [600.0]
    after, before = check["after"], check["before"]
    assert after["points"] == 12 and after["replicates"] == REPLICATES
    assert set(after["per_pct"]) == {"PCT1", "PCT2", "PCT3"}
    assert set(after["per_pct"]["PCT1"]) == {"600"}
    for check_ in (after, before):
        assert 0.0 <= check_["coverage"] <= 1.0 and check_["interval_score_mm"] > 0
    # nothing remains of the KV model 24 h later: no measured value in its band
    assert before["coverage"] == 0.0 and after["coverage"] > before["coverage"]
    assert after["interval_score_mm"] < before["interval_score_mm"]
    # runs/after is an ensemble folder: validate scores it the same way
    scored, _ = validate(out / "runs" / "after", path)
    assert scored["ensemble"]["per_pct"]["PCT2"]["600"] == after["per_pct"]["PCT2"]["600"]
    ens = doc["ensemble"]
    assert ens["completed"] == {"before": REPLICATES, "flow_probe": REPLICATES,
                                "after": REPLICATES}
    assert ens["failed"] == {} and ens["vary"] == ["population"]
    band = ens["bands"]["after"]["PCT1"]["600"]
    assert band["q05_mm"] < band["q50_mm"] < band["q95_mm"]
    # the report's sentences are computed from the document
    report = (out / "close_loop.md").read_text()
    assert f"holds {after['coverage']:.0%} of the 12 measured values" in report
    assert f"sd {doc['effect']['added']['c_flow']['uncertainty']['replicate_sd']:.2g}" \
        in report
    assert (out / "close_loop.png").stat().st_size > 0
    json.dumps(doc, allow_nan=False)


def test_flow_uncertainty_is_worked_in_the_flow_rate():
    c = 2.0e6
    rates = [1 / 1.8e6, 1 / 2.0e6, 1 / 2.2e6, 1 / 2.1e6]
    u = flow_uncertainty(c, 1.0e5, rates)
    sd = np.std(rates, ddof=1) * c**2
    assert u["replicate_sd"] == pytest.approx(sd)
    assert u["combined_stderr"] == pytest.approx(math.hypot(1.0e5, sd))
    lo, hi = u["replicate_interval"]
    assert 1.8e6 < lo < hi < 2.2e6
    c_lo, c_hi = u["combined_interval"]
    assert c_lo < c < c_hi and c_hi - c > c - c_lo  # skewed: 1/rate
    # the spread does not shrink with more replicates of the same spread
    assert flow_uncertainty(c, 1.0e5, rates * 5)["replicate_sd"] == pytest.approx(
        sd * math.sqrt(3 / 4 * 20 / 19), rel=1e-9)
    # an interval that reaches zero flow has no upper end
    assert flow_uncertainty(c, 2.0e6, rates)["combined_interval"][1] is None
    assert flow_uncertainty(c, None, [*rates, -1e-8])["replicate_values"][-1] is None
    with pytest.raises(InputError, match="2 or more"):
        flow_uncertainty(c, 1.0e5, rates[:1])


def test_bad_ensemble_options_fail_before_any_run(tmp_path, params, data_dir, write):
    path = write("m.csv", "# measured_after_s: 86400\nduration_s,pct,layer,position,"
                 "deformation_mm\n300,PCT1,1,1,0.2\n450,PCT1,1,1,0.3\n")
    config = _config(data_dir)
    with pytest.raises(InputError, match="replicates must be 2 or more"):
        close_loop(params, path, config, tmp_path / "out", replicates=1)
    with pytest.raises(InputError, match="before_run is one box run"):
        close_loop(params, path, config, tmp_path / "out", replicates=2,
                   before_run=tmp_path / "run")
    lonely = {**params, "creep": {k: v for k, v in params["creep"].items()
                                  if k != "population"}}
    with pytest.raises(InputError, match=r"\[creep.population\]"):
        close_loop(lonely, path, config, tmp_path / "out", replicates=2)
    assert not (tmp_path / "out").exists()


def _cli(*args, timeout=120):
    return subprocess.run([sys.executable, "-m", "peachcal.cli", *map(str, args)],
                          capture_output=True, text=True, timeout=timeout)


@pytest.mark.parametrize("args, fragment", [
    (["--replicates", "1"], "--replicates must be 2 or more"),
    (["--replicates", "0"], "--replicates must be 2 or more"),
    (["--workers", "2"], "--workers runs the replicates of --replicates"),
    (["--scheduler", "tcp://127.0.0.1:1"], "--scheduler runs the replicates of --replicates"),
    (["--replicates", "2", "--workers", "0"], "--workers must be 1 or more"),
])
def test_bad_replicates_on_the_command_line(tmp_path, params, write, args, fragment):
    params_file = tmp_path / "params.yaml"
    params_file.write_text(dump_yaml(params))
    measured = write("m.csv", "# measured_after_s: 86400\nduration_s,pct,layer,position,"
                     "deformation_mm\n300,PCT1,1,1,0.2\n450,PCT1,1,1,0.3\n")
    result = _cli("close-loop", params_file, "--measured", measured, "--out",
                  tmp_path / "cl", *args)
    assert result.returncode == 2, result.stderr
    assert fragment in result.stderr and "Traceback" not in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "cl").exists()


def _ranges_csv(path, frame):
    """The per-fruit measurement summarised as the paper publishes it: per duration and
    PCT the smallest and largest fruit (replicates averaged)."""
    fruits = frame.groupby(["duration_s", "pct", "layer", "position"]).deformation_mm.mean()
    ranges = fruits.groupby(["duration_s", "pct"]).agg(["min", "max"]).reset_index()
    lines = [f"# {k}: {v}" for k, v in {"source": "synthetic", **GENERATOR,
                                        "summary": "min and max over the fruits",
                                        "measured_after_s": 86400}.items()]
    lines += ["duration_s,pct,exp_min_mm,exp_max_mm"]
    lines += [f"{r.duration_s:g},{r.pct},{r.min:.4f},{r.max:.4f}" for r in ranges.itertuples()]
    path.write_text("\n".join(lines) + "\n")
    return path


def test_close_loop_command_with_replicates_on_ranges(tmp_path, params, data_dir):
    """The command line on a LocalCluster of one worker process, two replicates, a
    measurement of the paper's kind (ranges)."""
    config = _config(data_dir)
    frame, _ = box_measurements(params, config, c_flow=TRUE_C_FLOW, noise=0.03, seed=3)
    measured = _ranges_csv(tmp_path / "ranges.csv", frame)
    scene = tmp_path / "scene.yaml"
    scene.write_text(yaml.safe_dump({
        "scene": "small", "box": {"layout": {"columns": 2, "rows": 2, "layers": 2}},
        "fruit": {"diameters": "sampled"},
        "run": {"settle_s": SETTLE, "snapshots_s": SNAPSHOTS, "checkpoint_every_s": 600.0}}))
    params_file = tmp_path / "params.yaml"
    params_file.write_text(dump_yaml(params))
    out = tmp_path / "cl"
    result = _cli("close-loop", params_file, "--measured", measured, "--scene", scene,
                  "--out", out, "--replicates", "2", "--workers", "1", "--seed", "11",
                  "--json", timeout=300)
    assert result.returncode == 0, result.stderr
    doc = json.loads(result.stdout)
    assert doc["kind"] == "ranges" and doc["effect"]["effects"] == ["viscous-flow"]
    assert doc["ensemble"]["replicates"] == 2 and doc["ensemble"]["workers"] == 1
    assert doc["effect"]["added"]["c_flow"]["uncertainty"]["replicates"] == 2
    check = doc["held_out_check"]["after"]
    assert check["points"] == 3 and 0.0 <= check["ends_inside"] <= 1.0
    assert set(check["per_pct"]["PCT1"]["600"]) >= {"coverage", "band_q05_mm", "min", "max"}
    assert (out / "runs" / "after" / "ensemble.json").is_file()
    assert json.loads((out / "close_loop.json").read_text())["held_out_check"] == \
        doc["held_out_check"]
    assert f"covers {check['coverage']:.0%} of the measured ranges" in \
        (out / "close_loop.md").read_text()
