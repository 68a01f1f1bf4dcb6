"""No document holds inf or NaN: every command that writes YAML or JSON, run on the
shipped data (every creep file, the shear box, the shipped scenes shortened, the paper's
ranges), writes only finite numbers; a quantity that is infinite or undefined is null
with a ``<key>_reason`` beside it. And the shared writers refuse a non-finite number,
naming its key path."""

import io
import json
import math
import re
from pathlib import Path

import pytest
import yaml
from click.testing import CliRunner

from peachcal.cli import main
from peachcal.files import check_finite, dump_json, dump_yaml, emit, write_atomic

DATA = Path(__file__).resolve().parents[1] / "data"
#: the strings a non-finite number turns into when something renders it as text
NON_FINITE_TEXT = {"inf", "+inf", "-inf", ".inf", "-.inf", "+.inf", "infinity", "-infinity",
                   "nan", ".nan"}
#: the shipped snapshots (3600, 5400, 7200 s) mapped to short runs [s]
SHORT = {3600: 1.0, 5400: 1.5, 7200: 2.0}


def non_finite(doc, path=""):
    """Every (key path, value) of ``doc`` that is a non-finite number or its text."""
    found = []
    if isinstance(doc, float) and not math.isfinite(doc):
        found.append((path, doc))
    elif isinstance(doc, str) and doc.strip().lower() in NON_FINITE_TEXT:
        found.append((path, doc))
    elif isinstance(doc, dict):
        for key, value in doc.items():
            found += non_finite(key, f"{path}.{key}") + non_finite(value, f"{path}.{key}")
    elif isinstance(doc, list):
        for i, value in enumerate(doc):
            found += non_finite(value, f"{path}[{i}]")
    return found


def _short_scene(data_dir, folder, name, layout=None):
    """A shipped scene with a 0.5 s settle and the short snapshots (its step kept)."""
    doc = yaml.safe_load((data_dir / "scenes" / name).read_text())
    doc.setdefault("run", {}).update(settle_s=0.5, snapshots_s=sorted(SHORT.values()),
                                     checkpoint_every_s=1.0)
    if layout is not None:
        doc["box"]["layout"] = layout
    path = folder / f"short_{'small_' if layout else ''}{name}"
    path.write_text(yaml.safe_dump(doc))
    return path


def _short_measurements(data_dir, folder):
    """The paper's ranges at the short durations, and a per-fruit file of the same
    ranges (12 positions spread evenly over each measured range)."""
    lines = (data_dir / "box" / "pinto2018_ranges.csv").read_text().splitlines()
    header = next(i for i, line in enumerate(lines) if line.startswith("duration_s"))
    ranges = lines[:header + 1]
    fruits = [*lines[:header], "duration_s,pct,layer,position,deformation_mm"]
    for line in lines[header + 1:]:
        duration, pct, lo, hi, *_ = line.split(",")
        short = f"{SHORT[int(float(duration))]:g}"
        ranges.append(",".join([short, pct, lo, hi, *line.split(",")[4:]]))
        layer = 2 if pct.upper() == "PCT3" else 1
        for position in range(1, 13):
            value = float(lo) + (float(hi) - float(lo)) * (position - 1) / 11
            fruits.append(f"{short},{pct},{layer},{position},{value:.4f}")
    paths = folder / "ranges.csv", folder / "fruits.csv"
    for path, content in zip(paths, (ranges, fruits), strict=True):
        path.write_text("\n".join(content) + "\n")
    return paths


@pytest.fixture(scope="module")
def pipeline(tmp_path_factory):
    """Every document-writing command on the shipped data: (folder, {command: --json
    stdout}). Runs in about a minute."""
    data_dir = DATA
    out = tmp_path_factory.mktemp("documents")
    runner = CliRunner()
    stdout = {}

    def cli(label, *args):
        result = runner.invoke(main, [str(a) for a in args], catch_exceptions=True)
        assert result.exit_code == 0, (label, result.output, result.stderr, result.exception)
        if "--json" in args:
            stdout[label] = result.stdout
        return result

    creep = sorted((data_dir / "creep").glob("*.csv"))
    friction = data_dir / "friction" / "shear_box.csv"
    params = out / "params.yaml"
    scene = _short_scene(data_dir, out, "pinto2018.yaml")
    small = _short_scene(data_dir, out, "pinto2018.yaml", {"columns": 1, "rows": 2, "layers": 2})
    truck = _short_scene(data_dir, out, "truck_d4169.yaml")
    ranges, fruits = _short_measurements(data_dir, out)
    for path in creep:
        cli(f"fit-creep {path.name}", "fit-creep", path, "--json")
    cli("fit-creep --model auto", "fit-creep", *creep, "--model", "auto", "--json")
    cli("fit-creep", "fit-creep", *creep, "--out", params, "--json")
    cli("fit-friction", "fit-friction", friction, "--out", params, "--json")
    cli("fit-friction --model auto", "fit-friction", friction, "--model", "auto", "--json")
    cli("calibrate-dem", "calibrate-dem", params, "--out", params, "--dt", 0.1, "--json")
    cli("simulate-box", "simulate-box", params, "--scene", scene, "--out", out / "run",
        "--json", "--quiet")
    cli("simulate-box --resume", "simulate-box", "--resume", out / "run", "--json", "--quiet")
    cli("simulate-box truck", "simulate-box", params, "--scene", truck, "--out",
        out / "truck", "--snapshots", "1", "--json", "--quiet")
    cli("validate ranges", "validate", out / "run", "--measured", ranges, "--out",
        out / "validate_ranges.yaml", "--json")
    cli("validate fruits", "validate", out / "run", "--measured", fruits, "--out",
        out / "validate_fruits.yaml", "--json")
    cli("close-loop", "close-loop", params, "--measured", fruits, "--scene", scene, "--out",
        out / "loop", "--json", "--quiet")
    cli("ensemble", "ensemble", params, "--scene", small, "--out", out / "ens",
        "--replicates", 2, "--workers", 1, "--json", "--quiet")
    cli("validate ensemble", "validate", out / "ens", "--measured", ranges, "--out",
        out / "validate_ens.yaml", "--json")
    cli("close-loop --replicates", "close-loop", params, "--measured", ranges, "--scene",
        small, "--out", out / "loop_ens", "--replicates", 2, "--workers", 1, "--json",
        "--quiet")
    cli("sensitivity", "sensitivity", params, "--scene", small, "--out", out / "sens",
        "--samples", 2, "--snapshots", 1, "--workers", 1, "--json", "--quiet")
    return out, stdout


def test_every_document_written_is_finite(pipeline):
    out, stdout = pipeline
    files = sorted(p for p in out.rglob("*") if p.suffix in (".json", ".yaml", ".yml")
                   and not p.name.startswith("short_"))
    names = {p.relative_to(out).as_posix() for p in files}
    # every kind of document the commands write is among them
    assert {"params.yaml", "run/summary.json", "run/run.json", "truck/summary.json",
            "validate_ranges.yaml", "validate_fruits.yaml", "validate_ens.yaml",
            "loop/close_loop.json", "loop/params_closed.yaml", "ens/ensemble.json",
            "ens/ensemble_inputs.json", "ens/replicates/0000/summary.json",
            "loop_ens/close_loop.json", "sens/sensitivity.json"} <= names
    bad = {}
    for path in files:
        text = path.read_text()
        doc = json.loads(text) if path.suffix == ".json" else yaml.safe_load(text)
        bad.update({f"{path.relative_to(out)}:{k}": v for k, v in non_finite(doc)})
    for label, text in stdout.items():
        bad.update({f"{label} --json:{k}": v for k, v in non_finite(json.loads(text))})
    assert len(stdout) == len(list((DATA / "creep").glob("*.csv"))) + 15  # each printed
    assert not bad, bad


def test_a_singular_joint_model_is_null_with_its_reason(pipeline):
    """The shipped specimens with twin explanations whose joint model is singular (the
    offset and the instantaneous spring under a declared step): weakest_sd is null and
    says why, in the document of one file and in the population's."""
    out, stdout = pipeline
    population = yaml.safe_load((out / "params.yaml").read_text())["creep"]
    singular = [twin["joint"] for s in population["specimens"]
                for twin in s["diagnosis"]["indistinguishable_with"]
                if twin["joint"]["weakest_sd"] is None]
    assert singular, "no shipped specimen has a singular joint model any more"
    for joint in singular:
        assert not joint["identifiable"]
        assert joint["weakest_sd_reason"].startswith("singular:")
    ids = [s["sample_id"] for s in population["specimens"]
           if any(t["joint"]["weakest_sd"] is None
                  for t in s["diagnosis"]["indistinguishable_with"])]
    one = json.loads(stdout[f"fit-creep {ids[0]}.csv"])
    assert any(t["joint"]["weakest_sd"] is None and "weakest_sd_reason" in t["joint"]
               for t in one["diagnosis"]["indistinguishable_with"])


@pytest.mark.parametrize("bad", [math.inf, -math.inf, math.nan])
def test_the_writers_refuse_a_non_finite_number_naming_its_key(tmp_path, bad):
    doc = {"creep": {"specimens": [{"ok": 1.0}, {"diagnosis": {"weakest_sd": bad}}]}}
    where = "creep.specimens[1].diagnosis.weakest_sd"
    for write in (dump_yaml, dump_json, check_finite,
                  lambda d: emit(d, as_json=True, stream=io.StringIO())):
        with pytest.raises(ValueError, match=re.escape(where)):
            write(doc)
    # text rendered elsewhere is read back: a .json or .yaml file with inf is not written
    for name, text in (("a.json", json.dumps(doc)), ("a.yaml", yaml.safe_dump(doc))):
        with pytest.raises(ValueError, match=re.escape(where)):
            write_atomic(tmp_path / name, text)
        assert not (tmp_path / name).exists()
    assert not list(tmp_path.iterdir())  # no temporary file left either
    write_atomic(tmp_path / "table.csv", "x\ninf\n")  # a table is not a document
    assert dump_json({"x": 1.5, "n": 2, "ok": True, "none": None}) == json.dumps(
        {"x": 1.5, "n": 2, "ok": True, "none": None}, indent=2) + "\n"
