"""simulate-box --vtk: the fruits and walls as a VTK time series, read back with meshio
and checked against the run folder's tables; a resumed run keeps its frames."""

import xml.etree.ElementTree as ET

import meshio
import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner

from peachcal.box import run as box_run
from peachcal.box.run import run_box
from peachcal.box.scene import load_scene
from peachcal.cli import main
from peachcal.errors import InputError
from peachcal.params import load_params
from tests.test_81_run_folder import GOLDEN

OPTIONS = ["--settle", "3", "--snapshots", "1.5,3", "--seed", "3", "--quiet"]


def _simulate(out, *extra):
    result = CliRunner().invoke(main, ["simulate-box", str(GOLDEN / "params.yaml"), "--scene",
                                       str(GOLDEN / "scene_sine.yaml"), "--out", str(out),
                                       *OPTIONS, *extra])
    return result


def _series(folder, what):
    """[(time [s], mesh)] of the collection ``what`` (fruits, walls) in ``folder``."""
    root = ET.parse(folder / f"{what}.pvd").getroot()
    return [(float(d.get("timestep")), meshio.read(folder / d.get("file")))
            for d in root.iter("DataSet")]


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    base = tmp_path_factory.mktemp("vtk")
    for name, extra in (("plain", ()), ("vtk", ("--vtk",))):
        result = _simulate(base / name, *extra)
        assert result.exit_code == 0, result.output
    return base


def test_the_vtk_series_holds_the_fruits_and_walls_of_the_run(runs):
    folder = runs / "vtk"
    deformations = pd.read_csv(folder / "deformations.csv")
    fruits = pd.read_csv(folder / "fruits.csv")
    damage = pd.read_csv(folder / "damage.csv")
    series = _series(folder / "vtk", "fruits")
    assert [t for t, _ in series] == [0.0, 1.5, 3.0]  # the settled start and the snapshots
    for time, mesh in series:
        data = mesh.point_data
        assert len(mesh.points) == 24 and mesh.cells[0].type == "vertex"
        np.testing.assert_allclose(data["radius_m"], fruits.diameter_m / 2, rtol=1e-5)
        assert data["velocity_m_s"].shape == (24, 3)
        np.testing.assert_array_equal(data["fruit_id"], np.arange(1, 25))
        if time == 0:
            assert (data["dissipated_J"] == 0).all()  # the record starts with the vibration
            continue
        at = deformations[deformations.snapshot_s == time]
        bottom = at[at.pct.isin(["PCT1", "PCT3"])].sort_values("fruit_id")
        np.testing.assert_allclose(data["deformation_mm"], bottom.deformation_mm, rtol=1e-5)
        np.testing.assert_allclose(data["deformation_max_mm"],
                                   at.groupby("fruit_id").deformation_mm.max(), rtol=1e-5)
        # a bottom fruit rests on the box bottom, which moves with the sine: its centre
        # is a radius less the overlap above it, and it takes its compliance's share
        # of the overlap (the wood's kn 9840 N/m)
        table_z = 1e-3 * np.sin(2 * np.pi * 12.0 * time)
        lower = fruits.layer.to_numpy() == 1
        overlap = table_z + data["radius_m"][lower] - mesh.points[lower, 2]
        share = 9840.0 / (fruits.kn_N_m[lower].to_numpy() + 9840.0)
        np.testing.assert_allclose(overlap * share * 1e3, data["deformation_mm"][lower],
                                   rtol=1e-4)
    np.testing.assert_allclose(series[-1][1].point_data["dissipated_J"], damage.dissipated_J,
                               rtol=1e-5)
    walls = _series(folder / "vtk", "walls")
    assert [t for t, _ in walls] == [0.0, 1.5, 3.0]
    for time, mesh in walls:
        assert mesh.cells[0].type == "quad" and len(mesh.cells[0].data) == 5
        np.testing.assert_array_equal(mesh.cell_data["wall_id"][0], np.arange(5))
        bottom = mesh.points[mesh.cells[0].data[0]]
        np.testing.assert_allclose(bottom[:, 2], 1e-3 * np.sin(2 * np.pi * 12.0 * time),
                                   atol=1e-12)


def test_the_option_changes_nothing_else(runs):
    assert not (runs / "plain" / "vtk").exists()
    for name in ("deformations.csv", "fruits.csv", "damage.csv", "contacts.csv"):
        assert (runs / "vtk" / name).read_text() == (runs / "plain" / name).read_text(), name


def test_a_resumed_run_keeps_its_frames(tmp_path, runs, monkeypatch):
    params = load_params(GOLDEN / "params.yaml")
    config = load_scene(GOLDEN / "scene_sine.yaml")
    config.settle, config.snapshots = 3.0, [1.5, 3.0]
    real = box_run.deformations

    def stop_at_3(packed, table, config, snapshot):
        if snapshot >= 3.0:
            raise KeyboardInterrupt
        return real(packed, table, config, snapshot)

    monkeypatch.setattr(box_run, "deformations", stop_at_3)
    with pytest.raises(KeyboardInterrupt):
        run_box(params, config, tmp_path / "run", seed=3, vtk=True)
    monkeypatch.setattr(box_run, "deformations", real)
    run_box(params, config, tmp_path / "run", seed=3, resume=True, vtk=True)
    for what in ("fruits", "walls"):
        resumed = _series(tmp_path / "run" / "vtk", what)
        whole = _series(runs / "vtk" / "vtk", what)
        assert [t for t, _ in resumed] == [t for t, _ in whole]
        for (_, a), (_, b) in zip(resumed, whole, strict=True):
            np.testing.assert_allclose(a.points, b.points, rtol=1e-9, atol=1e-15)
            for key, values in b.point_data.items():
                np.testing.assert_allclose(a.point_data[key], values, rtol=1e-9, atol=1e-15)


def test_a_run_started_without_vtk_cannot_add_it_on_resume(runs):
    params = load_params(GOLDEN / "params.yaml")
    config = load_scene(GOLDEN / "scene_sine.yaml")
    config.settle, config.snapshots = 3.0, [1.5, 3.0]
    with pytest.raises(InputError, match="started without frames"):
        box_run.simulate(params, config, seed=3, folder=runs / "plain", resume=True,
                         frames=True)
    result = CliRunner().invoke(main, ["simulate-box", "--resume", str(runs / "plain"),
                                       "--vtk", "--quiet"])
    assert result.exit_code == 2
    assert "started without --vtk" in result.output and "without --vtk, or" in result.output
