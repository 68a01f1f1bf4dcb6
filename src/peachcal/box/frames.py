"""The bodies of a box run at one time, for its VTK series (box.vtk): where the fruits
are and how fast they move, what each has dissipated, its deformation, and the walls
as quads of the box, taken from the running scene (dem.run.Simulation) without
changing it.

The walls are infinite planes in the DEM; a quad is each wall's plane clipped to the
box: the bottom and the side walls span the box's inner size, and the sides reach from
the bottom to the top of the fruits as placed before settling (the box has no lid and
the DEM no wall height).
"""

import numpy as np

from peachcal.box.damage import damage_tables
from peachcal.box.result import BodyFrame
from peachcal.dem import kernels
from peachcal.params import as_params

__all__ = ["body_frame", "stack_height", "wall_quads"]


def stack_height(scene):
    """The top of the fruits of the DEM ``scene`` as placed [m] (before settling): the
    height of the side walls' quads."""
    return float(np.max(scene.positions[:, 2] + scene.radii))


def wall_quads(packed, height):
    """The corners (walls, 4, 3) [m] of each wall of the packed scene ``packed``
    (dem.scene.PackedScene) at its current time: the wall's plane, moved by its
    displacement then, clipped to the box (module docstring); ``height`` [m] the
    sides' height above the bottom (:func:`stack_height`)."""
    nw = len(packed.w_kind)
    shift = np.zeros((nw, 3))
    kernels.wall_displacements(packed.time[0], packed.w_kind, packed.w_normal, packed.w_amp,
                               packed.w_freq, packed.w_phase, packed.w_tab_t, packed.w_tab_v,
                               packed.w_tab_n, packed.w_s, shift)
    axis = np.argmax(np.abs(packed.w_normal), axis=1)
    # the box's extent along each axis: between its walls across that axis, and from the
    # bottom up to ``height`` along an axis with one wall
    extent = []
    for k in range(3):
        at = packed.w_point[axis == k, k]
        lo = float(at.min()) if at.size else 0.0
        hi = float(at.max()) if at.size > 1 else lo + height
        extent.append((lo, hi))
    corners = np.zeros((nw, 4, 3))
    for j in range(nw):
        k = axis[j]
        u, v = [d for d in range(3) if d != k]
        for c, (du, dv) in enumerate(((0, 0), (1, 0), (1, 1), (0, 1))):
            corners[j, c, k] = packed.w_point[j, k]
            corners[j, c, u] = extent[u][du]
            corners[j, c, v] = extent[v][dv]
    return corners + shift[:, None, :]


def body_frame(sim, table, config, params, time, rows, height):
    """The :class:`box.result.BodyFrame` of the running box ``sim`` (dem.run.Simulation)
    now, at ``time`` [s] of the vibration: ``table`` its fruit table, ``config`` and
    ``params`` the run's, ``rows`` the deformations.csv rows of this state
    (box.run.deformations), ``height`` the quads' height [m] (:func:`stack_height`)."""
    packed = sim.packed
    n = len(table.layer)
    bottom = np.zeros(n)
    largest = np.zeros(n)
    for row in rows:
        i = row["fruit_id"] - 1
        if row["pct"] in ("PCT1", "PCT3"):
            bottom[i] = row["deformation_mm"]
        largest[i] = max(largest[i], row["deformation_mm"])
    _, _, fruits = damage_tables(packed, sim.episodes(open_too=True), table, config,
                                 as_params(params))
    return BodyFrame(time=float(time), position=packed.pos.copy(), velocity=packed.vel.copy(),
                     dissipated=fruits.dissipated_J.to_numpy(float), deformation=bottom,
                     deformation_max=largest, walls=wall_quads(packed, height))
