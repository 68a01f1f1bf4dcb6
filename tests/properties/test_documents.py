"""Fuzzing the YAML documents: whatever a params.yaml or a scene file holds — the right
keys with wrong values, wrong keys, wrong shapes — the answer is a document or an
InputError naming the file, never another exception (which the CLI would print as a
traceback)."""

import warnings

import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from peachcal.box.scene import _KNOWN as SCENE_SCHEMA
from peachcal.box.scene import SceneFile, load_scene
from peachcal.errors import InputError, PeachcalWarning
from peachcal.params import load_params

FUZZ = settings(max_examples=150, deadline=None,
                suppress_health_check=[HealthCheck.function_scoped_fixture])

scalars = st.one_of(st.none(), st.booleans(), st.integers(-3, 5),
                    st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=5),
                    st.sampled_from(["kv", "burgers", "sine", "trace", "psd", "none", "fixed",
                                     "sampled", "single", "per-fruit", "columns", "packed",
                                     "astm-d4169-truck-2", "energy-linear", "force-power",
                                     "x", "z", "N/m", "1", "a\x00b", "../"]))
PARAMS_KEYS = ["creep", "friction", "dem", "fruit", "calibration", "model", "parameters",
               "value", "stderr", "unit", "k", "b", "t_rel", "mu", "kn", "cn", "ks", "cs",
               "dt", "density", "population", "specimens", "n_specimens", "load", "force_N",
               "duration_s", "offset_N"]
#: every key of the scene schema (box.scene), at any depth: the fuzz reaches them all
SCENE_KEYS = sorted({key for keys in SCENE_SCHEMA.values() for key in keys})
#: the sections of the scene schema, by dotted path
SCENE_SECTIONS = sorted(path for path in SCENE_SCHEMA if path)


def documents(keys):
    return st.recursive(
        scalars,
        lambda children: st.one_of(st.lists(children, max_size=3),
                                   st.dictionaries(st.sampled_from(keys), children,
                                                   max_size=4)),
        max_leaves=20)


def _valid_params():
    quantity = {"value": 1044.0, "stderr": 10.0, "unit": "N/m"}
    return {"creep": {"model": "kv", "parameters": {"k": quantity, "b": quantity,
                                                    "t_rel": quantity}},
            "dem": {n: dict(quantity) for n in ("kn", "cn", "ks", "cs", "mu", "dt")}}


def _read(reader, path, section=None):
    """Read ``path``: a document, or a one-line InputError naming the file (or a file it
    names) and, when ``section`` was changed, a key in that section."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", PeachcalWarning)
        try:
            reader(path)
        except InputError as exc:
            assert "\n" not in str(exc) and exc.file is not None
            if exc.file == path:
                assert str(path) in str(exc)
            if section is not None and exc.file == path:
                assert exc.key is not None and exc.key.startswith(section), (section, exc)


def _shipped_scene(data_dir):
    """The shipped scene with a bruise model, so that every section of the schema is in it."""
    doc = yaml.safe_load((data_dir / "scenes" / "pinto2018.yaml").read_text())
    doc["damage"] = {"bruise_model": {"kind": "energy-linear", "b_mm3_J": 1.0,
                                      "source": "a test"}}
    return doc


def _section(doc, dotted):
    for part in dotted.split("."):
        doc = doc.setdefault(part, {})
    return doc


@FUZZ
@given(doc=documents(PARAMS_KEYS))
def test_arbitrary_params_documents(tmp_path, doc):
    path = tmp_path / "params.yaml"
    path.write_text(yaml.safe_dump(doc))
    _read(load_params, path)


@FUZZ
@given(section=st.sampled_from(["creep", "dem"]), key=st.sampled_from(PARAMS_KEYS),
       value=documents(PARAMS_KEYS))
def test_one_wrong_entry_in_a_valid_params_document(tmp_path, section, key, value):
    doc = _valid_params()
    doc[section][key] = value
    path = tmp_path / "params.yaml"
    path.write_text(yaml.safe_dump(doc))
    _read(load_params, path)


@FUZZ
@given(doc=documents(SCENE_KEYS))
def test_arbitrary_scene_documents(tmp_path, doc):
    path = tmp_path / "scene.yaml"
    path.write_text(yaml.safe_dump(doc))
    _read(load_scene, path)


@FUZZ
@given(section=st.sampled_from(SCENE_SECTIONS), key=st.sampled_from(SCENE_KEYS),
       value=documents(SCENE_KEYS))
def test_one_wrong_entry_in_the_shipped_scene(tmp_path, data_dir, section, key, value):
    doc = _shipped_scene(data_dir)
    _section(doc, section)[key] = value
    path = tmp_path / "scene.yaml"
    path.write_text(yaml.safe_dump(doc))
    _read(load_scene, path, section)


def test_the_fuzz_covers_every_key_of_the_scene_schema():
    """SCENE_KEYS come from the schema: a key added to box.scene is fuzzed at once."""
    assert {"packing", "packed_overlap_share", "damage", "bruise_model", "dt_s", "grms_g",
            "kurtosis", "axes", "axis_scales", "sample_rate_Hz", "poisson_ratio",
            "significant_bruise_mm3"} <= set(SCENE_KEYS)
    assert set(SceneFile.model_fields) <= set(SCENE_KEYS)
    assert "damage.bruise_model" in SCENE_SECTIONS and "box.wall" in SCENE_SECTIONS


_MAPPINGS = {"box", "layout", "wall", "fruit", "excitation", "damage", "bruise_model", "run",
             "assumptions"}
_EVERY_KEY = [(section, key) for section, keys in SCENE_SCHEMA.items() for key in keys]


@pytest.mark.parametrize(("section", "key"), _EVERY_KEY,
                         ids=[f"{s}.{k}".lstrip(".") for s, k in _EVERY_KEY])
def test_every_scene_key_with_a_wrong_value_is_named(tmp_path, data_dir, section, key):
    """A value of the wrong kind under each key of the schema (a mapping where a value
    belongs, a number where a mapping or a list belongs) is an InputError naming it."""
    doc = _shipped_scene(data_dir)
    target = _section(doc, section) if section else doc
    target[key] = 5 if key in _MAPPINGS else {"bad": 1}
    path = tmp_path / "scene.yaml"
    path.write_text(yaml.safe_dump(doc))
    dotted = f"{section}.{key}".lstrip(".")
    with pytest.raises(InputError) as info:
        load_scene(path)
    assert info.value.file == path and info.value.key is not None
    assert info.value.key.startswith(dotted), (dotted, str(info.value))
    assert "\n" not in str(info.value) and f"[{info.value.key}]" in str(info.value)
