"""calibrate-dem: the DEM creep test matched to the fitted curve, for every model."""

import json
import subprocess
import sys

import numpy as np
import pytest
import yaml

from peachcal.calibrate import CreepSpecimen, calibrate_dem, dem_creep_curve, dem_sections
from peachcal.files import dump_yaml, write_atomic
from peachcal.lab.documents import creep_document
from peachcal.lab.fit import fit_creep
from peachcal.lab.synthetic import creep_test
from peachcal.params import load_params, merge_params

TRUTH = {
    "kv": {"k": 1044.0, "b": 38750.0},
    "kv-instant": {"k_inst": 6000.0, "k": 1044.0, "b": 38750.0},
    "burgers": {"k": 1044.0, "b": 38750.0, "b_flow": 3.9e6},
    "kv2": {"k": 2000.0, "b": 16000.0, "k2": 2000.0, "b2": 160000.0},
}


def _params(model):
    fit = fit_creep(creep_test(TRUTH[model], model=model, seed=1), model)
    return {"creep": creep_document([fit])}


def test_two_contacts_in_series_halve_the_stiffness():
    spec = CreepSpecimen(force=2.5, duration=300.0)
    t = np.array([100.0, 300.0])
    curve, _ = dem_creep_curve({"kn": 2088.0, "cn": 77500.0}, spec, t, dt=0.01)
    exact = 2.5 / 1044.0 * (1 - np.exp(-t * 1044.0 / 38750.0))
    np.testing.assert_allclose(curve, exact, rtol=1e-3)


@pytest.mark.parametrize("model", list(TRUTH))
def test_calibration_overlays_the_fit_for_every_model(model):
    result = calibrate_dem(_params(model))
    assert result.converged and result.rmse_rel <= 0.005
    assert result.rmse_rel_initial > 0.3  # the naive start is far off (two contacts)
    # series of two equal contacts: the DEM inputs come out near twice the fit's
    for name in ("kn", "cn"):
        assert result.inputs[name] / result.initial_inputs[name] == pytest.approx(2.0, rel=0.01)


def test_dem_section_round_trips_through_params(tmp_path):
    params = _params("burgers")
    result = calibrate_dem(params)
    doc = merge_params(None, {**params, **dem_sections(result, params)})
    path = tmp_path / "params.yaml"
    write_atomic(path, dump_yaml(doc))
    loaded = load_params(path)
    assert loaded == doc
    assert set(loaded["dem"]) >= {"kn", "cn", "ks", "cs", "mu", "dt", "c_flow"}
    assert set(loaded["calibration"]) >= {"iterations", "rmse_rel", "converged"}
    assert loaded["dem"]["c_flow"]["unit"] == "N s/m"


def _cli(*args):
    return subprocess.run([sys.executable, "-m", "peachcal.cli", *map(str, args)],
                          capture_output=True, text=True, timeout=600)


def test_calibrate_dem_cli_end_to_end(tmp_path, data_dir):
    params = tmp_path / "params.yaml"
    assert _cli("fit-creep", *sorted((data_dir / "creep").glob("S0[1246].csv")),
                "--out", params).returncode == 0
    r = _cli("calibrate-dem", params, "--out", params, "--plot", tmp_path / "overlay.png",
             "--json")
    assert r.returncode == 0, r.stderr
    doc = json.loads(r.stdout)
    assert doc["calibration"]["converged"] and doc["calibration"]["rmse_rel"] < 0.005
    saved = yaml.safe_load(params.read_text())
    assert saved["dem"] == doc["dem"] and "creep" in saved
    assert (tmp_path / "overlay.png").stat().st_size > 10_000


def test_calibrate_dem_without_creep_is_refused(tmp_path):
    params = tmp_path / "params.yaml"
    params.write_text("fruit:\n  density: {value: 1030.0, stderr: null, unit: kg/m^3}\n")
    r = _cli("calibrate-dem", params, "--out", tmp_path / "out.yaml")
    assert r.returncode == 2 and "[creep]" in r.stderr and "run fit-creep" in r.stderr
    assert not (tmp_path / "out.yaml").exists()
