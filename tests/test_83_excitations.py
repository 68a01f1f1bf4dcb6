"""The excitation kinds, one registry (box.excitation.EXCITATIONS): each kind is
checked when a scene is read, moves the box's walls, writes its summary block, names
its sensitivity inputs and says in words what moved the box."""

from dataclasses import replace

import numpy as np
import pytest

from peachcal.box import sensitivity
from peachcal.box.build import build_box
from peachcal.box.excitation import EXCITATIONS, excitation_of
from peachcal.box.scene import ExcitationSection, load_scene
from peachcal.errors import InputError
from tests.population import calibrated_population


@pytest.fixture(scope="module")
def params():
    return calibrated_population(rng_seed=3, cv=0.1, n=3)


def _config(kind, data_dir, tmp_path):
    if kind == "psd":
        return load_scene(data_dir / "scenes" / "truck_d4169.yaml")
    config = load_scene(data_dir / "scenes" / "pinto2018.yaml")
    if kind == "trace":
        t = np.linspace(0.0, 1.0, 101)
        path = tmp_path / "table.csv"
        path.write_text("time_s,accel_m_s2\n" + "".join(
            f"{a:.6g},{b:.6g}\n" for a, b in zip(t, 5.0 * np.sin(2 * np.pi * 12 * t),
                                                 strict=True)))
        config = replace(config, excitation="trace", trace_csv=str(path))
    return replace(config, excitation=kind)


def test_the_scene_schema_takes_every_kind_and_no_other():
    assert set(ExcitationSection.model_fields["kind"].annotation.__args__) == set(EXCITATIONS)


@pytest.mark.parametrize("kind", sorted(EXCITATIONS))
def test_each_kind_moves_the_box_and_says_what_it_did(kind, params, data_dir, tmp_path):
    config = _config(kind, data_dir, tmp_path)
    record = excitation_of(config)
    assert record.kind == kind
    record.check(config, ExcitationSection(kind=kind, profile=config.profile), tmp_path / "s")
    scene, _ = build_box(config, params, seed=1)
    moving = {wall.kind for wall in scene.walls}
    assert moving == ({"fixed"} if kind == "none" else
                      {"sine" if kind == "sine" else "stream" if kind == "psd" else "trace"})
    block, _ = record.summary(replace(config, snapshots=[2.0]), 1, keep=False)
    assert block["kind"] == kind
    assert record.describe(block)
    nominal = record.nominal(config)
    assert set(nominal) == set(record.inputs) and all(v > 0 for v in nominal.values())
    for name, (field, meaning) in record.inputs.items():
        assert sensitivity.INPUTS[name] == ("scene", meaning)
        assert hasattr(config, field)
        assert name in sensitivity.EXCITATION_INPUTS[kind]


def test_a_kind_refuses_a_scene_without_what_it_needs(data_dir, tmp_path):
    config = replace(load_scene(data_dir / "scenes" / "pinto2018.yaml"), excitation="trace")
    with pytest.raises(InputError, match="trace_csv"):
        EXCITATIONS["trace"].check(config, ExcitationSection(kind="trace"), tmp_path / "s")
    config = replace(config, excitation="psd", profile=None, psd_csv=None)
    with pytest.raises(InputError, match="profile"):
        EXCITATIONS["psd"].check(config, ExcitationSection(kind="psd"), tmp_path / "s")
