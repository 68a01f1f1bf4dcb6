"""The command line end to end, through a subprocess as a user runs it."""

import json
import subprocess
import sys

import pytest
import yaml

from peachcal.demo import ENSEMBLE_REPLICATES
from peachcal.lab.synthetic import creep_test, write_creep_csv


def peachcal(*args, cwd=None, timeout=300):
    return subprocess.run([sys.executable, "-m", "peachcal.cli", *map(str, args)],
                          capture_output=True, text=True, cwd=cwd, timeout=timeout)


def test_fit_creep_then_friction_merge_into_one_params(tmp_path, data_dir):
    out = tmp_path / "params.yaml"
    creep_files = sorted((data_dir / "creep").glob("*.csv"))
    r = peachcal("fit-creep", *creep_files, "--out", out, "--plot", tmp_path / "creep.png")
    assert r.returncode == 0, r.stderr
    r = peachcal("fit-friction", data_dir / "friction" / "shear_box.csv", "--out", out,
                 "--plot", tmp_path / "friction.pdf", "--json")
    assert r.returncode == 0, r.stderr
    doc = json.loads(r.stdout)  # nothing but the JSON document on stdout
    assert doc["parameters"]["mu"]["value"] == pytest.approx(0.512, abs=0.01)
    params = yaml.safe_load(out.read_text())
    assert set(params) == {"peachcal", "fruit", "creep", "friction"}
    assert params["creep"]["population"]["n_specimens"] == 8
    assert params["friction"] == doc
    assert (tmp_path / "creep.png").read_bytes()[:4] == b"\x89PNG"
    assert (tmp_path / "friction.pdf").read_bytes()[:4] == b"%PDF"


@pytest.mark.parametrize("model", ["kv", "kv-instant", "burgers", "kv2"])
def test_fit_creep_json_for_each_model(tmp_path, model):
    path = tmp_path / "s.csv"
    write_creep_csv(path, creep_test({"k": 1044.0, "b": 38750.0}, seed=1))
    r = peachcal("fit-creep", path, "--model", model, "--json")
    assert r.returncode == 0, r.stderr
    doc = json.loads(r.stdout)
    assert doc["model"] == model and doc["parameters"]["k"]["unit"] == "N/m"
    assert doc["provenance"]["sha256"] and doc["statistics"]["n"] == 3001


def test_fit_friction_offset_model(tmp_path, data_dir):
    r = peachcal("fit-friction", data_dir / "friction" / "shear_box.csv", "--model", "offset",
                 "--json")
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["parameters"]["offset_N"]["unit"] == "N"


def _assert_bad(r, fragment):
    assert r.returncode == 2
    assert r.stdout == ""
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in r.stderr, r.stderr
    assert lines[0].startswith("peachcal: error: ") and fragment in lines[0], lines[0]


def test_bad_input_is_one_line_exit_2_and_no_output(tmp_path, data_dir):
    bad = tmp_path / "bad.csv"
    bad.write_text("# force_N: 2.5\ntime_s,displacement_mm\n0,0\n1,nan\n")
    good = data_dir / "creep" / "S01.csv"
    out, plot = tmp_path / "params.yaml", tmp_path / "fit.png"
    r = peachcal("fit-creep", good, bad, "--out", out, "--plot", plot)
    _assert_bad(r, f"{bad}:4 [displacement_mm]")
    assert not out.exists() and not plot.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.csv"]


def test_existing_params_are_untouched_when_malformed(tmp_path, data_dir):
    out = tmp_path / "params.yaml"
    out.write_text("creep: [\n")
    r = peachcal("fit-friction", data_dir / "friction" / "shear_box.csv", "--out", out)
    _assert_bad(r, "malformed YAML")
    assert out.read_text() == "creep: [\n"


@pytest.mark.parametrize(("args", "fragment"), [
    (["fit-creep", "missing.csv"], "missing.csv: no such file"),
    (["fit-creep", "."], "is a directory"),
    (["fit-creep", "{S01}", "--plot", "fit.gif"], "figure format '.gif' not supported"),
    (["fit-creep", "{S01}", "--out", "nowhere/params.yaml"], "does not exist"),
    (["fit-friction", "{S01}"], "unknown column 'time_s'"),
])
def test_cli_refusals(tmp_path, data_dir, args, fragment):
    args = [a.replace("{S01}", str(data_dir / "creep" / "S01.csv")) for a in args]
    _assert_bad(peachcal(*args, cwd=tmp_path), fragment)
    assert list(tmp_path.iterdir()) == []


def test_warnings_go_to_stderr_and_into_the_document(tmp_path):
    path = tmp_path / "long.csv"
    write_creep_csv(path, creep_test({"k": 1044.0, "b": 1044.0 * 400}, duration=100.0, seed=2))
    r = peachcal("fit-creep", path, "--json")
    assert r.returncode == 0
    assert "peachcal: warning:" in r.stderr and "not separately identifiable" in r.stderr
    assert any("identifiable" in w for w in json.loads(r.stdout)["warnings"])


def test_demo_writes_its_folder(tmp_path):
    r = peachcal("demo", "--out", tmp_path / "demo", "--json", timeout=900)
    assert r.returncode == 0, r.stderr
    summary = json.loads(r.stdout)
    names = sorted(p.name for p in (tmp_path / "demo").iterdir())
    assert names == ["box_run", "close_loop", "creep_fit.png", "dem_calibration.png",
                     "ensemble", "friction_fit.png", "params.yaml", "report.md",
                     "truck_run", "validation.png", "validation.yaml"]
    assert sorted(summary["files"] + summary["folders"]) == names  # what it says it wrote
    loop = summary["close_loop"]
    assert loop["effects"] == ["viscous-flow"]
    assert loop["after"]["calibration"]["mean_abs_error_mm"] < \
        loop["before"]["calibration"]["mean_abs_error_mm"]
    assert summary["calibration"]["converged"]
    assert sorted(summary["creep"]["structured_specimens"]) == ["S03", "S05", "S07"]
    report = (tmp_path / "demo" / "report.md").read_text()
    assert "synthetic" in report and "| S01 |" in report
    assert "## Close the loop" in report and "close_loop/close_loop.png" in report
    # the ensemble: bands with a width, computed from the creep population
    assert summary["ensemble"]["replicates"] == ENSEMBLE_REPLICATES
    assert "## Variability: an ensemble of boxes" in report
    assert "peachcal: Start Nanny" not in r.stderr  # distributed's start-up is quiet
    assert (tmp_path / "demo" / "ensemble" / "ensemble_bands.png").is_file()
    bands = json.loads((tmp_path / "demo" / "ensemble" / "ensemble.json").read_text())
    final = bands["quantiles"]["PCT1"]["7200"]
    assert final["q95"] - final["q05"] > 0.05
    # the truck: its signal on target, its damage written and mapped, in the report
    truck = summary["truck"]
    assert truck["grms_g"] == pytest.approx(0.517, rel=0.05) and truck["impacts"] > 0
    for name in ("damage.csv", "damage_map.png", "excitation.parquet", "excitation_psd.csv"):
        assert (tmp_path / "demo" / "truck_run" / name).is_file()
    assert "## Transport: the box packed, on a truck" in report
    assert "truck_run/damage_map.png" in report


def test_the_library_arguments_are_spelled_as_the_commands_options():
    from peachcal.cli import main
    from peachcal.cli.errors import option_names
    from peachcal.errors import InputError

    names = option_names(main.commands["ensemble"])
    assert names["replicates"] == "--replicates" and names["out_dir"] == "--out"
    assert names["resume"] == names["resume_dir"] == "--resume"
    assert names["params_file"] == "PARAMS"
    err = InputError("`replicates` 1 with `resume`: it may grow, not shrink",
                     argument="replicates")
    assert err.spelled(names) == ("<input> [--replicates]: --replicates 1 with --resume: it "
                                  "may grow, not shrink")
    assert option_names(main.commands["close-loop"])["before_run"] == "--before-run"
