"""Every command, every bad input: one line on stderr naming the file, line or key and
what is wrong, exit status 2, no traceback, nothing left behind; files others can read;
warnings that reach the user once; a start-up that loads no numerical library."""

import json
import os
import stat
import subprocess
import sys

import pytest
import yaml

from peachcal.files import dump_yaml
from tests.population import calibrated_population


def peachcal(*args, cwd=None, umask=None):
    def preexec():
        if umask is not None:
            os.umask(umask)

    return subprocess.run([sys.executable, "-m", "peachcal.cli", *map(str, args)],
                          capture_output=True, text=True, cwd=cwd, timeout=300,
                          preexec_fn=preexec)


def assert_bad_input(result, *fragments):
    """Exit 2, one line on stderr that holds every fragment, no traceback."""
    assert result.returncode == 2, (result.returncode, result.stderr)
    lines = [line for line in result.stderr.splitlines()
             if not line.startswith("peachcal: warning:")]
    assert len(lines) == 1, result.stderr
    assert "Traceback" not in result.stderr
    for fragment in fragments:
        assert fragment in lines[0], (fragment, lines[0])


@pytest.fixture(scope="module")
def params():
    return calibrated_population(0, 0.1)


@pytest.fixture
def params_file(tmp_path, params):
    path = tmp_path / "params.yaml"
    path.write_text(dump_yaml(params))
    return path


@pytest.fixture
def short_scene(tmp_path, data_dir):
    """The shipped scene on a 1 x 1 x 2 box with a short settle and snapshot."""
    doc = yaml.safe_load((data_dir / "scenes" / "pinto2018.yaml").read_text())
    doc["box"]["layout"] = {"columns": 1, "rows": 1, "layers": 2}
    doc["run"] = {"settle_s": 5.0, "snapshots_s": [2.0, 4.0], "checkpoint_every_s": 1.0}
    path = tmp_path / "scene.yaml"
    path.write_text(yaml.safe_dump(doc))
    return path


def _edited(path, change):
    doc = yaml.safe_load(path.read_text())
    change(doc)
    path.write_text(yaml.safe_dump(doc))
    return path


def test_negative_damping_in_params_is_named_and_leaves_no_run_folder(tmp_path, params_file,
                                                                     short_scene):
    _edited(params_file, lambda d: d["dem"]["cn"].update(value=-5.0))
    r = peachcal("simulate-box", params_file, "--scene", short_scene, "--out", tmp_path / "run")
    assert_bad_input(r, "params.yaml", "[dem.cn.value]", "-5")
    assert not (tmp_path / "run").exists()


@pytest.mark.parametrize("elements", [{"c_flow": 2e6}, {"kn2": 3000.0, "cn2": 4e5},
                                      {"k_inst": 6000.0}])
def test_zero_damping_under_a_series_element_is_named_and_leaves_no_run_folder(
        tmp_path, params_file, short_scene, elements):
    """The series chain acts through the main dashpot: with cn = 0 its elements would
    drop out of the contact force, so a params file that asks for both is bad input."""
    def change(doc):
        doc["dem"]["cn"].update(value=0.0)
        for name, value in elements.items():
            doc["dem"][name] = {"value": value, "stderr": None,
                                "unit": "N/m" if name.startswith("k") else "N s/m"}

    _edited(params_file, change)
    r = peachcal("simulate-box", params_file, "--scene", short_scene, "--out", tmp_path / "run")
    assert_bad_input(r, "params.yaml", "[dem.cn.value]", *elements)
    assert not (tmp_path / "run").exists()


@pytest.mark.parametrize(("change", "key"), [
    (lambda d: d["excitation"].update(amplitude_m=-0.001), "excitation.amplitude_m"),
    (lambda d: d["run"].update(snapshots_s=[4.0, 2.0]), "run.snapshots_s"),
    (lambda d: d["fruit"].update(diameter_mean_m="big"), "fruit.diameter_mean_m"),
    (lambda d: d["box"]["wall"].update(kn_N_m=float("nan")), "box.wall.kn_N_m"),
    (lambda d: d["box"].update(lid=True), "box.lid"),
])
def test_bad_scene_values_are_named(tmp_path, params_file, short_scene, change, key):
    _edited(short_scene, change)
    r = peachcal("simulate-box", params_file, "--scene", short_scene, "--out", tmp_path / "run")
    assert_bad_input(r, "scene.yaml", f"[{key}]")
    assert not (tmp_path / "run").exists()


def test_missing_trace_file_fails_before_the_run(tmp_path, params_file, short_scene):
    _edited(short_scene, lambda d: d["excitation"].update(kind="trace",
                                                         trace_csv="no_such_trace.csv"))
    r = peachcal("simulate-box", params_file, "--scene", short_scene, "--out", tmp_path / "run")
    assert_bad_input(r, "no_such_trace.csv", "no such file")
    assert not (tmp_path / "run").exists()


@pytest.fixture
def finished_run(tmp_path, params_file, short_scene):
    run = tmp_path / "run"
    r = peachcal("simulate-box", params_file, "--scene", short_scene, "--out", run, "--quiet")
    assert r.returncode == 0, r.stderr
    return run


@pytest.mark.parametrize(("content", "fragment"), [
    ("{not json", "corrupt run.json"),
    ("[1, 2]", "expected a JSON object"),
    ('{"params": {}}', "missing scene_file"),
])
def test_resume_refuses_a_corrupt_or_foreign_run_json(finished_run, content, fragment):
    (finished_run / "run.json").write_text(content)
    assert_bad_input(peachcal("simulate-box", "--resume", finished_run), "run.json", fragment)


def test_resume_refuses_a_changed_scene_and_a_foreign_checkpoint(tmp_path, finished_run,
                                                                 params_file, short_scene):
    record = json.loads((finished_run / "run.json").read_text())
    # a checkpoint from a run of another scene, copied in
    other_scene = tmp_path / "other.yaml"
    other_scene.write_text(short_scene.read_text().replace("columns: 1", "columns: 2"))
    other = tmp_path / "other_run"
    assert peachcal("simulate-box", params_file, "--scene", other_scene, "--out", other,
                    "--quiet").returncode == 0
    (finished_run / "checkpoint.npz").write_bytes((other / "checkpoint.npz").read_bytes())
    assert_bad_input(peachcal("simulate-box", "--resume", finished_run), "checkpoint.npz",
                     "another run")
    # the scene file edited since the run started
    short_scene.write_text(short_scene.read_text() + "\n# edited\n")
    assert record["scene_sha256"]
    assert_bad_input(peachcal("simulate-box", "--resume", finished_run), "[scene_sha256]",
                     "changed")
    assert_bad_input(peachcal("simulate-box", "--resume", tmp_path / "nowhere"),
                     "no such run folder")


@pytest.fixture
def ensemble_folder(tmp_path, params, params_file, short_scene):
    """An ensemble folder as `ensemble` records it before its first replicate runs."""
    from peachcal.box.ensemble import ENSEMBLE_RECORD, ensemble_record
    from peachcal.box.scene import load_scene

    folder = tmp_path / "ens"
    folder.mkdir()
    record = ensemble_record(params, params_file, short_scene, load_scene(short_scene),
                             replicates=2, vary=["population"], seed=0, dt=None)
    (folder / ENSEMBLE_RECORD).write_text(json.dumps(record))
    return folder


@pytest.mark.parametrize(("content", "fragments"), [
    (None, ("ens: no ensemble_inputs.json: not an ensemble folder",)),
    ("{not json", ("ensemble_inputs.json:1", "corrupt ensemble_inputs.json")),
    ("[1, 2]", ("ensemble_inputs.json", "expected a JSON object")),
    ('{"params_file": "params.yaml"}', ("ensemble_inputs.json [scene_file]",
                                        "missing scene_file, replicates")),
])
def test_ensemble_resume_refuses_a_folder_that_is_not_an_ensemble(ensemble_folder, content,
                                                                  fragments):
    record = ensemble_folder / "ensemble_inputs.json"
    if content is None:
        record.unlink()
    else:
        record.write_text(content)
    assert_bad_input(peachcal("ensemble", "--resume", ensemble_folder), *fragments)
    assert ensemble_folder.is_dir()  # a folder it did not make is left as it was


def test_ensemble_resume_refuses_other_params_a_changed_scene_and_no_folder(
        tmp_path, ensemble_folder, params_file, short_scene):
    other = tmp_path / "other.yaml"
    other.write_text(params_file.read_text())
    _edited(other, lambda d: d["dem"]["kn"].update(value=2 * d["dem"]["kn"]["value"]))
    assert_bad_input(peachcal("ensemble", other, "--resume", ensemble_folder),
                     "other.yaml [dem]: differs from the params the ensemble", "params.yaml")
    # the recorded params file edited since: PARAMS is checked against the record
    _edited(params_file, lambda d: d["dem"]["kn"].update(value=2 * d["dem"]["kn"]["value"]))
    assert_bad_input(peachcal("ensemble", params_file, "--resume", ensemble_folder),
                     "params.yaml [dem]: differs")
    short_scene.write_text(short_scene.read_text() + "\n# edited\n")
    assert_bad_input(peachcal("ensemble", "--resume", ensemble_folder), "[scene_sha256]",
                     "changed since the ensemble started")
    assert_bad_input(peachcal("ensemble", "--resume", tmp_path / "nowhere"),
                     "nowhere: no such ensemble folder")
    assert_bad_input(peachcal("ensemble", "--resume", short_scene),
                     "names a file, expected an ensemble folder")
    assert_bad_input(peachcal("ensemble", "--out", tmp_path / "new"),
                     "give PARAMS and --out DIR (or --resume DIR)")
    assert sorted(p.name for p in ensemble_folder.iterdir()) == ["ensemble_inputs.json"]


def test_validate_and_close_loop_refuse_measurements_that_match_no_fruit(
        tmp_path, finished_run, params_file, short_scene, write):
    wrong_duration = write("m.csv", "duration_s,pct,layer,position,deformation_mm\n"
                                    "3600,PCT1,1,1,0.5\n")
    assert_bad_input(peachcal("validate", finished_run, "--measured", wrong_duration),
                     "m.csv", "[duration_s]")
    wrong_fruit = write("f.csv", "duration_s,pct,layer,position,deformation_mm\n"
                                 "4,PCT1,1,7,0.5\n")
    r = peachcal("close-loop", params_file, "--scene", short_scene, "--measured", wrong_fruit,
                 "--out", tmp_path / "loop")
    assert_bad_input(r, "f.csv", "[position]", "not a contact point")
    assert not (tmp_path / "loop").exists()
    assert not list(tmp_path.glob(".loop*"))


def test_bad_params_for_calibrate_dem_is_named_and_writes_nothing(tmp_path, params_file):
    _edited(params_file, lambda d: d["creep"]["parameters"]["k"].update(value=True))
    out = tmp_path / "out.yaml"
    assert_bad_input(peachcal("calibrate-dem", params_file, "--out", out),
                     "[creep.parameters.k.value]")
    assert not out.exists()


def test_outputs_honour_the_umask(tmp_path, data_dir, params_file, short_scene):
    out, plot = tmp_path / "p.yaml", tmp_path / "creep.png"
    r = peachcal("fit-creep", data_dir / "creep" / "S01.csv", "--out", out, "--plot", plot,
                 umask=0o022)
    assert r.returncode == 0, r.stderr
    run = tmp_path / "run"
    r = peachcal("simulate-box", params_file, "--scene", short_scene, "--out", run, "--quiet",
                 umask=0o022)
    assert r.returncode == 0, r.stderr
    val = tmp_path / "v.yaml"
    ranges = tmp_path / "r.csv"
    ranges.write_text("duration_s,pct,exp_min_mm,exp_max_mm\n4,PCT1,0.1,0.9\n")
    r = peachcal("validate", run, "--measured", ranges, "--out", val, umask=0o022)
    assert r.returncode == 0, r.stderr
    files = [out, plot, val, *[p for p in run.iterdir() if p.is_file()]]
    assert len(files) >= 8
    for path in files:
        assert stat.S_IMODE(path.stat().st_mode) == 0o644, path


def test_a_warning_reaches_the_user_once(tmp_path, params_file, short_scene):
    _edited(params_file, lambda d: d.setdefault("fruit", {}).update(
        density={"value": 132.0, "stderr": None, "unit": "kg/m^3"}))
    r = peachcal("simulate-box", params_file, "--scene", short_scene, "--out", tmp_path / "run",
                 "--quiet")
    assert r.returncode == 0, r.stderr
    warnings = [line for line in r.stderr.splitlines() if "132 kg/m^3" in line]
    assert len(warnings) == 1 and warnings[0].startswith("peachcal: warning:")


def test_calibration_records_the_assumptions_it_makes(params):
    from peachcal.calibrate import calibrate_dem, dem_sections
    from peachcal.errors import PeachcalWarning

    doc = {"creep": params["creep"]}  # no fruit density
    with pytest.warns(PeachcalWarning, match="no fruit density"):
        sections = dem_sections(calibrate_dem(doc), doc)
    assert sections["dem"]["density"]["source"].startswith("assumption:")
    broken = {"creep": {k: v for k, v in params["creep"]["specimens"][0].items()
                        if k != "load"}}
    from peachcal.errors import InputError

    with pytest.raises(InputError, match="load"):
        calibrate_dem(broken)


def test_help_imports_no_numerical_library():
    code = ("import sys, peachcal.cli\n"
            "try:\n    peachcal.cli.main(['--help'])\nexcept SystemExit:\n    pass\n"
            "heavy = [m for m in ('numpy', 'numba', 'matplotlib', 'scipy', 'pandas', "
            "'statsmodels', 'lmfit', 'pydantic') if m in sys.modules]\n"
            "print('heavy:', ','.join(heavy))\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                       timeout=60)
    assert r.returncode == 0, r.stderr
    assert r.stdout.splitlines()[-1].strip() == "heavy:", r.stdout


def test_a_fresh_run_left_by_a_failure_is_removed(tmp_path, params_file, short_scene):
    # a step above the stability limit fails at once: nothing is left behind
    r = peachcal("simulate-box", params_file, "--scene", short_scene, "--out", tmp_path / "run",
                 "--dt", "1000")
    assert_bad_input(r, "stability limit")
    assert not (tmp_path / "run").exists()
