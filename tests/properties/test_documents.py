"""Fuzzing the YAML documents: whatever a params.yaml or a scene file holds — the right
keys with wrong values, wrong keys, wrong shapes — the answer is a document or an
InputError naming the file, never another exception (which the CLI would print as a
traceback)."""

import warnings

import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from peachcal.box.scene import load_scene
from peachcal.errors import InputError, PeachcalWarning
from peachcal.params import load_params

FUZZ = settings(max_examples=150, deadline=None,
                suppress_health_check=[HealthCheck.function_scoped_fixture])

scalars = st.one_of(st.none(), st.booleans(), st.integers(-3, 5),
                    st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=5),
                    st.sampled_from(["kv", "burgers", "sine", "trace", "fixed", "per-fruit",
                                     "N/m", "1", "a\x00b", "../"]))
PARAMS_KEYS = ["creep", "friction", "dem", "fruit", "calibration", "model", "parameters",
               "value", "stderr", "unit", "k", "b", "t_rel", "mu", "kn", "cn", "ks", "cs",
               "dt", "density", "population", "specimens", "n_specimens", "load", "force_N",
               "duration_s", "offset_N"]
SCENE_KEYS = ["box", "layout", "columns", "rows", "layers", "wall", "kn_N_m", "fruit",
              "diameter_mean_m", "diameter_cv", "diameters", "material", "excitation", "kind",
              "frequency_Hz", "amplitude_m", "trace_csv", "run", "settle_s", "snapshots_s",
              "checkpoint_every_s", "assumptions", "scene"]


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


def _read(reader, path):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", PeachcalWarning)
        try:
            reader(path)
        except InputError as exc:
            assert "\n" not in str(exc) and str(path) in str(exc)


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
@given(section=st.sampled_from(["box", "fruit", "excitation", "run"]),
       key=st.sampled_from(SCENE_KEYS), value=documents(SCENE_KEYS))
def test_one_wrong_entry_in_the_shipped_scene(tmp_path, data_dir, section, key, value):
    doc = yaml.safe_load((data_dir / "scenes" / "pinto2018.yaml").read_text())
    doc[section][key] = value
    path = tmp_path / "scene.yaml"
    path.write_text(yaml.safe_dump(doc))
    _read(load_scene, path)
