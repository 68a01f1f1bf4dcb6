"""The DEM engine against analytical solutions."""

import math

import numpy as np
import pytest

from peachcal import paper
from peachcal.dem.builders import box_walls
from peachcal.dem.contact import STEPS_PER_EXCITATION, Material, auto_dt, combine, series
from peachcal.dem.run import Simulation
from peachcal.dem.scene import Scene, Wall
from peachcal.errors import SimulationError
from tests.reference import base_transfer, restitution_no_tension

R = 0.05911 / 2
G = 9.80665
FRUIT = Material(kn=1044.0, cn=38750.0, mu=0.512, density=1032.0)
WOOD = Material(kn=9840.0, cn=0.0, mu=0.837, density=514.18)
MASS = 1032.0 * 4 / 3 * math.pi * R**3


def test_contact_rules_are_yades():
    wall = combine(FRUIT, WOOD)
    assert wall.kn == pytest.approx(943.858875413451, rel=1e-12)  # printed by YADE 2023.02a
    assert wall.cn == 38750.0  # the wall's cn = 0 is skipped
    assert wall.mu == 0.512
    pair = combine(FRUIT, FRUIT)
    assert (pair.kn, pair.cn) == (522.0, 19375.0)
    assert series(0.0, 5.0) == 5.0 and series(4.0, 4.0) == 2.0


def _creep_scene(force=2.5, density=1032.0):
    fruit = Material(kn=1044.0, cn=38750.0, mu=0.512, density=density)
    return Scene(materials=[fruit, WOOD], positions=[[0, 0, R]], radii=R, sphere_material=0,
                 walls=[Wall((0, 0, 0), (0, 0, 1), 1)], gravity=(0, 0, 0),
                 loads=[[0, 0, -force]])


def _creep_error(sim, force=2.5):
    k, c = combine(FRUIT, WOOD).kn, combine(FRUIT, WOOD).cn
    times = np.linspace(0, 300, 151)[1:]
    out = np.array(sim.record(times, lambda p: (p.time[0], p.overlap(0, 0, wall=True))))
    exact = force / k * (1 - np.exp(-out[:, 0] * k / c))
    return np.max(np.abs(out[:, 1] - exact)) / (force / k)


def test_1_creep_under_constant_force_at_the_automatic_dt():
    sim = Simulation(_creep_scene())
    assert sim.dt > 100 * paper.DT_YADE  # far beyond the explicit limit 2m/c = 5.8e-6 s
    assert _creep_error(sim) < 1e-3


def test_1_creep_error_is_first_order_in_dt():
    e1 = _creep_error(Simulation(_creep_scene(), dt=0.04))
    e2 = _creep_error(Simulation(_creep_scene(), dt=0.01))
    assert e1 / e2 == pytest.approx(4.0, rel=0.1)


def test_1_papers_density_is_stable_too():
    """At 132 kg/m^3 YADE explodes at its dt; the implicit dashpot does not care."""
    assert _creep_error(Simulation(_creep_scene(density=132.0))) < 1e-3


def _collision(cn, dt=None):
    mat = Material(kn=2088.0, cn=cn, density=1032.0)
    scene = Scene(materials=[mat], positions=[[-R, 0, 0], [R, 0, 0]], radii=R,
                  sphere_material=0, gravity=(0, 0, 0),
                  velocities=[[0.05, 0, 0], [-0.05, 0, 0]])
    sim = Simulation(scene, dt=dt)
    law = combine(mat, mat)
    period = 2 * math.pi / math.sqrt(law.kn / (MASS / 2))
    sim.run_until(2 * period)
    v = sim.packed.vel
    return (v[1, 0] - v[0, 0]) / 0.1, restitution_no_tension(law.kn, law.cn, MASS / 2), sim.dt


@pytest.mark.parametrize("cn", [0.5, 2.0, 6.0])
def test_2_head_on_restitution(cn):
    e, exact, dt = _collision(cn)
    assert e == pytest.approx(exact, rel=0.02)
    e_fine, _, _ = _collision(cn, dt=dt / 4)
    assert abs(e_fine - exact) < max(0.35 * abs(e - exact), 5e-4)  # first order


def _bounce(dt=None):
    mat = Material(kn=2000.0, cn=0.0, density=1032.0)
    scene = Scene(materials=[mat, Material(kn=0.0)], positions=[[0, 0, R + 0.01]], radii=R,
                  sphere_material=0, walls=[Wall((0, 0, 0), (0, 0, 1), 1)])
    sim = Simulation(scene, dt=dt)
    e0 = MASS * G * (R + 0.01)
    errors = []
    chunk = max(1, round(0.005 / sim.dt))  # whole steps: the energy is read between steps
    while sim.time < 3.0:  # about ten bounces
        sim.step(chunk)
        errors.append(abs(sim.packed.total_energy() - e0) / e0)
    return max(errors), max(errors[: len(errors) // 3]), sim.dt


def test_3_undamped_bounce_conserves_energy_to_first_order():
    err, err_early, dt = _bounce()
    assert err < 0.02
    assert err < 2 * err_early  # bounded: no drift over the bounces
    err_half, _, _ = _bounce(dt / 2)
    assert err / err_half == pytest.approx(2.0, rel=0.25)


def _incline(theta_deg, mu, locked=False, duration=1.0):
    theta = math.radians(theta_deg)
    mat = Material(kn=2e4, cn=20.0, ks=2e4, cs=20.0, mu=mu, density=1032.0)
    plate = Material(kn=0.0, mu=10.0)
    g = (G * math.sin(theta), 0.0, -G * math.cos(theta))
    d0 = MASS * G * math.cos(theta) / mat.kn
    blocked = [[False] * 3 + [locked] * 3]
    scene = Scene(materials=[mat, plate], positions=[[0, 0, R - d0]], radii=R,
                  sphere_material=0, walls=[Wall((0, 0, 0), (0, 0, 1), 1)], gravity=g,
                  blocked=blocked)
    sim = Simulation(scene)
    times = np.linspace(0.2, duration, 81)
    out = np.array(sim.record(times, lambda p: (p.time[0], p.pos[0, 0])))
    t, x = out[:, 0], out[:, 1]
    return 2 * np.polyfit(t, x, 2)[0], theta


def test_4_rolls_without_slipping_below_tan_7_2_mu():
    a, theta = _incline(20.0, mu=0.3)  # tan 20 deg = 0.36 < 3.5 * 0.3
    assert a == pytest.approx(5 / 7 * G * math.sin(theta), rel=2e-3)


def test_4_slips_above_tan_7_2_mu():
    a, theta = _incline(30.0, mu=0.1)  # tan 30 deg = 0.58 > 0.35
    assert a == pytest.approx(G * (math.sin(theta) - 0.1 * math.cos(theta)), rel=2e-3)


def test_4_locked_rotation_sticks_below_atan_mu_and_slides_above():
    a, _ = _incline(20.0, mu=0.5, locked=True)  # atan 0.5 = 26.6 deg
    assert abs(a) < 1e-3
    a, theta = _incline(30.0, mu=0.5, locked=True)
    assert a == pytest.approx(G * (math.sin(theta) - 0.5 * math.cos(theta)), rel=2e-3)


def _vibrating_base(kn, cn, amplitude, dt_share=1.0):
    fruit = Material(kn=kn, cn=cn, density=1032.0)
    d0 = MASS * G / kn
    f = 12.0
    scene = Scene(materials=[fruit, Material(kn=0.0)], positions=[[0, 0, R - d0]], radii=R,
                  sphere_material=0, walls=[Wall((0, 0, 0), (0, 0, 1), 1, kind="sine",
                                                 amplitude=(0, 0, amplitude), frequency=f)])
    sim = Simulation(scene)
    if dt_share != 1.0:
        sim = Simulation(scene, dt=sim.dt * dt_share)
    settle = 10 * cn / kn if cn / kn > 1 else 20 / (cn / (2 * MASS))
    sim.run_until(settle)
    times = sim.time + np.arange(1, 257) / (64 * f)
    out = np.array(sim.record(times, lambda p: (p.time[0], p.overlap(0, 0, wall=True))))
    t, d = out[:, 0], out[:, 1]
    w = 2 * math.pi * f
    basis = np.column_stack([np.sin(w * t), np.cos(w * t), np.ones_like(t)])
    s, c, mean = np.linalg.lstsq(basis, d, rcond=None)[0]
    gain, phase = base_transfer(kn, cn, MASS, w)
    expected = -gain * np.exp(1j * phase) * amplitude  # overlap = -H y
    return complex(s, c), expected, mean / d0, w * sim.dt


@pytest.mark.parametrize(("cn", "amplitude"), [(38750.0, 1e-3), (2.16, 2e-4)])
def test_5_vibrating_base_matches_the_transfer_function(cn, amplitude):
    got, expected, mean, w_dt = _vibrating_base(1044.0, cn, amplitude)
    assert abs(got) == pytest.approx(abs(expected), rel=0.01)
    # the scheme lags by half a step: |phase error| <= w dt / 2 (first order)
    assert abs(np.angle(got / expected)) <= 0.55 * w_dt
    assert mean == pytest.approx(1.0, rel=1e-6)  # mean overlap = static m g / k


def test_6_static_two_layer_column_overlaps_are_load_over_k():
    scene = Scene(materials=[FRUIT, WOOD], positions=[[0, 0, R], [0, 0, 3 * R]], radii=R,
                  sphere_material=0, walls=[Wall((0, 0, 0), (0, 0, 1), 1)])
    sim = Simulation(scene)
    sim.run_until(600.0)  # ~15 retardation times of the slower contact
    p = sim.packed
    k_wall, k_pair = combine(FRUIT, WOOD).kn, combine(FRUIT, FRUIT).kn
    assert p.overlap(0, 0, wall=True) == pytest.approx(2 * MASS * G / k_wall, rel=1e-5)
    assert p.overlap(0, 1) == pytest.approx(MASS * G / k_pair, rel=1e-5)


def _stacked_pair_on_table(dt, duration):
    scene = Scene(materials=[FRUIT, WOOD], positions=[[0, 0, R], [0, 0, 3 * R]], radii=R,
                  sphere_material=0, walls=[Wall((0, 0, 0), (0, 0, 1), 1, kind="sine",
                                                 amplitude=(0, 0, 1e-3), frequency=12.0)])
    sim = Simulation(scene, dt=dt)
    times = np.linspace(0.5, duration, 20)
    return np.array(sim.record(times, lambda p: (p.overlap(0, 0, wall=True),
                                                  p.overlap(0, 1)))), sim


@pytest.mark.slow
def test_7_large_step_agrees_with_the_papers_step():
    auto, sim = _stacked_pair_on_table(None, 5.0)
    fine, _ = _stacked_pair_on_table(paper.DT_YADE, 5.0)
    assert sim.dt > 100 * paper.DT_YADE
    scale = np.max(np.abs(fine))
    assert np.max(np.abs(auto - fine)) / scale < 2e-3


def test_7_large_step_agrees_with_a_small_step_quickly():
    auto, sim = _stacked_pair_on_table(None, 2.0)
    fine, _ = _stacked_pair_on_table(sim.dt / 20, 2.0)
    assert np.max(np.abs(auto - fine)) / np.max(np.abs(fine)) < 2e-3


def test_runaway_is_stopped_with_a_clear_error():
    scene = _creep_scene(force=2000.0)  # crushes the sphere through the plate
    with pytest.raises(SimulationError, match="overlap exceeded half a radius"):
        Simulation(scene).run_until(300.0)


def test_auto_dt_uses_the_excitation_and_the_contacts():
    law = combine(FRUIT, WOOD)
    assert auto_dt([(law, MASS)]) == pytest.approx(0.002 * law.cn / law.kn)
    assert auto_dt([(law, MASS)], [1 / 12.0]) == pytest.approx(1 / 12.0 / STEPS_PER_EXCITATION)


def test_trace_wall_moves_like_the_sine_it_samples():
    t = np.linspace(0.0, 3.0, 20001)
    z = 1e-3 * np.sin(2 * math.pi * 12.0 * t)
    trace = np.column_stack([np.zeros_like(t), np.zeros_like(t), z])

    def run(wall):
        scene = Scene(materials=[FRUIT, WOOD], positions=[[0, 0, R], [0, 0, 3 * R]],
                      radii=R, sphere_material=0, walls=[wall])
        sim = Simulation(scene, dt=1 / 12.0 / 64)
        return np.array(sim.record(np.linspace(0.25, 3.0, 12),
                                   lambda p: (p.overlap(0, 0, wall=True), p.overlap(0, 1))))

    sine = run(Wall((0, 0, 0), (0, 0, 1), 1, kind="sine", amplitude=(0, 0, 1e-3),
                    frequency=12.0))
    sampled = run(Wall((0, 0, 0), (0, 0, 1), 1, kind="trace", times=t, values=trace))
    np.testing.assert_allclose(sampled, sine, rtol=1e-3)


def test_non_finite_state_is_stopped():
    scene = _creep_scene()
    scene.velocities[0, 2] = np.nan
    with pytest.raises(SimulationError, match=r"non-finite|moved more"):
        Simulation(scene).run_until(1.0)


def test_a_step_above_the_stability_limit_is_refused():
    mat = Material(kn=2000.0, cn=0.0, density=1032.0)
    scene = Scene(materials=[mat, Material(kn=0.0)], positions=[[0, 0, R]], radii=R,
                  sphere_material=0, walls=[Wall((0, 0, 0), (0, 0, 1), 1)])
    limit = scene.stability_dt()
    assert limit == pytest.approx(2 * math.sqrt(MASS / 2000.0))
    with pytest.raises(SimulationError, match="above the stability limit"):
        Simulation(scene, dt=1.01 * limit)


def _approaching_scene():
    """Fruits that close gaps while the contact loop would let their slots sleep: one
    sliding at a side wall, two sliding at each other, one dropped beside a side wall
    (gravity along z, fixed walls, no tangential terms)."""
    fruit = Material(kn=1044.0, cn=38750.0, mu=0.512, density=1032.0)
    size = (0.4, 0.12)
    positions = [[0.30, 0.03, R], [0.06, 0.09, R], [0.20, 0.09, R], [0.36, 0.09, R + 0.02]]
    velocities = [[0.15, 0.0, 0.0], [0.12, 0.0, 0.0], [-0.1, 0.0, 0.0], [0.01, 0.0, 0.0]]
    return Scene(materials=[fruit, WOOD], positions=positions, radii=R, sphere_material=0,
                 velocities=velocities, walls=box_walls(size, material=1))


def test_dormant_slots_wake_before_their_gap_closes():
    """A call keeps apart slots out of its contact loop while their gap stays beyond
    any step's reach (kernels.advance, "dormant"); a call of one step keeps none. The
    same run in calls of one step and of 4000 steps must meet the same contacts at the
    same steps: positions and contact forces agree to round-off and the CG's
    tolerance (a slot woken late would change an impact's step or overlap by far more)."""
    times = np.linspace(0.05, 1.5, 30)

    def probe(p):
        return np.concatenate([p.pos.ravel(), p.by_key("fprev")])

    one = Simulation(_approaching_scene(), dt=1e-3)
    many = Simulation(_approaching_scene(), dt=1e-3)
    a = np.array(one.record(times, probe, chunk_steps=1))
    b = np.array(many.record(times, probe, chunk_steps=4000))
    n_pos = one.packed.pos.size
    assert np.max(np.abs(a[:, :n_pos] - b[:, :n_pos])) < 1e-9 * R
    assert np.max(np.abs(a[:, n_pos:] - b[:, n_pos:])) < 1e-6 * np.max(np.abs(a[:, n_pos:]))
    # every fruit met its wall or neighbour, and the dropped one landed
    impacts = one.packed.by_key(one.contact_totals()[1])
    impacts_many = many.packed.by_key(many.contact_totals()[1])
    assert np.array_equal(impacts, impacts_many) and np.sum(impacts) >= 5
