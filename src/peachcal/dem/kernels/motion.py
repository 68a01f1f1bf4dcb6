"""The bodies' side of a step: the new velocities and positions, the step's limits on a
move, the travel that wakes dormant slots, the work of the loads, and the bodies' terms
of the energy ledger (docs/dem.md, "Energy ledger"). Per-DOF arrays are indexed by the
DOF k, the bodies' by i, the walls' by j (layout.py).
"""

import math

from numba import njit

from peachcal.dem.kernels.layout import (
    HELPER,
    INLINED,
    LOADED,
    MAX_MOVE_SHARE,
    N_MOVING,
    NONFINITE,
    OK,
    STEP_TOO_LARGE,
    TRAVEL,
)
from peachcal.dem.kernels.walls import _table


@njit(**HELPER)
def kinetic_potential(vel, angvel, pos, mass, inertia, gravity, w_kind, w_mass, w_normal,
                       w_s, w_sdot):
    """Kinetic and gravitational potential energy of spheres and loaded walls [J]."""
    kinetic = 0.0
    potential = 0.0
    for i in range(pos.shape[0]):
        for d in range(3):
            kinetic += 0.5 * mass[i] * vel[i, d] ** 2 + 0.5 * inertia[i] * angvel[i, d] ** 2
            potential -= mass[i] * gravity[d] * pos[i, d]
    for j in range(w_kind.shape[0]):
        if w_kind[j] == LOADED:
            kinetic += 0.5 * w_mass[j] * w_sdot[j] ** 2
            g_n = (gravity[0] * w_normal[j, 0] + gravity[1] * w_normal[j, 1]
                   + gravity[2] * w_normal[j, 2])
            potential -= w_mass[j] * g_n * w_s[j]
    return kinetic, potential


@njit(**INLINED)
def move_bodies(t1, dt, h_v, record_start, bodies, walls, clock, ws, work, scheme, e_start):
    """The bodies and loaded walls take the solve's velocities and move (x+ = x + dt u+);
    the travel of the step relative to the first wall (the frame of the dormant slots)
    is added to the search's. The ledger: (M + h C) u+ = M u + h F gives dt F.u+ = dKE
    + |du|^2_M / 2 - (1 - dt/h) u+.M du, so the scheme's part is the last two (u_prev
    holds the old velocities); the loads' and the loaded walls' work. Returns (status,
    work, scheme, e_start): NONFINITE or STEP_TOO_LARGE for a move that breaks the
    step's limits."""
    pos, vel, angvel, radius, mass, inertia, _, ext_force = bodies
    (_, w_normal, w_kind, _, _, _, w_tab_t, w_tab_v, w_tab_n, w_mass, w_s, w_sdot) = walls
    gravity, u_prev = clock[1], clock[2]
    u, mass_dof = ws.dofs.u, ws.dofs.mass
    wdisp0, wdisp1 = ws.motion.wdisp0, ws.motion.wdisp1
    travel_axis = ws.search.travel_axis
    n_s, n_w = pos.shape[0], w_kind.shape[0]
    spin0 = 3 * n_s + n_w
    p_sum = 0.0
    q_sum = 0.0
    for k in range(ws.count[N_MOVING]):  # (a held spin has du = 0)
        du = u[k] - u_prev[k]
        p_sum += mass_dof[k] * u[k] * du
        q_sum += mass_dof[k] * du * du
    scheme += 0.5 * q_sum - (1.0 - dt / h_v) * p_sum
    if record_start:
        kinetic0, potential0 = kinetic_potential(vel, angvel, pos, mass, inertia, gravity,
                                                 w_kind, w_mass, w_normal, w_s, w_sdot)
        e_start += kinetic0 + potential0
    # the frame's move over the step (the first wall's), for the dormant slots
    m0, m1, m2 = 0.0, 0.0, 0.0
    if n_w > 0:
        if w_kind[0] == LOADED:
            m0, m1, m2 = (dt * u[3 * n_s] * w_normal[0, 0], dt * u[3 * n_s] * w_normal[0, 1],
                          dt * u[3 * n_s] * w_normal[0, 2])
        else:
            m0, m1, m2 = (wdisp1[0, 0] - wdisp0[0, 0], wdisp1[0, 1] - wdisp0[0, 1],
                          wdisp1[0, 2] - wdisp0[0, 2])
    travel2 = 0.0
    s0, s1, s2 = 0.0, 0.0, 0.0
    for i in range(n_s):
        move2 = 0.0
        for d in range(3):
            v = u[3 * i + d]
            work += dt * ext_force[i, d] * v
            vel[i, d] = v
            angvel[i, d] = u[spin0 + 3 * i + d]
            pos[i, d] += dt * v
            move2 += (dt * v) ** 2
        if not math.isfinite(move2):
            return NONFINITE, work, scheme, e_start
        if move2 > (MAX_MOVE_SHARE * radius[i]) ** 2:
            return STEP_TOO_LARGE, work, scheme, e_start
        e0, e1, e2 = dt * u[3 * i] - m0, dt * u[3 * i + 1] - m1, dt * u[3 * i + 2] - m2
        travel2 = max(travel2, e0 * e0 + e1 * e1 + e2 * e2)
        s0, s1, s2 = max(s0, abs(e0)), max(s1, abs(e1)), max(s2, abs(e2))
    travel_axis[0] += s0
    travel_axis[1] += s1
    travel_axis[2] += s2
    s0, s1, s2 = 0.0, 0.0, 0.0
    for j in range(n_w):
        if w_kind[j] == LOADED:
            w_sdot[j] = u[3 * n_s + j]
            work += dt * _table(w_tab_t, w_tab_v, w_tab_n, j, t1, 0) * w_sdot[j]
            w_s[j] += dt * w_sdot[j]
            s_move = dt * w_sdot[j]
            e0, e1, e2 = (s_move * w_normal[j, 0] - m0, s_move * w_normal[j, 1] - m1,
                          s_move * w_normal[j, 2] - m2)
        else:
            e0, e1, e2 = (wdisp1[j, 0] - wdisp0[j, 0] - m0, wdisp1[j, 1] - wdisp0[j, 1] - m1,
                          wdisp1[j, 2] - wdisp0[j, 2] - m2)
        travel2 = max(travel2, e0 * e0 + e1 * e1 + e2 * e2)
        s0, s1, s2 = max(s0, abs(e0)), max(s1, abs(e1)), max(s2, abs(e2))
    ws.level[TRAVEL] += math.sqrt(travel2)
    travel_axis[0] += s0
    travel_axis[1] += s1
    travel_axis[2] += s2
    return OK, work, scheme, e_start
