"""Readers: good files in SI, and every kind of bad input as one InputError naming
the file, the line and the key."""

import pickle

import numpy as np
import pytest

from peachcal.errors import InputError, PeachcalError
from peachcal.lab.load import read_creep_csv, read_friction_csv
from peachcal.units import SUFFIX_TO_SI, split_unit

STEP = "# force_N: 2.5\ntime_s,displacement_mm\n0,0\n0.1,0.01\n0.2,0.02\n"


def test_unit_suffixes_map_to_si():
    assert split_unit("displacement_mm") == ("displacement", 1e-3)
    assert split_unit("time_min") == ("time", 60.0)
    assert split_unit("hanging_mass_g") == ("hanging_mass", 1e-3)
    assert split_unit("hanging_mass_kg") == ("hanging_mass", 1.0)
    assert split_unit("g_m_s2") == ("g", 1.0)
    assert split_unit("strain") == ("strain", 1.0)
    assert SUFFIX_TO_SI["_um"] == 1e-6


def test_step_file_reads_in_si(write):
    test = read_creep_csv(write("a.csv", STEP))
    assert test.step_load and test.nominal_force == 2.5
    np.testing.assert_allclose(test.x, [0, 1e-5, 2e-5])
    assert test.sample_id == "a"


def test_metadata_is_kept_and_suffixed_keys_are_si(write):
    text = "# sample_id: P7\n# cultivar: Rubimel\n# specimen_height_m: 0.012\n" + STEP
    test = read_creep_csv(write("a.csv", text))
    assert test.metadata["cultivar"] == "Rubimel" and test.sample_id == "P7"
    assert test.specimen_height == 0.012


def test_strain_converts_through_height(write):
    text = "# force_N: 2.5\n# specimen_height_m: 0.012\ntime_s,strain\n0,0\n1,0.1\n2,0.2\n"
    np.testing.assert_allclose(read_creep_csv(write("a.csv", text)).x, [0, 0.0012, 0.0024])


def test_force_column_is_the_history(write):
    text = "time_s,displacement_m,force_N\n-1,0,0\n0,0,2.5\n1,1e-4,2.5\n2,2e-4,0\n"
    test = read_creep_csv(write("a.csv", text))
    assert not test.step_load
    np.testing.assert_array_equal(test.force, [0, 2.5, 2.5, 0])
    assert test.load_duration == 1.0


def test_friction_masses_with_tare_and_container(write):
    text = ("# tare_N: 0.3\n# container_mass_kg: 0.05\n"
            "trial,normal_mass_kg,hanging_mass_kg\n1,1.0,0.45\n2,0.5,0.2\n")
    test = read_friction_csv(write("f.csv", text))
    np.testing.assert_allclose(test.normal, [9.80665, 4.903325])
    np.testing.assert_allclose(test.shear, [0.5 * 9.80665 - 0.3, 0.25 * 9.80665 - 0.3])
    assert test.from_masses


def test_friction_forces(write):
    text = "normal_force_N,shear_force_N\n10,5\n20,10.2\n"
    test = read_friction_csv(write("f.csv", text))
    np.testing.assert_allclose(test.shear, [5, 10.2])


def test_shipped_files_all_read(data_dir):
    for path in sorted((data_dir / "creep").glob("*.csv")):
        test = read_creep_csv(path)
        assert len(test.t) >= 3000 and test.nominal_force == pytest.approx(2.5)
    assert len(read_friction_csv(data_dir / "friction" / "shear_box.csv").normal) == 21
    for path in sorted((data_dir / "protocols").glob("*.csv")):
        test = read_creep_csv(path)
        assert not test.step_load and test.baseline.any() and test.nominal_force == 2.5


BAD_CREEP = [
    # (content, expected fragment, line, key)
    ("", "empty file", None, None),
    ("# force_N: 2.5\n", "empty file", None, None),
    ("# force_N: 2.5\ntime_s,displacement_mm\n", "no data rows", 2, None),
    ("# force_N: 2.5\ntime_s,depth_mm\n0,0\n", "unknown column 'depth_mm'", 2, "depth_mm"),
    ("# force_N: 2.5\ntime,displacement_mm\n0,0\n", "no unit suffix on 'time'", None, "time"),
    ("# force_N: 2.5\ntime_s\n0\n1\n", "missing column", None, "displacement"),
    ("# force_N: 2.5\ndisplacement_mm\n0\n1\n", "missing column 'time'", None, "time"),
    ("# force_N: 2.5\ntime_s,displacement_mm\n0,0\n1,nan\n", "'nan' is not a finite", 4,
     "displacement_mm"),
    ("# force_N: 2.5\ntime_s,displacement_mm\n0,0\n1,abc\n", "'abc' is not a finite", 4,
     "displacement_mm"),
    ("# force_N: 2.5\ntime_s,displacement_mm\n0,0\n1,\n", "empty value", 4, "displacement_mm"),
    ("# force_N: 2.5\ntime_s,displacement_mm\n0,0\n2,1\n1,2\n", "time must increase", 5,
     "time_s"),
    # a repeated time stamp is averaged (tests/test_31_protocols.py), going back is not
    ("# force_N: 2.5\ntime_s,displacement_mm\n0,0\n1,1\n1,2\n0.5,3\n", "sort the rows", 6,
     "time_s"),
    ("# force_N: 0\ntime_s,displacement_mm\n0,0\n1,1\n", "must be positive", None, "force_N"),
    ("# force_N: -2.5\ntime_s,displacement_mm\n0,0\n1,1\n", "must be positive", None,
     "force_N"),
    ("# force_N: heavy\ntime_s,displacement_mm\n0,0\n", "not a number", 1, "force_N"),
    ("time_s,displacement_mm\n0,0\n1,1\n", "no load", None, "force_N"),
    ("time_s,displacement_mm,force_N\n0,0,1\n1,1,-1\n", "negative force", 3, "force_N"),
    ("time_s,displacement_mm,force_N\n0,0,0\n1,1,0\n", "no row carries a positive load", None,
     "force_N"),
    ("# force_N: 2.5\ntime_s,strain\n0,0\n1,0.1\n", "strain needs", None, "strain"),
    ("# force_N: 2.5\ntime_s,displacement_mm\n0,0,5\n1,1\n", "expected 2 fields, saw 3", 3,
     None),
    ("# force_N: 2.5\ntime_s,displacement_mm,displacement_m\n0,0,0\n", "given twice", 2,
     "displacement_m"),
    ("# force_N: 2.5\ntime_s,displacement_mm,force_N\n0,0,2.5\n", "both", None, "force_N"),
]


@pytest.mark.parametrize(("content", "fragment", "line", "key"), BAD_CREEP)
def test_bad_creep_input_names_file_line_key(write, content, fragment, line, key):
    path = write("bad.csv", content)
    with pytest.raises(InputError) as info:
        read_creep_csv(path)
    err = info.value
    assert fragment in str(err)
    assert err.file == path and err.row == line and err.key == key
    assert str(err).startswith(f"{path}") and "\n" not in str(err)


def test_directory_and_binary_are_refused(tmp_path, write):
    with pytest.raises(InputError, match="is a directory"):
        read_creep_csv(tmp_path)
    with pytest.raises(InputError, match="binary file"):
        read_creep_csv(write("b.csv", b"\x89PNG\r\n\x1a\n\x00\x00"))
    with pytest.raises(InputError, match="not UTF-8"):
        read_creep_csv(write("c.csv", b"time_s,displacement_mm\n\xff\xfe1,2\n"))
    with pytest.raises(InputError, match="no such file"):
        read_creep_csv(tmp_path / "missing.csv")


BAD_FRICTION = [
    ("normal_force_N,shear_force_N\n0,1\n1,1\n", "normal load must be positive", 2,
     "normal_force_N"),
    ("# tare_N: 5\nnormal_force_N,shear_force_N\n10,6\n10,4\n", "below zero", 4,
     "shear_force_N"),
    ("normal_force_N,hanging_mass_kg\n1,1\n2,2\n", "mixes force and mass", None, None),
    ("normal_mass_kg\n1\n2\n", "missing column 'hanging_mass'", None, "hanging_mass"),
    ("normal_force_N,shear_force_N\n10,5\n", "at least 2", None, None),
    ("# tare_N: -1\nnormal_force_N,shear_force_N\n10,5\n20,9\n", "tare_N must be >= 0", None,
     "tare_N"),
]


@pytest.mark.parametrize(("content", "fragment", "line", "key"), BAD_FRICTION)
def test_bad_friction_input(write, content, fragment, line, key):
    with pytest.raises(InputError) as info:
        read_friction_csv(write("bad.csv", content))
    assert fragment in str(info.value)
    assert info.value.row == line and info.value.key == key


def test_input_error_message_pickles_and_is_a_value_error():
    err = InputError("time must increase", file="a.csv", row=7, key="time_s")
    assert str(err) == "a.csv:7 [time_s]: time must increase"
    assert isinstance(err, ValueError) and isinstance(err, PeachcalError)
    back = pickle.loads(pickle.dumps(err))
    assert str(back) == str(err) and back.row == 7
    assert str(InputError("bad")) == "<input>: bad"


def test_an_argument_named_in_an_error_is_spelled_by_the_caller():
    err = InputError("`dt` must be positive, got 0.0 (or leave out `dt`)", argument="dt")
    assert str(err) == "<input> [dt]: dt must be positive, got 0.0 (or leave out dt)"
    assert err.spelled({"dt": "--dt"}) == ("<input> [--dt]: --dt must be positive, got 0.0 "
                                           "(or leave out --dt)")
    back = pickle.loads(pickle.dumps(err))
    assert back.argument == "dt" and back.spelled({"dt": "--dt"}) == err.spelled({"dt": "--dt"})
    # a key, where there is one, is shown instead of the argument
    keyed = InputError("`calibrate_on` 700 s is not measured", file="m.csv", key="duration_s",
                       argument="calibrate_on")
    assert keyed.spelled({"calibrate_on": "--calibrate-on"}) == (
        "m.csv [duration_s]: --calibrate-on 700 s is not measured")
