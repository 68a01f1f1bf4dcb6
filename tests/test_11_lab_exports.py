"""What labs export: comma, semicolon and tab separators, decimal commas, units in
brackets (texture analysers, rheometers), the column map and ``--columns``; the same
numbers as peachcal's own comma file, or one InputError that names the separators."""

import json

import numpy as np
import pytest
from click.testing import CliRunner
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from peachcal.cli import main
from peachcal.errors import InputError
from peachcal.lab.columns import INSTRUMENT_HEADERS, parse_column_map, read_bracketed
from peachcal.lab.load import read_creep_csv, read_friction_csv, read_table
from peachcal.lab.synthetic import creep_test, write_creep_csv
from peachcal.units import G0, split_unit

CREEP = {"time", "displacement", "strain", "force"}
COMMA = ("# force_N: 2.5\n# specimen_height_m: 0.012\ntime_s,displacement_mm,force_N\n"
         "0,0,0\n0.5,1.25,2.5\n1,2.5e-1,2.5\n1.5,-0.125,0\n")


@pytest.fixture
def comma(write):
    return read_creep_csv(write("comma.csv", COMMA.replace("# force_N: 2.5\n", "")))


def _same(a, b):
    np.testing.assert_array_equal(a.t, b.t)
    np.testing.assert_array_equal(a.x, b.x)
    np.testing.assert_array_equal(a.force, b.force)
    assert a.specimen_height == b.specimen_height


SAME_NUMBERS = {
    "tab": ("# specimen_height_m: 0.012\ntime_s\tdisplacement_mm\tforce_N\n"
            "0\t0\t0\n0.5\t1.25\t2.5\n1\t2.5e-1\t2.5\n1.5\t-0.125\t0\n"),
    "semicolon": ("# specimen_height_m: 0.012\ntime_s;displacement_mm;force_N\n"
                  "0;0;0\n0.5;1.25;2.5\n1;2.5e-1;2.5\n1.5;-0.125;0\n"),
    "semicolon, decimal commas": ("# specimen_height_m: 0,012\ntime_s;displacement_mm;force_N\n"
                                  "0;0;0\n0,5;1,25;2,5\n1;2,5e-1;2,5\n1,5;-0,125;0\n"),
    "tab, decimal commas, spaces": ("# specimen_height_m: 0.012\n"
                                    "time_s\t displacement_mm\t force_N\n"
                                    "0\t0\t0\n0,5\t 1,25\t2,5\n1\t2,5e-1\t2,5\n"
                                    "1,5\t-0,125\t 0\n\n"),
    "quoted, semicolon, decimal commas": (
        '# specimen_height_m: 0.012\n"time_s";"displacement_mm";"force_N"\n'
        '0;0;0\n"0,5";"1,25";"2,5"\n1;2,5e-1;2,5\n1,5;-0,125;0\n'),
}


@pytest.mark.parametrize("name", SAME_NUMBERS)
def test_tab_semicolon_and_decimal_comma_files_read_to_the_comma_numbers(write, comma, name):
    test = read_creep_csv(write("export.csv", SAME_NUMBERS[name]))
    _same(test, comma)
    table = read_table(write("export.csv", SAME_NUMBERS[name]), CREEP)
    assert table.separator == ("\t" if "tab" in name else ";")
    assert table.decimal_comma == ("decimal" in name)


@settings(max_examples=40, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(values=st.lists(st.tuples(*[st.floats(allow_nan=False, allow_infinity=False)] * 3),
                       min_size=1, max_size=6))
def test_any_numbers_read_the_same_whatever_the_separator(write, values):
    """Random finite numbers (hypothesis) written as repr with each separator, and with
    decimal commas where the separator allows, read back to the same floats."""
    def text(separator, decimal_comma=False):
        rows = [separator.join(repr(v).replace(".", ",") if decimal_comma else repr(v)
                               for v in row) for row in values]
        return separator.join(["time_s", "displacement_m", "force_N"]) + "\n" + "\n".join(
            rows) + "\n"

    expected = np.array(values, dtype=float)
    for separator, decimal_comma in [(",", False), (";", False), ("\t", False), (";", True),
                                     ("\t", True)]:
        table = read_table(write("r.csv", text(separator, decimal_comma)), CREEP)
        assert table.separator == separator
        for i, quantity in enumerate(("time", "displacement", "force")):
            np.testing.assert_array_equal(table.columns[quantity], expected[:, i])


def test_a_separator_at_the_end_of_every_line_makes_no_column(write):
    table = read_table(write("t.csv", "Time (sec)\tDistance (mm)\t\n0\t0\t\n1\t0,5\t\n"), CREEP)
    assert set(table.columns) == {"time", "displacement"}
    with pytest.raises(InputError, match="'time_s displacement_mm' is one field"):
        read_table(write("s.csv", "time_s displacement_mm\n0 0\n1 1\n"), CREEP)


def test_comma_file_keeps_its_separator(write, comma):
    table = read_table(write("c.csv", COMMA.replace("# force_N: 2.5\n", "")), CREEP)
    assert table.separator == "," and not table.decimal_comma


def test_a_comma_inside_a_header_name_of_a_semicolon_file(write):
    """The header splits by semicolons and by commas; the first row says which."""
    text = "Time, elapsed;Distance, probe (mm)\n0;0\n1,5;0,25\n"
    table = read_table(write("a.csv", text), CREEP,
                       columns={"time_s": "Time, elapsed", "displacement": "Distance, probe"})
    assert table.separator == ";" and table.decimal_comma
    np.testing.assert_allclose(table.columns["time"], [0, 1.5])
    np.testing.assert_allclose(table.columns["displacement"], [0, 2.5e-4])


MIXED = [
    # (content, fragments, line)
    ("# force_N: 2.5\ntime_s\tdisplacement_mm\n0\t0\n0.5,1.25\n1\t2.5\n",
     ["header split by tabs (2 fields), this line by commas"], 4),
    ("# force_N: 2.5\ntime_s,displacement_mm\n0,0\n0.5;1.25\n",
     ["header split by commas (2 fields), this line by semicolons"], 4),
    ("# force_N: 2.5\ntime_s;displacement_mm\n0;0\n1;2\n0.5\t1.25\n",
     ["header split by semicolons (2 fields), this line by tabs"], 5),
    # a tab-separated header over comma-separated rows: the first row already differs
    ("time_s\tdisplacement_mm\tforce_N\n0,0,0\n1,1,2.5\n",
     ["header split by tabs (3 fields), this line by commas"], 2),
    ("# force_N: 2.5\ntime_s;displacement_mm\n0;0\n0,5;1.25\n",
     ["decimal commas ('0,5', line 4) and decimal points ('1.25', line 4)",
      "split by semicolons"], 4),
    # decimal commas in a comma-separated file: every number falls in two
    ("# force_N: 2.5\ntime_s,displacement_mm\n0,0,0,0\n0,5,1,25\n",
     ["expected 2 fields, saw 4 (split by commas)", "decimal commas?"], 3),
    ("# force_N: 2.5\ntime_s;displacement_mm\n0;0\n1;2;3\n",
     ["expected 2 fields, saw 3 (split by semicolons)"], 4),
]


@pytest.mark.parametrize(("content", "fragments", "line"), MIXED)
def test_mixed_separators_are_refused_naming_them(write, content, fragments, line):
    path = write("mixed.csv", content)
    with pytest.raises(InputError) as info:
        read_creep_csv(path)
    message = str(info.value)
    assert "\n" not in message and info.value.row == line and info.value.file == path
    for fragment in fragments:
        assert fragment in message, message


def test_tab_export_with_a_rheometer_header_is_no_longer_one_name(write):
    """The issue's file: a tab-separated export was refused with "no unit suffix on
    'Time\\tCreep Compliance'"; now each column is named by itself."""
    with pytest.raises(InputError) as info:
        read_creep_csv(write("r.csv", "Time\tCreep Compliance\n0\t0\n1\t2e-4\n"))
    assert str(info.value).startswith(f"{info.value.file} [Time]: no unit suffix on 'Time'")
    assert "\t" not in str(info.value)


def test_unknown_suffix_is_named_as_such_and_no_suffix_stays_so(write):
    with pytest.raises(InputError) as info:
        read_creep_csv(write("c.csv", "# force_N: 2.5\ntime_s,compliance_1_Pa\n0,0\n1,1\n"))
    assert "unknown unit suffix '_1_Pa' in 'compliance_1_Pa' (known: _C," in str(info.value)
    assert info.value.key == "compliance_1_Pa"
    with pytest.raises(InputError, match="unknown unit suffix '_sec' in 'time_sec'"):
        read_creep_csv(write("c.csv", "# force_N: 2.5\ntime_sec,displacement_mm\n0,0\n1,1\n"))
    with pytest.raises(InputError, match="no unit suffix on 'displacement'"):
        read_creep_csv(write("c.csv", "# force_N: 2.5\ntime_s,displacement\n0,0\n1,1\n"))
    assert split_unit("time_ms") == ("time", 1e-3)
    for name, quantities, suffix in [("time_sec", (), "'_sec'"), ("force_lbf", (), "'_lbf'"),
                                     ("stress_N_mm2", (), "'_N_mm2'"),
                                     ("displacement_2", {"displacement"}, "'_2'")]:
        with pytest.raises(InputError, match=f"unknown unit suffix {suffix} in '{name}'"):
            split_unit(name, quantities=quantities)
    for name in ("normal_force", "creep_compliance", "time"):
        with pytest.raises(InputError, match=f"no unit suffix on '{name}'"):
            split_unit(name)


def test_units_in_brackets_of_a_texture_analyser_export(write):
    """Stable Micro Systems Exponent: time in sec, force in gram-force, distance in mm,
    tab separated with decimal commas."""
    text = ("Time (sec)\tForce (g)\tDistance (mm)\n0,00\t0,0\t0,000\n"
            "0,50\t254,93\t0,032\n1,00\t254,93\t0,064\n")
    test = read_creep_csv(write("ta.csv", text))
    np.testing.assert_allclose(test.t, [0, 0.5, 1.0])
    np.testing.assert_allclose(test.force, [0, 254.93e-3 * G0, 254.93e-3 * G0])
    np.testing.assert_allclose(test.x, [0, 3.2e-5, 6.4e-5])
    assert test.force[1] == pytest.approx(2.5, rel=1e-5)


@pytest.mark.parametrize("entry", INSTRUMENT_HEADERS, ids=lambda h: h.header)
def test_every_known_instrument_header_reads_as_the_table_says(entry):
    allowed = {"time", "displacement", "strain", "force", "normal_force"}
    if entry.quantity is None:
        with pytest.raises(InputError, match="shear quantity"):
            read_bracketed(entry.header, allowed)
    else:
        quantity, factor = read_bracketed(entry.header, allowed)
        assert quantity == entry.quantity and factor == pytest.approx(entry.factor)


@pytest.mark.parametrize(("header", "fragment"), [
    ("Distance (N)", "N is a unit of force, displacement takes m, cm, mm"),
    ("Distance (in)", "unknown unit 'in' in 'Distance (in)'"),
    ("Creep Compliance [1/Pa]", "'Creep Compliance [1/Pa]' is a rheometer's shear quantity"),
    ("Depth (mm)", "unknown column 'Depth (mm)'"),
])
def test_bad_bracketed_headers_name_the_unit_or_column(write, header, fragment):
    path = write("b.csv", f"# force_N: 2.5\nTime [s];{header}\n0;0\n1;1\n")
    with pytest.raises(InputError) as info:
        read_creep_csv(path)
    assert fragment in str(info.value) and info.value.key == header and info.value.row == 2


RHEOMETER = ("# specimen_height_m: 0.012\n# force_N: 2.5\n"
             "Interval\tTime\tStrain\tCreep Compliance [1/Pa]\n"
             "1\t0\t0\t0\n1\t1\t0,001\t1e-4\n1\t2\t0,002\t2e-4\n")


def test_a_column_map_reads_the_mapped_headers_and_leaves_out_the_rest(write):
    path = write("rheo.csv", RHEOMETER)
    for columns in ("time_s=Time,strain=Strain", {"time_s": "Time", "strain": "Strain"},
                    "time_min=Time,strain=Strain"):
        test = read_creep_csv(path, columns=columns)
        scale = 60.0 if "min" in str(columns) else 1.0
        np.testing.assert_allclose(test.t, np.array([0, 1, 2]) * scale)
        np.testing.assert_allclose(test.x, [0, 0.012e-3, 0.024e-3])
    table = read_table(path, CREEP, columns="time_s=Time,strain=Strain")
    assert table.raw_names == {"time": "Time", "strain": "Strain"}


def test_a_column_map_with_units_in_brackets(write):
    path = write("m.csv", "Zeit [s];Weg (mm);Kraft (N)\n0;0;2,5\n1;0,5;2,5\n")
    table = read_table(path, CREEP, columns="time=Zeit,displacement=Weg,force_N=Kraft")
    np.testing.assert_allclose(table.columns["time"], [0, 1])
    np.testing.assert_allclose(table.columns["displacement"], [0, 5e-4])
    # a map to a header's words, without its unit
    table = read_table(path, CREEP, columns="time_s=Zeit,displacement_mm=Weg,force_N=Kraft")
    np.testing.assert_allclose(table.columns["displacement"], [0, 5e-4])
    with pytest.raises(InputError, match="its header says mm: write displacement=Weg"):
        read_table(path, CREEP, columns="displacement_m=Weg (mm),time_s=Zeit")


def test_friction_export_through_a_column_map(write):
    path = write("f.csv", "Trial;Normal load;Pull\n1;10;5,1\n2;20;10,2\n")
    test = read_friction_csv(path, columns="trial=Trial,normal_force_N=Normal load,"
                                           "shear_force_N=Pull")
    np.testing.assert_allclose(test.normal, [10, 20])
    np.testing.assert_allclose(test.shear, [5.1, 10.2])


@pytest.mark.parametrize(("columns", "fragment"), [
    ("time_s", "'time_s' is not PEACHCAL_NAME=HEADER"),
    ("time_s=Time,,strain=Strain", "'' is not PEACHCAL_NAME=HEADER"),
    ("time_s=Time,time_s=Strain", "maps 'time_s' twice"),
    ("time_s=Time,strain=Time", "maps 'Time' twice"),
    ("time_sec=Time", "unknown unit suffix '_sec'"),
])
def test_bad_column_maps_are_one_input_error(columns, fragment):
    with pytest.raises(InputError) as info:
        parse_column_map(columns)
    assert fragment in str(info.value) and info.value.argument == "columns"


def test_a_map_that_does_not_fit_the_file_is_named(write):
    path = write("rheo.csv", RHEOMETER)
    with pytest.raises(InputError, match="maps time_s to 'Zeit', which is not a column"):
        read_creep_csv(path, columns="time_s=Zeit,strain=Strain")
    with pytest.raises(InputError, match="whose header gives no unit: write time_<unit>=Time"):
        read_creep_csv(path, columns="time=Time,strain=Strain")
    with pytest.raises(InputError, match="expected displacement, force, strain, time"):
        read_creep_csv(path, columns="depth_mm=Time")


def test_metadata_decimal_comma_only_where_the_file_uses_them(write):
    text = "# force_N: 2,5\ntime_s;displacement_mm\n0;0\n1;0,5\n"
    assert read_creep_csv(write("a.csv", text)).nominal_force == 2.5
    with pytest.raises(InputError, match="metadata value '2,5' is not a number"):
        read_creep_csv(write("b.csv", "# force_N: 2,5\ntime_s,displacement_mm\n0,0\n1,1\n"))


def _invoke(*args):
    return CliRunner().invoke(main, [str(a) for a in args])


@pytest.fixture
def instrument_export(tmp_path):
    """A synthetic creep test (lab.synthetic.creep_test, seed 3) rewritten as a
    texture analyser would export it: tab separated, decimal commas, instrument headers."""
    path = tmp_path / "peachcal.csv"
    write_creep_csv(path, creep_test({"k": 1044.0, "b": 38750.0}, seed=3))
    lines = [line for line in path.read_text().splitlines() if not line.startswith("#")]
    assert lines[0] == "time_s,displacement_mm"
    rows = ["\t".join(v.replace(".", ",") for v in line.split(",")) for line in lines[1:]]
    export = tmp_path / "export.txt"
    export.write_text("# force_N: 2.5\nTime\tPosition\n" + "\n".join(rows) + "\n")
    return path, export


def test_cli_columns_reads_an_export_to_the_same_fit(instrument_export):
    plain, export = instrument_export
    r = _invoke("fit-creep", export, "--columns", "time_s=Time,displacement_mm=Position",
                "--json")
    assert r.exit_code == 0, r.output
    same = _invoke("fit-creep", plain, "--json")
    assert same.exit_code == 0, same.output
    fit, reference = json.loads(r.stdout), json.loads(same.stdout)
    for name in ("k", "b", "t_rel"):
        assert fit["parameters"][name]["value"] == pytest.approx(
            reference["parameters"][name]["value"], rel=1e-9)


@pytest.mark.parametrize(("spec", "fragment"), [
    ("time_s", "--columns 'time_s': 'time_s' is not PEACHCAL_NAME=HEADER"),
    ("time_s=Zeit,displacement_mm=Position", "--columns maps time_s to 'Zeit'"),
])
def test_cli_bad_columns_is_one_line_and_exit_2(instrument_export, spec, fragment):
    _, export = instrument_export
    r = _invoke("fit-creep", export, "--columns", spec)
    assert r.exit_code == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("peachcal: error: "), r.stderr
    assert fragment in lines[0] and "Traceback" not in r.output


def test_cli_fit_friction_columns(write):
    # made-up trials, mu = 0.512 with a deterministic scatter of +-0.05 N
    rows = "".join(f"{n}\t{0.512 * n + 0.05 * (-1) ** n:.3f}\tx\n".replace(".", ",")
                   for n in range(5, 45, 5))
    path = write("f.csv", "Normal Force (N)\tPull\tNote\n" + rows)
    r = _invoke("fit-friction", path, "--columns", "shear_force_N=Pull", "--json")
    assert r.exit_code == 0, r.output
    assert json.loads(r.stdout)["parameters"]["mu"]["value"] == pytest.approx(0.512, abs=0.01)
    bad = _invoke("fit-friction", path, "--columns", "=Pull")
    assert bad.exit_code == 2 and len(bad.stderr.strip().splitlines()) == 1


def test_a_column_the_map_left_out_is_named_when_its_quantity_is_missing(write):
    path = write("f.csv", "Normal (N)\tPull\n10\t5,1\n20\t10,2\n")
    with pytest.raises(InputError) as info:
        read_friction_csv(path, columns="shear_force_N=Pull")
    assert "missing column 'normal_force' (with a unit suffix, e.g. normal_force_N)" in str(
        info.value)
    assert "left out 'Normal (N)'" in str(info.value)


def test_a_field_over_the_csv_limit_is_one_input_error(write):
    path = write("long.csv", "# force_N: 2.5\ntime_s,displacement_mm\n0,0\n1," + "1" * 200_000)
    with pytest.raises(InputError) as info:
        read_creep_csv(path)
    assert info.value.row == 4 and "field larger than field limit" in str(info.value)
