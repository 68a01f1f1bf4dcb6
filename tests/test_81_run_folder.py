"""The run folder that simulate-box writes, pinned: two short runs (the paper's sine
table with per-fruit materials and sampled diameters; the packed truck box on a random
vibration, with a bruise model) compared file by file with the folders the command
wrote before the box's result was held in memory (tests/golden/run_folder/).

Every file is compared: the tables and the Parquet files column by column (the same
columns, types and text; the numbers to 1e-5, so that a CPU whose floating point
differs in the last bits of the step still passes), summary.json, run.json and the
checkpoint (arrays and metadata) without the wall times, the version and the scene
file's absolute path; the figures are PNG files of the same names.

A change meant to move these outputs rewrites the folders with
``python -m tests.test_81_run_folder`` and says why in its commit.
"""

import json
import math
import shutil
import sys
from pathlib import Path

import numpy as np
import pandas as pd

GOLDEN = Path(__file__).resolve().parent / "golden" / "run_folder"
#: name -> (scene file in GOLDEN, options of simulate-box)
RUNS = {"sine": ("scene_sine.yaml", ["--settle", "3", "--snapshots", "1.5,3", "--seed", "3"]),
        "truck": ("scene_truck.yaml", ["--settle", "1", "--snapshots", "2,4", "--seed", "4"])}
#: keys that differ from run to run or from checkout to checkout
VOLATILE = {"wall_time_s", "settle_wall_time_s", "run_wall_time_s", "peachcal_version",
            "scene_file"}
RTOL = 1e-5
#: below this share of a field's largest magnitude a value is round-off (a spin that is
#: zero by symmetry, 3e-11 rad/s beside 0.087): compiled for another CPU it differs in
#: every digit (measured: NUMBA_CPU_NAME=sandybridge against the host's znver), so an
#: array is compared to within ROUND_OFF of its scale, 300x what was measured
ROUND_OFF = 1e-7


def _atol(golden):
    """The absolute tolerance of an array: ROUND_OFF of its largest magnitude."""
    return max(1e-12, ROUND_OFF * float(np.max(np.abs(golden), initial=0.0)))


def simulate(name, out):
    """Run simulate-box ``name`` of RUNS into ``out`` (in this process)."""
    from click.testing import CliRunner

    from peachcal.cli import main

    scene, options = RUNS[name]
    result = CliRunner().invoke(main, ["simulate-box", str(GOLDEN / "params.yaml"), "--scene",
                                       str(GOLDEN / scene), "--out", str(out), "--quiet",
                                       *options], catch_exceptions=False)
    assert result.exit_code == 0, result.output
    return out


def _same_doc(a, b, where):
    if isinstance(a, dict):
        assert isinstance(b, dict), where
        keys = set(a) - VOLATILE
        assert keys == set(b) - VOLATILE, (where, sorted(keys ^ (set(b) - VOLATILE)))
        for key in keys:
            _same_doc(a[key], b[key], f"{where}.{key}")
    elif isinstance(a, list):
        assert isinstance(b, list) and len(a) == len(b), where
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            _same_doc(x, y, f"{where}[{i}]")
    elif isinstance(a, float) and not isinstance(b, bool):
        assert isinstance(b, float | int), where
        assert math.isclose(a, b, rel_tol=RTOL, abs_tol=1e-12), (where, a, b)
    else:
        assert a == b and type(a) is type(b), (where, a, b)


def _same_frame(a, b, where):
    assert list(a.columns) == list(b.columns), where
    assert list(a.dtypes) == list(b.dtypes), where
    for column in a.columns:
        x, y = a[column].to_numpy(), b[column].to_numpy()
        if a[column].dtype.kind == "f":
            np.testing.assert_allclose(x, y, rtol=RTOL, atol=_atol(x), err_msg=f"{where}:{column}")
        else:
            assert (x == y).all(), f"{where}:{column}"


def assert_same_run(golden, new):
    """Every file of the run folder ``golden`` is in ``new`` with the same content (the
    module docstring), and ``new`` has no other."""
    names = sorted(p.name for p in golden.iterdir())
    figures = {"deformation_map.png", "deformation_ranges.png", "damage_map.png"}
    assert sorted({p.name for p in new.iterdir()} - figures) == names
    for name in names:
        a, b = golden / name, new / name
        if name.endswith(".csv"):
            _same_frame(pd.read_csv(a), pd.read_csv(b), name)
        elif name.endswith(".parquet"):
            _same_frame(pd.read_parquet(a), pd.read_parquet(b), name)
        elif name.endswith(".json"):
            _same_doc(json.loads(a.read_text()), json.loads(b.read_text()), name)
        elif name.endswith(".npz"):
            with np.load(a) as x, np.load(b) as y:
                assert sorted(x.files) == sorted(y.files), name
                _same_doc(json.loads(str(x["meta"])), json.loads(str(y["meta"])), "meta")
                for key in x.files:
                    if key != "meta":
                        assert x[key].shape == y[key].shape and x[key].dtype == y[key].dtype
                        np.testing.assert_allclose(x[key], y[key], rtol=RTOL,
                                                   atol=_atol(x[key]), err_msg=f"{name}:{key}")
        else:
            raise AssertionError(f"no comparison for {name}")
    for name in figures:
        assert (new / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", name


def test_a_sine_run_writes_the_same_folder(tmp_path):
    assert_same_run(GOLDEN / "sine", simulate("sine", tmp_path / "sine"))


def test_a_truck_run_writes_the_same_folder(tmp_path):
    assert_same_run(GOLDEN / "truck", simulate("truck", tmp_path / "truck"))


def _regenerate():
    """Rewrite the golden folders from this checkout (the figures left out)."""
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        for name in RUNS:
            folder = simulate(name, Path(tmp) / name)
            target = GOLDEN / name
            shutil.rmtree(target, ignore_errors=True)
            target.mkdir(parents=True)
            for path in folder.iterdir():
                if path.suffix != ".png":
                    shutil.copy(path, target / path.name)
            print(f"wrote {target}", file=sys.stderr)


if __name__ == "__main__":
    _regenerate()
