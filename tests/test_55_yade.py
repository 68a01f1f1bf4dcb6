"""Cross-check with YADE 2023.02a on the same scenes.

Runs wherever ``yade`` is on PATH; .ci/run installs it (apt-get install -y yade).
YADE runs below its explicit stability limit (dt 5e-6 s for one contact, 2e-6 s
for the coupled scenes, 5e-7 s for the packed boxes lifting off, where 2e-6 s is
itself 0.4-0.7 % off: docs/damage.md); peachcal at its automatic dt, or the truck
scene's step. Per contact, the overlaps must agree within 1 %, and within 0.5 % of
the largest overlap on the packed boxes lifting off.
"""

import math
import os

import numpy as np
import pytest

from peachcal.dem.contact import Material, combine
from peachcal.dem.run import Simulation
from peachcal.dem.scene import Scene, Wall
from peachcal.dem.yade import run_yade, yade_executable
from tests.packed import R, packed_box

# skipped on a machine without YADE, but never in CI (.ci/run installs it): there a
# missing yade fails the cross-checks instead of hiding them
pytestmark = [pytest.mark.yade,
              pytest.mark.skipif(yade_executable() is None and not os.environ.get("CI"),
                                 reason="yade not installed (apt-get install -y yade)")]

FRUIT = Material(kn=1044.0, cn=38750.0, ks=522.0, cs=0.0, mu=0.512, density=1032.0)
WOOD = Material(kn=9840.0, cn=0.0, ks=0.0, cs=0.0, mu=0.837, density=514.18)


def _compare(scene, yade_dt, times, rel=0.01):
    yade_overlaps, info = run_yade(scene, yade_dt, times)
    sim = Simulation(scene)
    ours = sim.record(times, lambda p: {
        (int(p.slot_a[c]), int(p.slot_b[c]), bool(p.slot_wall[c])): float(p.overlap(
            int(p.slot_a[c]), int(p.slot_b[c]), bool(p.slot_wall[c])))
        for c in range(len(p.slot_a))})
    worst = 0.0
    for theirs, mine in zip(yade_overlaps, ours, strict=True):
        assert theirs, "YADE reported no contact"
        scale = max(theirs.values())
        for key, depth in theirs.items():
            if depth > 1e-3 * scale:
                worst = max(worst, abs(mine[key] - depth) / depth)
    assert worst < rel, worst
    for key, law in info["laws"].items():  # YADE's combined coefficients are ours
        a, b, wall = key
        ours_law = scene.law(scene.sphere_material[a],
                             scene.walls[b].material if wall else scene.sphere_material[b])
        for name in ("kn", "cn", "ks", "cs", "mu"):
            assert law[name] == pytest.approx(getattr(ours_law, name), rel=1e-12), name
    return worst, info, sim


def test_creep_scene_matches_yade_and_the_analytical_curve():
    scene = Scene(materials=[FRUIT, WOOD], positions=[[0, 0, R]], radii=R, sphere_material=0,
                  walls=[Wall((0, 0, 0), (0, 0, 1), 1)], gravity=(0, 0, 0),
                  loads=[[0, 0, -2.5]])
    times = [1.0, 2.0, 5.0, 10.0]
    _worst, _, _ = _compare(scene, 5e-6, times)
    yade_overlaps, _ = run_yade(scene, 5e-6, times)
    law = combine(FRUIT, WOOD)
    for t, record in zip(times, yade_overlaps, strict=True):
        exact = 2.5 / law.kn * (1 - math.exp(-t * law.kn / law.cn))
        assert abs(record[(0, 0, True)] - exact) < 5e-10  # 5e-7 mm


def _pyramid(fruit):
    """Three touching peaches on a plate and one in their hollow."""
    ring = 2 * R / math.sqrt(3)
    lower = [(ring * math.cos(a), ring * math.sin(a), R) for a in (0.0, 2.0944, 4.1888)]
    top = (0.0, 0.0, R + math.sqrt((2 * R) ** 2 - ring**2))
    return Scene(materials=[fruit, WOOD], positions=[*lower, top], radii=R, sphere_material=0,
                 walls=[Wall((0, 0, 0), (0, 0, 1), 1)])


def test_pyramid_of_peaches_on_a_plate_matches_yade():
    """With a tangential spring (ks = kn/2, no shear dashpot) the pyramid stands."""
    _compare(_pyramid(FRUIT), 2e-6, [0.5, 1.0, 2.0])


def test_frictionless_pyramid_collapses_as_in_yade():
    """Without shear forces (the paper's ks = cs = 0) the lower peaches are pushed
    apart and the top one falls onto the plate: the impact after the fall must come
    out right at peachcal's large step (speculative contacts, docs/dem.md)."""
    fruit = Material(kn=1044.0, cn=38750.0, mu=0.512, density=1032.0)
    _compare(_pyramid(fruit), 2e-6, [0.5, 1.0, 2.0])


def test_stacked_pair_on_a_vibrating_plate_matches_yade():
    scene = Scene(materials=[FRUIT, WOOD], positions=[[0, 0, R], [0, 0, 3 * R]], radii=R,
                  sphere_material=0, walls=[Wall((0, 0, 0), (0, 0, 1), 1, kind="sine",
                                                 amplitude=(0, 0, 1e-3), frequency=12.0)])
    _compare(scene, 2e-6, [0.5, 1.0, 2.0, 3.0])


def _compare_packed(scene, times, dt, yade_dt=2e-6):
    """Largest |overlap difference| and |position difference| over the contacts and
    spheres, as shares of the largest overlap, at peachcal's ``dt``; and the impacts."""
    yade_overlaps, info = run_yade(scene, yade_dt, times)
    sim = Simulation(scene, dt=dt)
    worst_overlap = worst_position = 0.0
    for k, t in enumerate(times):
        sim.run_until(t)
        p, theirs = sim.packed, yade_overlaps[k]
        scale = max(theirs.values())
        for (a, b, wall), depth in theirs.items():
            worst_overlap = max(worst_overlap, abs(p.overlap(a, b, wall) - depth) / scale)
        worst_position = max(worst_position,
                             float(np.max(np.abs(p.pos - info["positions"][k]))) / scale)
    return worst_overlap, worst_position, int(sim.contact_totals()[1].sum())


TRUCK_DT = 1 / 1024  # the truck scene's step (data/scenes/truck_d4169.yaml)
# YADE converged on a box lifting off (2e-6 s is 0.4-0.7 % of the overlap off there)
LIFT_OFF_YADE_DT = 5e-7


def test_packed_box_with_friction_matches_yade_at_the_truck_step():
    """Packed, rubbing neighbours and walls (ks = 2/7 kn, Coulomb at the measured mu),
    0.58 g: no lift-off."""
    overlap, position, _ = _compare_packed(packed_box(1e-3, 2 / 7), [0.5, 1.0, 2.0],
                                           TRUCK_DT)
    assert overlap < 0.01 and position < 0.01, (overlap, position)


def test_packed_box_lifting_off_and_landing_matches_yade_at_the_truck_step():
    """1.55 g: the fruits lift off the bottom and land every period (impacts), without
    tangential forces."""
    overlap, position, impacts = _compare_packed(packed_box(2.6e-3, 0.0),
                                                 [0.5, 1.0, 1.5, 2.0], TRUCK_DT,
                                                 LIFT_OFF_YADE_DT)
    assert impacts >= 4 * 2 * 12  # every bottom fruit, every period
    assert overlap < 0.005 and position < 0.005, (overlap, position)


def test_packed_layer_with_friction_lifting_off_matches_yade_at_the_truck_step():
    """One packed layer rubbing on the walls and each other (ks = 2/7 kn), 1.55 g: the
    fruits lift off and land every period. (Two layers with friction on the walls do
    not agree at this step: docs/damage.md, "Accuracy with friction".)"""
    overlap, position, impacts = _compare_packed(packed_box(2.6e-3, 2 / 7, layers=1),
                                                 [0.5, 1.0, 1.5, 2.0], TRUCK_DT,
                                                 LIFT_OFF_YADE_DT)
    assert impacts >= 4 * 24
    assert overlap < 0.005 and position < 0.005, (overlap, position)
