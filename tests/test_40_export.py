"""params.yaml: documents, exact round trip, merging, validation naming the key."""

import copy

import pytest
import yaml

from peachcal.errors import InputError, PeachcalWarning
from peachcal.files import dump_yaml, write_atomic
from peachcal.lab.documents import creep_document, friction_document, fruit_section
from peachcal.lab.fit import fit_creep, fit_friction
from peachcal.lab.synthetic import creep_test, friction_test
from peachcal.params import load_params, merge_params, validate_params

PAPER = {"k": 1044.0, "b": 38750.0}


@pytest.fixture(scope="module")
def creep_doc():
    return creep_document([fit_creep(creep_test(PAPER, seed=s), "kv") for s in range(3)])


@pytest.fixture(scope="module")
def friction_doc():
    return friction_document(fit_friction([friction_test(seed=1)]))


def test_creep_document_has_the_contract_keys(creep_doc):
    assert creep_doc["model"] == "kv"
    assert set(creep_doc["parameters"]) == {"k", "b", "t_rel"}
    for p in creep_doc["parameters"].values():
        assert set(p) == {"value", "stderr", "unit"}
    assert set(creep_doc["statistics"]) >= {"rmse", "r2", "aic", "bic", "n"}
    assert "structured" in creep_doc["diagnosis"]
    assert len(creep_doc["specimens"]) == 3
    pop = creep_doc["population"]["parameters"]["k"]
    assert set(pop) == {"mean", "sd", "cv", "unit"} and pop["cv"] == pytest.approx(
        pop["sd"] / pop["mean"])
    spec = creep_doc["specimens"][0]
    assert set(spec["provenance"]) == {"file", "sha256", "peachcal_version", "timestamp",
                                       "model"}
    assert "k,b" in spec["correlations"]


def test_friction_document_has_the_contract_keys(friction_doc):
    assert friction_doc["parameters"]["offset_N"] is None
    mu = friction_doc["parameters"]["mu"]
    assert mu["unit"] == "1" and mu["ci95"][0] < mu["value"] < mu["ci95"][1]


def test_yaml_round_trip_is_exact(creep_doc, friction_doc, tmp_path):
    doc = merge_params(None, {"creep": creep_doc, "friction": friction_doc})
    path = tmp_path / "params.yaml"
    write_atomic(path, dump_yaml(doc))
    assert load_params(path) == doc


def test_second_fit_merges_into_the_same_file(creep_doc, friction_doc, tmp_path):
    path = tmp_path / "params.yaml"
    write_atomic(path, dump_yaml(merge_params(path, {"creep": creep_doc})))
    merged = merge_params(path, {"friction": friction_doc})
    assert merged["creep"] == creep_doc and merged["friction"] == friction_doc
    assert list(merged) == ["peachcal", "creep", "friction"]


def _broken(doc, dotted, value):
    doc = copy.deepcopy(doc)
    *parents, last = dotted.split(".")
    node = doc
    for key in parents:
        node = node[key]
    if value is KeyError:
        del node[last]
    else:
        node[last] = value
    return doc


@pytest.mark.parametrize(("dotted", "value", "key"), [
    ("creep.parameters.k.value", "stiff", "creep.parameters.k.value"),
    ("creep.parameters.k.value", -5.0, "creep.parameters.k.value"),
    ("creep.parameters.b.stderr", -1.0, "creep.parameters.b.stderr"),
    ("creep.parameters.b.unit", KeyError, "creep.parameters.b.unit"),
    ("creep.parameters.t_rel", KeyError, "creep.parameters.t_rel"),
    ("creep.model", "maxwell", "creep.model"),
    ("friction.parameters.mu.value", float("nan"), "friction.parameters.mu.value"),
    ("friction.parameters", [], "friction.parameters"),
    ("frcition", {}, "frcition"),
])
def test_validation_names_the_offending_key(creep_doc, friction_doc, dotted, value, key):
    doc = {"creep": creep_doc, "friction": friction_doc}
    with pytest.raises(InputError) as info:
        validate_params(_broken(doc, dotted, value), "p.yaml")
    assert info.value.key == key and str(info.value).startswith(f"p.yaml [{key}]")


def test_malformed_yaml_names_the_line(write):
    path = write("params.yaml", "creep:\n  model: kv\n  parameters: [unclosed\n")
    with pytest.raises(InputError, match="malformed YAML") as info:
        load_params(path)
    assert info.value.row is not None
    with pytest.raises(InputError, match="empty params file"):
        load_params(write("empty.yaml", ""))
    with pytest.raises(InputError, match="top"):
        load_params(write("list.yaml", "- 1\n- 2\n"))


def test_papers_density_warns_and_is_kept(creep_doc):
    doc = {"creep": creep_doc,
           "fruit": {"density": {"value": 132.0, "stderr": None, "unit": "kg/m^3"}}}
    with pytest.warns(PeachcalWarning, match="132 kg/m\\^3 is outside"):
        out = validate_params(doc)
    assert out["fruit"]["density"]["value"] == 132.0


def test_fruit_section_from_creep_metadata(write):
    from peachcal.lab.load import read_creep_csv

    base = "# force_N: 2.5\ntime_s,displacement_mm\n0,0\n1,1\n2,1.5\n"
    tests = [read_creep_csv(write(f"{i}.csv", f"# fruit_density_kg_m3: {d}\n" + base))
             for i, d in enumerate((1020, 1040))]
    section = fruit_section(tests)
    assert section["density"]["value"] == 1030 and section["density"]["n"] == 2
    assert "diameter" not in section


def test_write_atomic_leaves_nothing_on_failure(tmp_path):
    target = tmp_path / "x.yaml"

    class Boom:
        def __str__(self):
            raise RuntimeError("boom")

    with pytest.raises(TypeError):
        write_atomic(target, Boom())
    assert list(tmp_path.iterdir()) == []


def test_yaml_is_plain_safe_yaml(creep_doc):
    text = dump_yaml({"creep": creep_doc})
    assert "!!" not in text and yaml.safe_load(text)["creep"] == creep_doc
