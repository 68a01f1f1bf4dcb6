"""``ensemble``: box replicates on dask.distributed, seeded per replicate,
bands of deformation with a width from the creep population, resume, failures kept."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from peachcal.box import ensemble as ens
from peachcal.box.excitation import psd_profile
from peachcal.box.scene import load_scene
from peachcal.errors import InputError
from peachcal.files import dump_yaml
from tests.population import calibrated_population
from tests.synthetic_replicates import measure_driver, synthetic_result

VARY = ("population", "diameters", "uncertainty")


@pytest.fixture(scope="module")
def params():
    return calibrated_population(3, 0.12)


@pytest.fixture
def config(data_dir):
    config = load_scene(data_dir / "scenes" / "pinto2018.yaml")
    config.settle, config.snapshots, config.checkpoint_every = 20.0, [2.0, 4.0], 2.0
    return config


@pytest.fixture(scope="module")
def client():
    from dask.distributed import Client

    with Client(processes=False, n_workers=1, threads_per_worker=1,
                dashboard_address=":0") as c:
        yield c


SORT = ["replicate", "snapshot_s", "fruit_id", "pct"]


def _per_replicate(out_dir):
    frame = pd.read_csv(out_dir / "deformations.csv")
    return frame.sort_values(SORT).reset_index(drop=True)


def test_replicate_draws_depend_on_the_seed_only():
    seqs = ens.replicate_seeds(7, 4)
    again = ens.replicate_seeds(7, 10)  # more replicates: the first four unchanged
    assert [s.generate_state(2).tolist() for s in seqs] == [
        s.generate_state(2).tolist() for s in again[:4]]
    assert len({tuple(s.generate_state(2)) for s in seqs}) == 4


def test_uncertainty_draws_the_calibrated_inputs(params, config):
    seq = ens.replicate_seeds(0, 1)[0]
    doc, scene, _ = ens.replicate_inputs(params, config, ("uncertainty",), seq)
    kn = params["dem"]["kn"]
    assert doc["dem"]["kn"]["value"] != kn["value"]
    assert abs(doc["dem"]["kn"]["value"] - kn["value"]) < 6 * kn["stderr"]
    assert params["dem"]["kn"]["value"] == kn["value"]  # the input is not changed
    assert scene.material == config.material
    _, scene, _ = ens.replicate_inputs(params, config, ("population", "diameters"), seq)
    assert (scene.material, scene.diameters) == ("per-fruit", "sampled")


@pytest.mark.parametrize("r", [0.9, 0.0, -0.6])
def test_uncertainty_draws_keep_the_recorded_correlation(params, config, r):
    """kn and cn are drawn jointly with dem.correlations (calibrate-dem records the creep
    population's k-b correlation there; here set to r): 600 draws, whose sample
    correlation has a standard error of (1 - r^2)/sqrt(600) <= 0.041."""
    doc = json.loads(json.dumps(params))
    doc["dem"]["correlations"] = {"kn": {"cn": r}, "cn": {"kn": r}}
    draws = [ens.replicate_inputs(doc, config, ("uncertainty",), seq)[0]["dem"]
             for seq in ens.replicate_seeds(11, 600)]
    kn = np.array([d["kn"]["value"] for d in draws])
    cn = np.array([d["cn"]["value"] for d in draws])
    assert abs(np.corrcoef(kn, cn)[0, 1] - r) < 0.15
    assert abs(np.std(kn, ddof=1) / doc["dem"]["kn"]["stderr"] - 1) < 0.15


def test_calibration_records_the_inputs_correlation(params):
    # the synthetic population has b = 37.1 k for every specimen: k and b correlate fully
    population = params["creep"]["population"]["correlation"]
    assert params["dem"]["correlations"]["kn"]["cn"] == pytest.approx(
        population["k"]["b"])
    assert population["k"]["b"] > 0.99


def test_bands_have_width_and_resume_gives_the_same_numbers(tmp_path, params, config,
                                                            client):
    doc = ens.run_ensemble(params, config, tmp_path / "a", replicates=3, seed=1, vary=VARY,
                           client=client)
    assert doc["completed"] == 3 and doc["failed"] == []
    band = doc["quantiles"]["PCT1"]["4"]
    assert band["q95"] > band["q05"] > 0 and band["n"] == 3 * 12
    assert band["min"] <= band["q05"] <= band["q50"] <= band["q95"] <= band["max"]
    whole = _per_replicate(tmp_path / "a")
    assert sorted(whole.replicate.unique()) == [0, 1, 2]
    # the per-fruit table on disk: one Parquet part per replicate, deformations.csv its text
    parts = tmp_path / "a" / ens.PARTS
    assert sorted(p.name for p in parts.iterdir()) == [f"000{i}.parquet" for i in range(3)]
    stored = pd.read_parquet(parts).sort_values(SORT).reset_index(drop=True)
    pd.testing.assert_frame_equal(stored, whole, check_dtype=False, check_exact=False,
                                  rtol=1e-5)
    # the replicates differ (their draws do), and replicate 1 alone, resumed, is the same
    assert not whole[whole.replicate == 0].deformation_mm.reset_index(drop=True).equals(
        whole[whole.replicate == 1].deformation_mm.reset_index(drop=True))
    import shutil

    shutil.rmtree(tmp_path / "a" / "replicates" / "0001")
    again = ens.run_ensemble(params, config, tmp_path / "a", replicates=3, seed=1, vary=VARY,
                             client=client, resume=True)
    assert again["completed"] == 3
    pd.testing.assert_frame_equal(_per_replicate(tmp_path / "a"), whole)


def _in_memory_quantiles(frame):
    """The bands as run_ensemble computed them before the table went to disk: one frame
    of every replicate, grouped."""
    out = {}
    for (pct, snap), group in frame.groupby(["pct", "snapshot_s"]):
        v = group.deformation_mm.to_numpy(dtype=float)
        entry = {name: float(np.quantile(v, q)) for name, q in ens.QUANTILES.items()}
        entry.update(min=v.min(), max=v.max(), mean=v.mean(), sd=v.std(ddof=1), n=v.size)
        out.setdefault(pct, {})[f"{snap:g}"] = entry
    return out


def test_a_replicate_is_done_when_its_summary_and_its_parquet_part_exist(tmp_path):
    """Synthetic replicate results (tests/synthetic_replicates.py, seed 5), no DEM."""
    rng = np.random.default_rng(5)
    for i in range(3):
        ens.store_replicate(tmp_path, synthetic_result(i, rng))
    assert [ens.replicate_done(tmp_path, i) for i in range(4)] == [True] * 3 + [False]
    (tmp_path / ens.PARTS / "0001.parquet").unlink()
    (tmp_path / "replicates" / "0002" / "summary.json").unlink()
    assert [ens.replicate_done(tmp_path, i) for i in range(3)] == [True, False, False]
    parts = ens.deformation_parts(tmp_path, 3)
    assert [Path(f).name for f in parts.files] == ["0000.parquet"]
    ens.write_deformations_csv(parts, tmp_path / "deformations.csv")
    frame = pd.read_csv(tmp_path / "deformations.csv")
    assert set(frame.replicate) == {0} and len(frame) == 3 * 36
    assert ens.ensemble_quantiles(parts)["PCT3"]["7200"]["n"] == 12
    assert ens.deformation_parts(tmp_path / "nothing", 3) is None


@pytest.mark.slow
def test_the_driver_memory_stays_flat_from_100_to_1000_replicates(tmp_path):
    """1000 synthetic replicate results (tests/synthetic_replicates.py, its SEED) through
    the driver's storing and aggregating functions, each count in a fresh process:
    the peak (tracemalloc's plus Arrow's pool) does not grow with the replicates (the
    whole table of 1000 in pandas is ~8 MB), and the bands are those of the whole table
    in memory."""
    peak = {n: measure_driver(n, tmp_path / str(n)) for n in (100, 1000)}
    assert peak[1000]["peak_B"] < 4 * 2**20
    assert peak[1000]["peak_B"] <= 2 * peak[100]["peak_B"], {
        n: (p["python_B"], p["arrow_B"]) for n, p in peak.items()}
    frame = pd.read_csv(tmp_path / "1000" / "deformations.csv")
    assert len(frame) == 1000 * 3 * 36 and frame.replicate.is_monotonic_increasing
    expected = _in_memory_quantiles(frame)
    assert peak[1000]["quantiles"].keys() == expected.keys()
    for pct, bands in expected.items():
        for snap, band in bands.items():
            assert peak[1000]["quantiles"][pct][snap] == pytest.approx(band, rel=1e-12)


def test_a_failing_replicate_is_reported_not_dropped(tmp_path, params, config, client,
                                                     monkeypatch):
    real = ens.run_replicate

    def flaky(params, config, vary, index, sequence, dt=None):
        if index == 1:
            raise RuntimeError("the solver failed")
        return real(params, config, vary, index, sequence, dt)

    monkeypatch.setattr(ens, "run_replicate", flaky)
    doc = ens.run_ensemble(params, config, tmp_path / "f", replicates=2, seed=0,
                           vary=("population",), client=client)
    assert doc["completed"] == 1
    assert doc["failed"] == [{"replicate": 1, "error": "RuntimeError: the solver failed"}]


def _fails_on_7(i):
    if i == 7:
        raise ValueError("seven")
    return i * i


def test_jobs_are_submitted_a_window_at_a_time(client, monkeypatch):
    """The scheduler holds a window of jobs (twice the threads, at least
    MIN_IN_FLIGHT), not all of them; every job is stored or reported once."""
    monkeypatch.setattr(ens, "MIN_IN_FLIGHT", 3)
    stored, held = {}, []

    def store(i, result):
        stored[i] = result
        held.append(client.run_on_scheduler(lambda dask_scheduler: len(dask_scheduler.tasks)))

    failed = ens.run_on_dask({i: (_fails_on_7, (i,)) for i in range(20)}, store,
                             client=client, name="window")
    assert stored == {i: i * i for i in range(20) if i != 7}
    assert failed == [{"replicate": 7, "error": "ValueError: seven"}]
    assert max(held) <= 3


def test_two_worker_processes_give_the_numbers_of_one(tmp_path, params, config, client):
    """Real worker processes (the inputs and results are pickled) against the
    in-process client: the same per-replicate numbers."""
    ens.run_ensemble(params, config, tmp_path / "one", replicates=2, seed=3,
                     vary=("population",), client=client)
    doc = ens.run_ensemble(params, config, tmp_path / "two", replicates=2, seed=3,
                           vary=("population",), workers=2)
    assert doc["workers"] == 2 and doc["completed"] == 2
    pd.testing.assert_frame_equal(_per_replicate(tmp_path / "two"),
                                  _per_replicate(tmp_path / "one"))


def _cli(*args):
    return subprocess.run([sys.executable, "-m", "peachcal.cli", *map(str, args)],
                          capture_output=True, text=True, timeout=600)


@pytest.mark.parametrize("args, fragment", [
    (["--replicates", "0"], "--replicates must be 1 or more"),
    (["--vary", "colour"], "unknown --vary 'colour'"),
    (["--workers", "0"], "--workers must be 1 or more"),
])
def test_ensemble_bad_input_is_one_line_and_leaves_nothing(tmp_path, params, args, fragment):
    path = tmp_path / "params.yaml"
    path.write_text(dump_yaml(params))
    out = tmp_path / "ens"
    result = _cli("ensemble", path, "--out", out, *args)
    assert result.returncode == 2, result.stderr
    assert fragment in result.stderr and "Traceback" not in result.stderr
    assert not out.exists()


@pytest.mark.parametrize("command, size", [("ensemble", ["--replicates", "2"]),
                                           ("sensitivity", ["--samples", "2"])])
def test_a_step_the_truck_signal_cannot_take_is_refused_before_any_box_runs(
        tmp_path, params, data_dir, command, size):
    # a quarter of the signal's sample period: refused before any replicate or sample
    path = tmp_path / "params.yaml"
    path.write_text(dump_yaml(params))
    out = tmp_path / "out"
    result = _cli(command, path, "--out", out, "--scene",
                  data_dir / "scenes" / "truck_d4169.yaml", "--dt", 1 / 4096, *size,
                  "--workers", "1")
    assert result.returncode == 2, result.stderr
    assert "shorter than the excitation's sample period" in result.stderr
    assert "Traceback" not in result.stderr and not out.exists()


def test_ensemble_command_writes_the_folder(tmp_path, params, data_dir):
    path = tmp_path / "params.yaml"
    path.write_text(dump_yaml(params))
    out = tmp_path / "ens"
    result = _cli("ensemble", path, "--out", out, "--replicates", "2", "--workers", "1",
                  "--snapshots", "2,4", "--settle", "20", "--json")
    assert result.returncode == 0, result.stderr
    doc = json.loads(result.stdout)
    assert doc["completed"] == 2 and set(doc["quantiles"]) == {"PCT1", "PCT2", "PCT3"}
    for name in ("ensemble.json", "deformations.csv", "ensemble_bands.png",
                 "ensemble_inputs.json", "replicates/0000/summary.json",
                 "replicates/0001/damage.csv",
                 "deformations.parquet/0001.parquet"):
        assert (out / name).is_file(), name
    # --resume DIR alone: the params and options recorded there; replicate 1 again
    before, record = _per_replicate(out), (out / "ensemble_inputs.json").read_text()
    (out / "replicates" / "0001" / "summary.json").unlink()
    result = _cli("ensemble", "--resume", out, "--json")
    assert result.returncode == 0, result.stderr
    assert json.loads(result.stdout)["completed"] == 2
    pd.testing.assert_frame_equal(_per_replicate(out), before)
    assert (out / "ensemble_inputs.json").read_text() == record
    # the same PARAMS may be given; nothing is left to run
    result = _cli("ensemble", path, "--resume", out, "--json")
    assert result.returncode == 0, result.stderr
    assert json.loads(result.stdout)["completed"] == 2
    # a resumed ensemble keeps its options; --replicates may grow it, not shrink it
    for args, fragment in ((("--seed", "5"), "--seed with --resume"),
                           (("--replicates", "1"), "may grow, not shrink")):
        result = _cli("ensemble", "--resume", out, *args)
        assert result.returncode == 2 and fragment in result.stderr, result.stderr
        assert "Traceback" not in result.stderr
    result = _cli("ensemble", "--resume", out, "--replicates", "3", "--workers", "1",
                  "--json")
    assert result.returncode == 0, result.stderr
    assert json.loads(result.stdout)["completed"] == 3
    grown = _per_replicate(out)
    pd.testing.assert_frame_equal(grown[grown.replicate < 2].reset_index(drop=True), before)
    assert json.loads((out / "ensemble_inputs.json").read_text())["replicates"] == 3


def test_validate_scores_an_ensemble_against_ranges_and_per_fruit_values(tmp_path, params,
                                                                         config, client):
    from peachcal.box.validate import validate

    out = tmp_path / "e"
    ens.run_ensemble(params, config, out, replicates=4, seed=2, vary=VARY, client=client)
    frame = pd.read_csv(out / "deformations.csv")
    last = frame[frame.snapshot_s == 4.0]
    band = last[last.pct == "PCT1"].deformation_mm.quantile([0.05, 0.95]).to_numpy()
    ranges = tmp_path / "ranges.csv"
    # a measured range exactly the band's lower half: covered entirely
    ranges.write_text("duration_s,pct,exp_min_mm,exp_max_mm\n"
                      f"4,PCT1,{band[0]:.6f},{(band[0] + band[1]) / 2:.6f}\n")
    doc, _ = validate(out, ranges)
    entry = doc["ensemble"]["per_pct"]["PCT1"]["4"]
    assert doc["ensemble"]["replicates"] == 4
    assert entry["coverage"] == pytest.approx(1.0, abs=1e-3)
    assert entry["min"]["crps_mm"] >= 0 and entry["max"]["interval_score_mm"] >= 0
    # per fruit: the replicates' median at each position measured, so every value is
    # inside its band and the CRPS is small against the band's width
    median = last.groupby(["layer", "row", "col", "pct"], as_index=False).deformation_mm.median()
    median["position"] = (median.row - 1) * config.columns + median.col
    rows = [f"4,{r.pct},{r.layer},{r.position},{r.deformation_mm:.6f}"
            for r in median.itertuples()]
    per_fruit = tmp_path / "fruits.csv"
    per_fruit.write_text("duration_s,pct,layer,position,deformation_mm\n" + "\n".join(rows)
                         + "\n")
    doc, _ = validate(out, per_fruit)
    scores = doc["ensemble"]["per_pct"]["PCT1"]["4"]
    assert scores["coverage"] == 1.0 and scores["n"] == 12
    assert scores["crps_mm"] < 0.5 * (band[1] - band[0])
    assert doc["overall"]["share_within_0.2mm"] == 1.0  # the median is the prediction


def _tiny(config):
    """One column of two fruits, 2 s of vibration: a box run of a fraction of a second."""
    config.settle, config.snapshots, config.checkpoint_every = 5.0, [2.0], 2.0
    config.columns, config.rows = 1, 1
    return config


def test_sobol_indices_are_sensible(tmp_path, params, config, client):
    """First order <= total within the confidence intervals; in a single column the
    friction does nothing; the inputs' ranges are +-20 % of their values."""
    from peachcal.box.sensitivity import run_sensitivity

    doc = run_sensitivity(params, _tiny(config), tmp_path / "s", samples=32, client=client)
    names = list(doc["inputs"])
    assert doc["runs"] == 32 * (len(names) + 2)
    assert doc["inputs"]["kn"]["high"] == pytest.approx(1.2 * params["dem"]["kn"]["value"])
    assert "c_flow" not in names  # a KV contact: no flow viscosity to vary
    for per in doc["indices"].values():
        for v in per.values():
            # (0.01: the first-order estimator's scatter around a nil effect)
            assert v["S1"] <= v["ST"] + v["S1_conf"] + v["ST_conf"] + 0.01
            assert v["ST_conf"] >= 0
        assert abs(per["mu"]["ST"]) < 0.02
        assert sum(v["S1"] for v in per.values()) <= 1.0 + sum(v["S1_conf"]
                                                                for v in per.values())
        # the deformation depends on the inputs: one of them explains most of it
        assert max(v["ST"] for v in per.values()) > 0.3
    assert (tmp_path / "s" / "sensitivity.json").is_file()


def test_sensitivity_varies_the_excitation_the_scene_has(params, config, data_dir):
    """A sine scene varies its amplitude and frequency; a truck (psd) scene its Grms
    instead, the sine's defaults moving nothing there."""
    from peachcal.box.sensitivity import _with_inputs, sensitivity_problem

    sine, _ = sensitivity_problem(params, config)
    assert {"amplitude", "frequency"} <= set(sine["names"]) and "grms" not in sine["names"]
    truck = load_scene(data_dir / "scenes" / "truck_d4169.yaml")
    problem, nominal = sensitivity_problem(params, truck)
    assert "grms" in problem["names"]
    assert not {"amplitude", "frequency"} & set(problem["names"])
    assert nominal["grms"] == pytest.approx(0.52, rel=0.01)  # the level-II profile
    low, high = problem["bounds"][problem["names"].index("grms")]
    assert (low, high) == pytest.approx((0.8 * nominal["grms"], 1.2 * nominal["grms"]))
    _, scaled = _with_inputs(params, truck, {"grms": 0.6})
    assert psd_profile(scaled).grms_g() == pytest.approx(0.6)
    with pytest.raises(InputError, match="a psd excitation has no amplitude"):
        sensitivity_problem(params, truck, {"amplitude": 0.1})


def test_sensitivity_bad_input(tmp_path, params):
    path = tmp_path / "params.yaml"
    path.write_text(dump_yaml(params))
    for args, fragment in ((["--samples", "6"], "power of 2"),
                           (["--range", "colour=0.1"], "unknown sensitivity input"),
                           (["--range", "kn=2"], "between 0 and 1")):
        result = _cli("sensitivity", path, "--out", tmp_path / "s", *args)
        assert result.returncode == 2, result.stderr
        assert fragment in result.stderr and "Traceback" not in result.stderr
        assert not (tmp_path / "s").exists()
