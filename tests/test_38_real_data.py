"""The real measured curves of data/real: every file reads with peachcal's readers,
carries its provenance, and data/real/README.md lists it with its licence. No fit
here (benchmarks/bench_real_data.py fits them)."""

import math
import warnings

import numpy as np
import pytest

from peachcal.errors import PeachcalWarning
from peachcal.lab.load import read_creep_csv, read_table

from .conftest import DATA

REAL = DATA / "real"
README = REAL / "README.md"
CREEP = sorted(p for p in REAL.glob("*.csv") if not p.name.endswith("_relaxation.csv"))
RELAXATION = sorted(REAL.glob("*_relaxation.csv"))
PROVENANCE = ("source", "source_commit", "licence", "expect", "source_fit")
EXPECTATIONS = {"flow", "no-flow", "too-short", "any", "relaxation"}


def _readme_line(name):
    lines = [line for line in README.read_text(encoding="utf-8").splitlines()
             if f"`{name}`" in line]
    assert lines, f"{name} is not listed in data/real/README.md"
    return lines[0]


def test_there_are_ten_curves_from_three_sources():
    sources = {read_table(p, {"time", "strain", "force"}).metadata["source"].split()[0]
               for p in CREEP + RELAXATION}
    assert len(CREEP) + len(RELAXATION) >= 10
    assert len(sources) >= 3, sources


@pytest.mark.parametrize("path", CREEP, ids=lambda p: p.name)
def test_creep_file_reads(path):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", PeachcalWarning)  # repeated time stamps averaged
        test = read_creep_csv(path)
    assert test.step_load and np.all(np.diff(test.t) > 0)
    assert test.specimen_height > 0 and test.specimen_diameter > 0
    assert np.all(np.isfinite(test.x)) and test.x[-1] > 0
    for key in PROVENANCE:
        assert test.metadata.get(key), (path.name, key)
    assert test.metadata["expect"] in EXPECTATIONS
    if "source_value" in test.metadata:
        assert float(test.metadata["source_value"]) > 0
        assert test.metadata["source_quantity"]
        assert test.metadata["source_value_from"] in ("published fit", "the source's data")


@pytest.mark.parametrize("path", RELAXATION, ids=lambda p: p.name)
def test_relaxation_file_reads(path):
    table = read_table(path, {"time", "force"})
    assert np.all(np.diff(table.columns["time"]) > 0)
    assert np.all(table.columns["force"] > 0)
    assert table.metadata["displacement_mm"] > 0
    for key in PROVENANCE:
        assert table.metadata.get(key), (path.name, key)
    relaxation = pytest.importorskip("peachcal.lab.relaxation")
    test = relaxation.read_relaxation_csv(path)
    assert len(test.t) == len(table.columns["time"])


@pytest.mark.parametrize("path", CREEP + RELAXATION, ids=lambda p: p.name)
def test_readme_lists_the_file_with_its_licence(path):
    licence = read_table(path, {"time", "strain", "force"}).metadata["licence"]
    short = licence.split()[0]  # "GPL-3.0", "MIT"
    line = _readme_line(path.name)
    assert short in line, (path.name, short, line)


def test_plate_conversion_keeps_the_compliance():
    """strain / (force / area) is the source's J(t): the nominal geometry cancels."""
    path = REAL / "pyrheo_ps190_creep.csv"
    table = read_table(path, {"time", "strain"})
    meta = table.metadata
    area = math.pi * meta["specimen_diameter_m"] ** 2 / 4
    compliance = table.columns["strain"] / (meta["force_N"] / area)
    # the source's first row: 0.2009 s, J = 2.61e-05 1/Pa
    assert table.columns["time"][0] == pytest.approx(0.2009)
    assert compliance[0] == pytest.approx(2.61e-05, rel=1e-6)
