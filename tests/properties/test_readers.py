"""Fuzzing the readers: whatever bytes or text arrive, the answer is a record or an
InputError, never another exception (which the CLI would print as a traceback)."""

import warnings

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from peachcal.errors import InputError, PeachcalWarning
from peachcal.lab.load import read_creep_csv, read_friction_csv
from peachcal.params import load_params

READERS = (read_creep_csv, read_friction_csv, load_params)
FUZZ = settings(max_examples=150, deadline=None,
                suppress_health_check=[HealthCheck.function_scoped_fixture])

csv_cell = st.one_of(st.floats(allow_nan=True, allow_infinity=True).map(repr),
                     st.integers(-5, 5).map(str), st.text(max_size=4), st.just(""))
csv_line = st.lists(csv_cell, min_size=0, max_size=4).map(",".join)
headers = st.sampled_from(["time_s,displacement_mm", "time_s,displacement_mm,force_N",
                           "time_s,strain", "normal_force_N,shear_force_N",
                           "trial,normal_mass_kg,hanging_mass_kg", "time,x"])
metadata = st.sampled_from(["", "# force_N: 2.5\n", "# force_N: -1\n", "# tare_N: 0.3\n",
                            "# specimen_height_m: 0.012\n", "# force_N: x\n"])
lab_like = st.builds(lambda m, h, rows: m + h + "\n" + "\n".join(rows), metadata, headers,
                     st.lists(csv_line, max_size=8))


def _read_all(path):
    for reader in READERS:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", PeachcalWarning)
            try:
                reader(path)
            except InputError as exc:
                assert "\n" not in str(exc)


@FUZZ
@given(data=st.binary(max_size=300))
def test_arbitrary_bytes(tmp_path, data):
    path = tmp_path / "fuzz.csv"
    path.write_bytes(data)
    _read_all(path)


@FUZZ
@given(text=st.text(max_size=300))
def test_arbitrary_text(tmp_path, text):
    path = tmp_path / "fuzz.csv"
    path.write_text(text, encoding="utf-8")
    _read_all(path)


@FUZZ
@given(text=lab_like)
def test_lab_like_text(tmp_path, text):
    path = tmp_path / "fuzz.csv"
    path.write_text(text, encoding="utf-8")
    _read_all(path)
