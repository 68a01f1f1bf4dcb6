"""Test protocols: a pre-load sample at t = 0, a load that lands between two samples,
creep-recovery files, repeated time stamps, and the shipped data/protocols files."""

import dataclasses
import importlib.util
import warnings

import numpy as np
import pytest

from peachcal.errors import InputError, PeachcalWarning
from peachcal.lab.diagnose import diagnose_creep
from peachcal.lab.fit import EXTRA_TERMS, fit_creep
from peachcal.lab.load import read_creep_csv
from peachcal.lab.synthetic import creep_test, write_creep_csv

PAPER = {"k": 1044.0, "b": 38750.0}
INSTANT = {**PAPER, "k_inst": 5000.0}


def _quiet(function, *args, **kwargs):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", PeachcalWarning)
        return function(*args, **kwargs)


def _within(fit, truth, n_sigma=3.0):
    for name, value in truth.items():
        p = fit.parameters[name]
        assert p.stderr is not None and abs(p.value - value) < n_sigma * p.stderr, (
            name, p.value, p.stderr, value)


def _make_data():
    path = pytest.importorskip("pathlib").Path(__file__).parents[1] / "tools" / "make_data.py"
    spec = importlib.util.spec_from_file_location("make_data", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_onset_is_an_extra_term():
    assert EXTRA_TERMS["onset"].name == "t_on" and EXTRA_TERMS["onset"].unit == "s"


# --- a pre-load sample at t = 0 of a declared step --------------------------------------


@pytest.mark.parametrize("seed", [1, 2])
def test_preload_row_at_t0_is_baseline_not_step_response(write, seed):
    """The issue: x = 0 at t = 0, then the instantaneous jump. Read from a file, the fit
    recovers k_inst, k, b and the diagnosis names instantaneous elasticity, as it does
    without the row."""
    test = creep_test(INSTANT, model="kv-instant", preload=True, seed=seed)
    assert test.step_load and test.x[0] == pytest.approx(0.0, abs=1e-5)
    assert test.x[1] > 4e-4  # the jump comes with the second row
    path = write("pre.csv", "")
    write_creep_csv(path, test)
    read = read_creep_csv(path)
    assert read.zero_sample == 0 and not read.baseline.any() and read.onset_window is None
    for case in (read, dataclasses.replace(read, t=read.t[1:], x=read.x[1:],
                                           force=read.force[1:])):
        fit = _quiet(fit_creep, case, "kv-instant")
        _within(fit, INSTANT)
        assert not fit.residual_tests["structured"]
        diagnosis, _ = _quiet(diagnose_creep, case)
        assert diagnosis["effects"] == ["instantaneous-elasticity"], diagnosis["candidates"]


def test_t0_sample_after_the_jump_is_still_step_response():
    """A t = 0 row that already carries the jump (every earlier file) fits as a jump at t = 0."""
    test = creep_test(INSTANT, model="kv-instant", seed=3)
    assert test.x[0] > 4e-4
    fit = _quiet(fit_creep, test, "kv-instant")
    _within(fit, INSTANT)
    assert fit.curve[0] == pytest.approx(test.x[0], abs=1e-5)


# --- a load that lands between two samples ----------------------------------------------


@pytest.mark.parametrize("model", ["kv", "kv-instant"])
def test_onset_between_samples_is_located(write, model):
    """10 Hz samples, the load lands at t = 30.04 s: the fit locates it within a
    sample interval and recovers k, b."""
    truth = PAPER if model == "kv" else INSTANT
    test = creep_test(truth, model=model, baseline=30.0, onset=0.04, seed=7)
    test = dataclasses.replace(test, t=test.t + 30.0)
    path = write("onset.csv", "")
    write_creep_csv(path, test)
    read = read_creep_csv(path)
    assert read.onset_window == pytest.approx((30.0, 30.1))
    assert read.baseline.sum() == 301 and read.t[read.onset_index] == pytest.approx(30.1)
    fit = _quiet(fit_creep, read, model)
    assert fit.extras == ("onset",)
    t_on = fit.parameters["t_on"]
    assert abs(t_on.value - 30.04) < 0.1 and 30.0 <= t_on.value <= 30.1
    _within(fit, truth)
    assert not fit.residual_tests["structured"]


def test_onset_can_be_left_out_and_is_refused_without_a_window():
    test = creep_test(PAPER, baseline=10.0, onset=0.05, seed=2)
    assert "t_on" not in _quiet(fit_creep, test, "kv", locate_onset=False).parameters
    with pytest.raises(InputError, match="onset term needs"):
        fit_creep(creep_test(PAPER, seed=2), "kv", ("onset",))


def test_a_ramped_load_has_no_onset_window():
    """A load that rises over many samples is already a ramp in the record."""
    assert creep_test(PAPER, baseline=10.0, recovery=60.0, ramp=2.0).onset_window is None


# --- creep-recovery ---------------------------------------------------------------------


def test_creep_recovery_file_reads_fits_and_has_its_segments(write):
    truth = {**PAPER, "b_flow": 300.0 * 1044.0 / 0.08}
    test = creep_test(truth, model="burgers", baseline=30.0, duration=300.0, recovery=300.0,
                      seed=11)
    path = write("rec.csv", "")
    write_creep_csv(path, test)
    read = read_creep_csv(path)
    seg = read.segments
    assert not read.step_load
    assert seg["baseline"].sum() == 300 and seg["loaded"].sum() == 3000
    assert seg["recovery"].sum() == 3001
    assert (seg["baseline"] ^ seg["loaded"] ^ seg["recovery"]).all()
    assert read.t[seg["recovery"]][0] == pytest.approx(300.0)
    assert read.load_duration == pytest.approx(299.9)
    fit = _quiet(fit_creep, read, "burgers")
    _within(fit, truth)
    assert not fit.residual_tests["structured"]
    # the flow is irrecoverable: the fit leaves F * 300 s / b_flow at the end of recovery
    assert fit.curve[-1] == pytest.approx(2.5 * 300.0 / truth["b_flow"], rel=0.05)
    kv = _quiet(fit_creep, read, "kv")
    assert kv.residual_tests["structured"]  # recovery shows what KV misses


# --- repeated time stamps ---------------------------------------------------------------


def test_repeated_time_stamps_are_averaged_with_a_warning(write):
    text = ("time_s,displacement_mm,force_N\n0,0,0\n1,0.1,2.5\n1,0.3,2.5\n2,0.4,2.5\n"
            "2,0.5,2.5\n2,0.6,2.5\n")
    path = write("rep.csv", text)
    with pytest.warns(PeachcalWarning, match=r"rep\.csv:4 \[time_s\]: 3 row\(s\) repeat"):
        test = read_creep_csv(path)
    np.testing.assert_allclose(test.t, [0, 1, 2])
    np.testing.assert_allclose(test.x, [0, 2e-4, 5e-4])
    np.testing.assert_allclose(test.force, [0, 2.5, 2.5])


def test_time_going_back_stays_an_error(write):
    path = write("back.csv", "# force_N: 2.5\ntime_s,displacement_mm\n0,0\n2,1\n2,1\n1,2\n")
    with pytest.raises(InputError, match="sort the rows by time") as info:
        read_creep_csv(path)
    assert info.value.row == 6 and info.value.key == "time_s"


# --- shipped files ----------------------------------------------------------------------


def test_shipped_protocol_files_read_fit_and_match_their_truth(data_dir):
    make_data = _make_data()
    assert set(make_data.PROTOCOLS) == {"R01", "B01"}
    for sample, (effect, model, _) in make_data.PROTOCOLS.items():
        test = read_creep_csv(data_dir / "protocols" / f"{sample}.csv")
        assert not test.step_load and test.baseline.sum() >= 300
        assert test.onset_window is not None
        assert "synthetic" in test.metadata["source"]
        fit = _quiet(fit_creep, test, model)
        assert fit.converged and not fit.residual_tests["structured"], sample
        assert abs(fit.parameters["t_on"].value - make_data.ONSET_S[sample]) < 0.1
        diagnosis, _ = _quiet(diagnose_creep, test)
        assert diagnosis["effects"][0] == effect, (sample, diagnosis["candidates"])
    recovery = read_creep_csv(data_dir / "protocols" / "R01.csv")
    assert recovery.recovery.sum() >= 3000
