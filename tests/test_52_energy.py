"""The energy ledger (docs/dem.md, "Energy ledger"): the discrete scheme's exact energy
identity closes, on small scenes and on a window of the paper's box."""

import numpy as np
import pytest

from peachcal.box.build import build_box
from peachcal.box.scene import load_scene
from peachcal.dem import kernels
from peachcal.dem.contact import Material
from peachcal.dem.run import Simulation
from peachcal.dem.scene import Scene, Wall
from peachcal.demo import LabPipeline

R = 0.05911 / 2
FRUIT = Material(kn=1044.0, cn=38750.0, mu=0.512, density=1032.0)
WOOD = Material(kn=9840.0, cn=0.0, mu=0.837, density=514.18)
RIGID = Material(kn=0.0, mu=0.5)


def _platen(load=2.5):
    times = np.array([0.0, 1e3])
    return Scene(materials=[FRUIT, RIGID], positions=[[0, 0, R]], radii=R, sphere_material=0,
                 walls=[Wall((0, 0, 0), (0, 0, 1), 1),
                        Wall((0, 0, 2 * R), (0, 0, -1), 1, kind="loaded", times=times,
                             values=np.array([load, load]), mass=1e-3)])


def _sine_wall(**law):
    mat = Material(density=1032.0, **law) if law else FRUIT
    return Scene(materials=[mat, WOOD], positions=[[0, 0, R]], radii=R, sphere_material=0,
                 walls=[Wall((0, 0, 0), (0, 0, 1), 1, kind="sine", amplitude=(2e-2, 0, 1e-3),
                             frequency=5.0)])


def _stack(**law):
    mat = Material(density=1032.0, **law)
    return Scene(materials=[mat, RIGID], positions=[[0, 0, R], [0, 0, 3 * R]], radii=R,
                 sphere_material=0,
                 walls=[Wall((0, 0, 0), (0, 0, 1), 1, kind="sine", amplitude=(0, 0, 1e-3),
                             frequency=5.0)])


def test_platen_work_is_load_times_travel_and_the_ledger_closes():
    sim = Simulation(_platen())
    sim.run_until(50.0)
    ledger = sim.ledger()
    assert ledger["work_in_J"] == pytest.approx(2.5 * sim.packed.w_s[1], rel=1e-12)
    assert abs(ledger["balance_rel"]) < 1e-6
    assert ledger["dissipated_J"] > 0.5 * ledger["work_in_J"]  # creep: the dashpot takes most


@pytest.mark.parametrize("scene", [
    _sine_wall(),  # the paper's KV contact, no shear
    _sine_wall(kn=2000.0, cn=50.0, ks=1500.0, cs=5.0, mu=0.3),  # sliding on the wall
    _stack(kn=2000.0, cn=50.0),
    _stack(kn=2000.0, cn=50.0, k_inst=5e4, c_flow=1e3),  # series chain
    _stack(kn=2000.0, cn=50.0, kn2=3000.0, cn2=20.0),
], ids=["kv-wall", "sliding", "stack", "chain", "kv2"])
def test_ledger_closes_on_small_scenes(scene):
    sim = Simulation(scene)
    sim.run_until(1.0)
    ledger = sim.ledger()
    assert ledger["work_in_J"] != 0.0 and ledger["dissipated_J"] > 0.0
    assert abs(ledger["balance_rel"]) < 1e-6
    assert ledger["scheme_J"] > 0.0  # a stable run: the scheme dissipates net
    assert ledger["created_J"] < 0.0  # the guard's figure


def test_box_window_closes_and_survives_the_hand_over(data_dir):
    params = LabPipeline().params  # the shipped lab data's calibration (1 s)
    config = load_scene(data_dir / "scenes" / "pinto2018.yaml")
    settle_scene, _ = build_box(config, params, vibrating=False)
    settle = Simulation(settle_scene)
    settle.run_until(20.0)
    assert abs(settle.ledger()["balance_rel"]) < 1e-6
    vib = Simulation(build_box(config, params, vibrating=True)[0])
    state = settle.packed.state_arrays()
    state["time"] = np.array([0.0, state["time"][1]])
    vib.packed.restore(state)
    vib.packed.restart_ledger()  # what box.run does at the hand-over
    assert vib.packed.energy.shape == (kernels.N_ENERGY,) and not vib.packed.energy.any()
    vib.run_until(5.0)
    ledger = vib.ledger()
    assert abs(ledger["balance_rel"]) < 1e-2  # the brief's bound; measured ~1e-14
    assert abs(ledger["balance_rel"]) < 1e-9
    # the walls' discrete work goes mostly into the scheme's velocity update, not physics
    assert ledger["scheme_J"] > 0.9 * ledger["work_in_J"] > 0.0


def test_a_landing_is_dissipated_by_its_contact_at_any_step():
    """A peach dropped 5 mm onto a plate lands at 0.31 m/s on its overdamped contact
    (m / cn = 3.5 us). A 1 ms step stops it in one step, and the loss is the velocity
    update's 1/2 m dv^2; the contact books its dashpot's share of it (docs/dem.md,
    "Energy ledger"). So, at a large step as at a small one, the contact dissipates the
    kinetic energy of the touch (and the little creep after it), and the scheme keeps
    next to nothing. Without the share the contact booked 70 % of it at 1 ms and 43 %
    at 0.25 ms."""
    mass = 4 / 3 * np.pi * R**3 * FRUIT.density
    touch = mass * 9.81 * 5e-3  # the kinetic energy at the touch [J]
    for dt in (1e-3, 2.5e-4, 1e-5):
        scene = Scene(materials=[FRUIT, WOOD], positions=[[0, 0, R + 5e-3]], radii=R,
                      sphere_material=0, walls=[Wall((0, 0, 0), (0, 0, 1), 1)])
        sim = Simulation(scene, dt=dt)
        sim.run_until(0.05)  # landed at 0.032 s, then creeping under its weight
        p, ledger = sim.packed, sim.ledger()
        assert p.dissipated[p.slot_of(0, 0, wall=True)] == pytest.approx(touch, rel=1e-3)
        assert abs(ledger["scheme_J"]) < 1e-4 * touch
        assert abs(ledger["balance_rel"]) < 1e-6  # the speculative touch: 3e-9
