"""Damage outputs: the DEM's contact record (episodes, impacts, peak forces,
dissipated energy per contact) against analytical bounces and the energy ledger; the
Hertz pressure; the box run's damage.csv, contacts, episodes, bruise model and map."""

import math
from dataclasses import replace

import numpy as np
import pandas as pd
import pytest

from peachcal.box import run as box_run
from peachcal.box.damage import bruise_volume, hertz_pressure
from peachcal.box.run import run_box
from peachcal.box.scene import BruiseModel, load_scene
from peachcal.dem import kernels
from peachcal.dem.contact import Material
from peachcal.dem.run import Simulation
from peachcal.dem.scene import Scene, Wall
from peachcal.errors import InputError
from peachcal.report.files import box_run_figures
from tests.population import calibrated_population
from tests.reference import restitution_no_tension

G = 9.80665
R = 0.03


def _drop(kn=2000.0, cn=0.0, height=0.01, duration=3.0, dt=2e-4):
    fruit = Material(kn=kn, cn=cn, density=1032.0)
    scene = Scene(materials=[fruit, Material(kn=0.0)], positions=[[0, 0, R + height]],
                  radii=R, sphere_material=0, walls=[Wall((0, 0, 0), (0, 0, 1), 1)])
    sim = Simulation(scene, dt=dt)
    sim.run_until(duration)
    return sim


def test_bounces_are_impacts_with_the_analytical_peak_force():
    """An elastic sphere dropped 1 cm on a plate: every landing is one impact whose
    peak force is k x_max, 1/2 k x^2 = m g (h + x), and whose approach speed is
    sqrt(2 g h); the landings come once per flight plus contact time."""
    kn, h = 2000.0, 0.01
    sim = _drop(kn=kn, height=h)
    m = float(sim.packed.mass[0])
    episodes = sim.episodes(open_too=True)
    impacts = episodes[episodes[:, kernels.EV_IMPACT] > 0]
    period = 2 * math.sqrt(2 * h / G) + math.pi * math.sqrt(m / kn)
    expected = math.floor((3.0 - math.sqrt(2 * h / G)) / period) + 1
    assert abs(len(impacts) - expected) <= 1
    peak, counts = sim.contact_totals()
    assert int(counts.sum()) == len(impacts)
    x_max = (m * G + math.sqrt((m * G) ** 2 + 2 * kn * m * G * h)) / kn
    np.testing.assert_allclose(impacts[:5, kernels.EV_PEAK], kn * x_max, rtol=0.02)
    np.testing.assert_allclose(impacts[:5, kernels.EV_SPEED], math.sqrt(2 * G * h), rtol=0.02)
    assert float(peak.max()) == pytest.approx(impacts[:, kernels.EV_PEAK].max())


@pytest.mark.parametrize("cn", [2.0, 6.0])
def test_impact_on_a_plate_at_the_truck_step_has_the_analytical_restitution(cn):
    """A sphere thrown at a plate without gravity, at the truck scene's step (1/1024 s):
    one impact, one episode, and the rebound speed of a no-tension KV contact."""
    fruit = Material(kn=2000.0, cn=cn, density=1032.0)
    scene = Scene(materials=[fruit, Material(kn=0.0)], positions=[[0, 0, R + 1e-3]],
                  radii=R, sphere_material=0, walls=[Wall((0, 0, 0), (0, 0, 1), 1)],
                  gravity=(0, 0, 0), velocities=[[0, 0, -0.2]])
    sim = Simulation(scene, dt=1 / 1024)
    sim.run_until(0.3)
    m = float(sim.packed.mass[0])
    episodes = sim.episodes(open_too=True)
    assert len(episodes) == 1 and episodes[0, kernels.EV_IMPACT] == 1
    assert episodes[0, kernels.EV_SPEED] == pytest.approx(0.2, rel=1e-9)
    rebound = float(sim.packed.vel[0, 2]) / 0.2
    assert rebound == pytest.approx(restitution_no_tension(2000.0, cn, m), rel=0.02)
    # the episode holds what the contact dissipated
    assert episodes[0, kernels.EV_ENERGY] == pytest.approx(sim.ledger()["dissipated_J"],
                                                           rel=1e-9)


def test_per_contact_dissipation_adds_up_to_the_ledger():
    """A damped drop: what the contact record says the contact dissipated is the
    ledger's physical dissipation, and each landing's episode holds its part."""
    sim = _drop(kn=2000.0, cn=2.0, height=0.01, duration=2.0)
    ledger = sim.ledger()
    assert float(sim.packed.dissipated.sum()) == pytest.approx(ledger["dissipated_J"],
                                                               rel=1e-10)
    episodes = sim.episodes(open_too=True)
    assert episodes[:, kernels.EV_ENERGY].sum() == pytest.approx(ledger["dissipated_J"],
                                                                 rel=1e-9)
    # the energy is lost a landing at a time: the rebounds decrease
    peaks = episodes[episodes[:, kernels.EV_IMPACT] > 0, kernels.EV_PEAK]
    assert len(peaks) >= 3 and np.all(np.diff(peaks[:3]) < 0)


def test_hertz_pressure_matches_the_contact_radius_form():
    force, e_star, r_star = 3.0, 2e5, 0.02
    a = (3 * force * r_star / (4 * e_star)) ** (1 / 3)
    assert hertz_pressure(force, e_star, r_star) == pytest.approx(
        3 * force / (2 * math.pi * a**2), rel=1e-12)


def test_bruise_models_apply_their_coefficients_and_thresholds():
    # test coefficients only (no bruise model is shipped)
    linear = BruiseModel(kind="energy-linear", a_mm3=-10.0, b_mm3_J=2000.0, threshold_J=0.01,
                         source="test")
    volume = bruise_volume(linear, [0.005, 0.02, 0.004], [1.0, 1.0, 1.0]) * 1e9
    np.testing.assert_allclose(volume, [0.0, 30.0, 0.0])
    power = BruiseModel(kind="force-power", c_mm3=0.5, n=2.0, threshold_N=5.0, source="test")
    np.testing.assert_allclose(bruise_volume(power, [0, 0], [4.0, 10.0]) * 1e9, [0.0, 50.0])


@pytest.fixture(scope="module")
def params():
    return calibrated_population(3, 0.12)


@pytest.fixture(scope="module")
def truck(data_dir_module):
    config = load_scene(data_dir_module / "scenes" / "truck_d4169.yaml")
    return replace(config, settle=20.0, snapshots=[10.0, 20.0], checkpoint_every=5.0,
                   bruise_model={"kind": "energy-linear", "a_mm3": 0.0, "b_mm3_J": 1e5,
                                 "threshold_J": 1e-4, "significant_bruise_mm3": 500.0,
                                 "c_mm3": 0.0, "n": 1.0, "threshold_N": 0.0,
                                 "source": "test coefficients"})


@pytest.fixture(scope="module")
def data_dir_module():
    from pathlib import Path
    return Path(__file__).resolve().parents[1] / "data"


@pytest.fixture(scope="module")
def truck_run(tmp_path_factory, params, truck):
    folder = tmp_path_factory.mktemp("truck") / "run"
    summary = run_box(params, truck, folder, seed=3, render=box_run_figures)
    return folder, summary


def test_truck_run_writes_damage_per_fruit_contact_and_episode(truck_run):
    folder, summary = truck_run
    damage = pd.read_csv(folder / "damage.csv")
    assert list(damage.columns[:9]) == ["fruit_id", "layer", "row", "col", "peak_force_N",
                                        "max_pressure_Pa", "dissipated_J", "impacts",
                                        "damage_index"]
    assert len(damage) == 24 and (folder / "damage_map.png").stat().st_size > 10_000
    contacts = pd.read_csv(folder / "contacts.csv")
    assert contacts.dissipated_J.sum() == pytest.approx(summary["energy"]["dissipated_J"],
                                                        rel=1e-5)
    episodes = pd.read_parquet(folder / "contact_episodes.parquet")
    assert int(episodes.impact.sum()) == int(contacts.impacts.sum())
    # the bottom layer lifts off its box bottom and lands: it takes the impacts
    by_layer = damage.groupby("layer").impacts.mean()
    assert by_layer[1] > 10 and summary["damage"]["impacts"] == int(episodes.impact.sum())
    assert damage.damage_index.mean() == pytest.approx(1.0, rel=1e-4)  # 6 digits in the CSV
    # the bruise model by hand: per impact, b x the fruit's share of its energy
    bottom = episodes[episodes.impact & (episodes.other == "bottom")
                      & (episodes.fruit_id == 1)]
    kn = pd.read_csv(folder / "fruits.csv").kn_N_m.iloc[0]
    share = (1 / kn) / (1 / kn + 1 / 9840.0)
    energy = share * bottom.dissipated_J.to_numpy()
    expected = np.sum(np.where(energy > 1e-4, 1e5 * energy, 0.0))
    fruit_1 = damage[damage.fruit_id == 1].iloc[0]
    assert fruit_1.bruise_volume_mm3 == pytest.approx(expected, rel=0.05)


def test_resumed_truck_run_gives_the_same_damage(tmp_path, params, truck, truck_run,
                                                 monkeypatch):
    folder, _ = truck_run
    real = box_run.deformations

    def stop_at_20(packed, table, config, snapshot):
        if snapshot >= 20.0:
            raise KeyboardInterrupt
        return real(packed, table, config, snapshot)

    monkeypatch.setattr(box_run, "deformations", stop_at_20)
    with pytest.raises(KeyboardInterrupt):
        run_box(params, truck, tmp_path / "run", seed=3)
    monkeypatch.setattr(box_run, "deformations", real)
    run_box(params, truck, tmp_path / "run", seed=3, resume=True)
    for name in ("damage.csv", "contacts.csv"):
        pd.testing.assert_frame_equal(pd.read_csv(tmp_path / "run" / name),
                                      pd.read_csv(folder / name))
    pd.testing.assert_frame_equal(pd.read_parquet(tmp_path / "run" / "contact_episodes.parquet"),
                                  pd.read_parquet(folder / "contact_episodes.parquet"))


def test_bruise_model_needs_its_kinds_coefficients(write):
    with pytest.raises(InputError) as info:
        load_scene(write("scene.yaml", "damage:\n  bruise_model: {kind: force-power, n: 2, "
                                       "source: x}\n"))
    assert info.value.key == "damage.bruise_model"


def test_bruise_model_needs_its_source(write):
    with pytest.raises(InputError) as info:
        load_scene(write("scene.yaml", "damage:\n  bruise_model: {kind: energy-linear, "
                                       "b_mm3_J: 3000}\n"))
    assert info.value.key == "damage.bruise_model.source"
