"""The step: :func:`advance` drives the phases of each step over the scene's arrays and
its workspace (layout.Workspace, allocated once per scene by dem.scene.PackedScene).

The scheme (derived in docs/dem.md) is semi-implicit Euler with the dashpots implicit.
Each step solves, for the velocities u+ of all free degrees of freedom (sphere
translations and rotations, loaded walls),

    (M + dt C) u+ = M u + dt F(x, t+dt),        x+ = x + dt u+,

where F holds gravity, loads, and the contact springs at the current positions
(explicit), and C collects every contact dashpot (implicit), so that the stiff velocity
mode of a contact with c dt >> m is damped in one step instead of blowing up.

A step's phases, each a function of its own module:

1. walls.walls_now: where the walls are at the step's start and end, their velocities;
2. contacts.reach, refresh_lists, contact_geometry: what the step can close, the slots
   it looks at, their geometry and the explicit parts of their forces (law.py);
3. solve.warm_start, solve_velocities: the velocity solve, repeated until the contact
   states agree;
4. motion.move_bodies: the new velocities and positions, the bodies' ledger;
5. histories.update_contacts: the contacts' histories, episodes and ledger terms;
6. the energy record and the clock (here).
"""

import math

from numba import njit

from peachcal.dem.kernels.contacts import contact_geometry, reach, refresh_lists
from peachcal.dem.kernels.histories import update_contacts
from peachcal.dem.kernels.law import chain_table, is_tangential, kv2_energy
from peachcal.dem.kernels.layout import (
    ACCEL_SCALE,
    BODY_FORCE_SCALE,
    E_DISSIPATED,
    E_ELASTIC,
    E_KINETIC,
    E_POTENTIAL,
    E_SCHEME,
    E_START,
    E_STARTED,
    E_WORK,
    EVENTS_FULL,
    HAS_LOADED,
    HELPER,
    IC_EPOCH,
    IC_FRESH,
    IC_GOOD,
    IC_N,
    IC_PROBE_STEPS,
    IC_STEP,
    LOADED,
    LOOKED_BUILD,
    LOOKED_VALID,
    MIN_PAIR_KEY,
    N_CANDIDATES,
    N_LOOKED,
    N_MOVING,
    NONFINITE,
    OK,
    PREFER_IC,
    PROBE_EVERY,
    REACH_FIXED,
    REACH_SLACK,
    SINCE_PROBE,
    SKIN,
    SKIN_SHARE,
    SLACK,
    STREAM_ENDED,
    TANGENTIAL_LAWS,
    TOUCH_TOLERANCE,
    TRAVEL,
    TRAVEL_BUILD,
)
from peachcal.dem.kernels.motion import kinetic_potential, move_bodies
from peachcal.dem.kernels.solve import solve_velocities, warm_start
from peachcal.dem.kernels.walls import stream_end, walls_now


@njit(**HELPER)
def begin_call(n_steps, dt, bodies, walls, laws_in, slots, clock, ws):
    """A call's start: the workspace set as a fresh call finds it (the contact search,
    the preconditioner's schedule and the lists start anew: the trajectory depends on
    how a run is cut into calls only through the solve's warm start), each slot's law
    row and whether it is tangential, the law's chain for this dt, the DOFs' masses and
    constant loads, and the step's fixed margins. Returns STREAM_ENDED when a streamed
    wall's window does not hold every step of the call, else OK."""
    pos, _, _, radius, mass, inertia, _, ext_force = bodies
    w_point, w_kind, w_freq, w_tab_t, w_tab_n, w_mass = walls[0], walls[2], walls[4], \
        walls[6], walls[8], walls[9]
    mat_s, mat_w, law_index, laws = laws_in
    slot_a, slot_b, slot_wall, shear = slots[0], slots[1], slots[2], slots[4]
    time, gravity = clock[0], clock[1]
    dofs, con, fac, search, motion = ws.dofs, ws.contacts, ws.factor, ws.search, ws.motion
    count, level = ws.count, ws.level
    n_s, n_w = pos.shape[0], w_point.shape[0]
    n_dof = 6 * n_s + n_w
    spin0 = 3 * n_s + n_w  # the first spin DOF
    # with no tangential slot nothing puts a torque on a body: every spin keeps its
    # value (a blocked one is zero), and the step's loops over the DOFs stop before
    # the spins (the DOF layout puts them last)
    n_moving = n_dof if count[TANGENTIAL_LAWS] == 1 else spin0
    for c in range(slots[9][0]):
        mb = mat_w[slot_b[c]] if slot_wall[c] else mat_s[slot_b[c]]
        search.slot_law[c] = law_index[mat_s[slot_a[c]], mb]
        search.tangential[c] = is_tangential(laws, search.slot_law[c], shear, c)
        if search.tangential[c]:
            n_moving = n_dof
    chain_table(laws, dt, ws.chain)
    for i in range(n_s):
        for d in range(3):
            dofs.mass[3 * i + d] = mass[i]
            dofs.mass[spin0 + 3 * i + d] = inertia[i]
    for j in range(n_w):
        dofs.mass[3 * n_s + j] = w_mass[j] if w_kind[j] == LOADED else 1.0
    for k in range(n_dof):
        dofs.inv_mass[k] = 1.0 / dofs.mass[k]
        dofs.load[k] = 0.0
        dofs.coupled[k] = 0
        dofs.inv_diag[k] = 1.0
    for i in range(n_s):  # gravity and the constant loads on the translations [N]
        for d in range(3):
            dofs.load[3 * i + d] = mass[i] * gravity[d] + ext_force[i, d]
    # a fresh call's per-contact arrays, factor and search
    con.nrm[:] = 0.0
    con.la[:] = 0.0
    con.lb[:] = 0.0
    con.delta[:] = 0.0
    con.vwall[:] = 0.0
    con.a_expl[:] = 0.0
    con.b_full[:] = 0.0
    con.b_eff[:] = 0.0
    con.cs_eff[:] = 0.0
    con.f_tan[:] = 0.0
    con.f_used[:] = 0.0
    con.trial[:] = 0
    con.speculative[:] = False
    con.flips[:] = 0
    con.wrel[:] = 0.0
    con.wrel_n[:] = 0.0
    con.plain_dof[:] = 0
    con.plain_n[:] = 0.0
    con.plain_hb[:] = 0.0
    fac.in_ic[:] = 0
    fac.stamp[:] = 0
    fac.b[:] = 0.0
    fac.cs[:] = 0.0
    fac.block[:] = 0.0
    fac.block_inv[:] = 0.0
    fac.lower[:] = 0.0
    fac.pairs[:] = 0
    fac.bodies[:] = 0
    fac.count[:] = 0
    search.built[:] = 0  # the list is built on the first step
    search.pos_ref[:] = 0.0
    search.wdisp_ref[:] = 0.0
    # dormant slots (docs/dem.md, "Cost of a step"): a slot found apart, at rest and
    # beyond the step's margin keeps, as its key, its gap plus the travel so far that
    # could close it, and is not looked at while the key stays above that travel now
    # plus the largest margin of a step. Travel and speeds are relative to the first
    # wall: a pair's gap closes by no more than twice the largest move of a body or
    # wall, a wall's gap by no more than the moves along its normal, axis by axis
    search.dormant[:] = -math.inf
    search.min_wall_key[:] = math.inf
    search.travel_axis[:] = 0.0
    search.speed_axis[:] = 0.0
    search.wall_travel[:] = 0.0
    search.wall_awake[:] = 0.0
    motion.wdisp0[:] = 0.0
    motion.wdisp1[:] = 0.0
    motion.wdisp_back[:] = 0.0
    motion.wvel[:] = 0.0
    motion.wvel_last[:] = 0.0
    ws.scratch[:] = 0.0
    count[N_MOVING] = n_moving
    count[N_CANDIDATES] = 0
    count[N_LOOKED] = 0
    count[LOOKED_VALID] = 0
    count[LOOKED_BUILD] = -1
    count[PREFER_IC] = 0
    count[SINCE_PROBE] = 0
    count[PROBE_EVERY] = IC_PROBE_STEPS
    # the factorization: made at step IC_STEP (-1: none) for the contacts stamped
    # IC_EPOCH with their dashpots; IC_GOOD: it succeeded; IC_FRESH: the CG
    # iterations with it when new
    count[IC_STEP] = -1
    count[IC_EPOCH] = 0
    count[IC_N] = 0
    count[IC_GOOD] = 0
    count[IC_FRESH] = 0
    has_loaded = False
    for j in range(n_w):
        has_loaded = has_loaded or w_kind[j] == LOADED
    count[HAS_LOADED] = 1 if has_loaded else 0
    g = math.sqrt(gravity[0] ** 2 + gravity[1] ** 2 + gravity[2] ** 2)
    accel_scale = g
    for i in range(n_s):
        accel_scale = max(accel_scale, math.sqrt(ext_force[i, 0] ** 2 + ext_force[i, 1] ** 2
                                                 + ext_force[i, 2] ** 2) / mass[i])
    # what any gap may close in one step besides the relative velocity's part
    reach_fixed = 2.0 * dt * dt * accel_scale
    for i in range(n_s):
        reach_fixed = max(reach_fixed, 2.0 * dt * dt * accel_scale
                          + TOUCH_TOLERANCE * radius[i])
    # the force scale of the bodies' own loads (the loaded walls' join it per step)
    body_force_scale = 0.0
    for i in range(n_s):
        body_force_scale = max(body_force_scale, mass[i] * g)
        body_force_scale = max(body_force_scale, math.sqrt(
            ext_force[i, 0] ** 2 + ext_force[i, 1] ** 2 + ext_force[i, 2] ** 2))
    level[ACCEL_SCALE] = accel_scale
    level[REACH_FIXED] = reach_fixed
    level[BODY_FORCE_SCALE] = body_force_scale
    r_min, r_max = math.inf, 0.0
    for i in range(n_s):
        r_min = min(r_min, radius[i])
        r_max = max(r_max, radius[i])
    level[SKIN] = SKIN_SHARE * r_min if n_s > 0 else 0.0
    level[SLACK] = REACH_SLACK * r_max if n_s > 0 else 0.0
    level[MIN_PAIR_KEY] = math.inf
    level[TRAVEL] = 0.0  # the sum over this call's steps of the largest move
    level[TRAVEL_BUILD] = 0.0  # the travel when the Verlet list was built
    if time[0] + n_steps * dt > stream_end(w_kind, w_freq, w_tab_t, w_tab_n) * (1.0 + 1e-12):
        return STREAM_ENDED
    return OK


@njit(**HELPER)
def advance(n_steps, dt, bodies, walls, laws_in, slots, clock, damage, ws):
    """Advance the scene ``n_steps`` steps of ``dt`` [s] in place.

    bodies (Bodies): pos, vel, angvel (n, 3); radius, mass, inertia (n,); free (6 n + nw,)
    1 for a free DOF, 0 for a blocked one (held at zero velocity); ext_force (n, 3)
    constant loads [N].
    walls (Walls): point, normal (unit, into the domain) (nw, 3); kind (nw,) FIXED, SINE
    (amp (nw, 3) [m], freq [Hz], phase [rad]), TRACE (displacement table tab_t (nw, L),
    tab_v (nw, L, 3), tab_n lengths), STREAM (a window of samples at freq from tab_t[j,
    0]) or LOADED (mass [kg], load [N] along the normal in column 0 of the table,
    position s and velocity sdot along the normal).
    laws_in (Laws): table (nl, len(LAW_FIELDS)) rows picked by law_index[mat_s[a], mat_s
    or mat_w[b]].
    slots (Slots): a, b, wall; their state, shear force (ns, 3) [N] on a, second-element
    overlap delta2, flow dflow [m] and last normal force fprev [N].
    clock (Clock): time (2,) current time and the last step [s]; gravity (3,) [m/s^2];
    u_prev (6 n + nw,) the DOF velocities one step back (warm start only); energy
    (N_ENERGY,) the energy record (E_* indices; E_STARTED 0: the ledger starts at the
    next step); counters (3,) steps done, CG iterations and velocity solves (state
    passes), in total.
    damage (Damage): per slot, dissipated [J] and apart (1.0 when apart, 0.0 when
    touching), accumulated over the steps; the current contact episodes (ns, 5) and the
    ended ones, events (cap, 7) with n_events (1,) rows: the call returns EVENTS_FULL
    between two steps when a step could overflow it (the caller empties it and calls
    again for the rest).
    ws (Workspace): the step's own arrays (layout.workspace for the scene's sizes).
    Returns OK or an error status; the state is then that of the failed step.
    """
    time, energy, counters = clock[0], clock[3], clock[4]
    events, n_events = damage[3], damage[4]
    laws, delta2 = laws_in[3], slots[5]
    n_slots = slots[0].shape[0]
    status = begin_call(n_steps, dt, bodies, walls, laws_in, slots, clock, ws)
    if status != OK:
        return status
    for step in range(n_steps):
        if n_events[0] > events.shape[0] - n_slots:
            return EVENTS_FULL  # a step ends at most one episode per slot
        last = step == n_steps - 1
        # the ledger: what this step puts in, dissipates, and loses to the scheme
        record_start = energy[E_STARTED] == 0.0
        work = 0.0
        dissip = 0.0
        scheme = 0.0
        e_start = kv2_energy(laws, ws.search.slot_law, delta2, slots[11], slots[9][0]) \
            if record_start else 0.0
        t0 = time[0]
        t1 = t0 + dt
        # velocities live at half steps (as in leapfrog): between the velocity of the
        # last step and this one lie (dt_last + dt) / 2, which keeps a shorter step
        # (landing on a record time) consistent with the ones around it
        h_v = 0.5 * (time[1] + dt) if time[1] > 0.0 else dt
        walls_now(step, t0, t1, dt, time[1], walls, ws.motion, ws.count[HAS_LOADED] == 1)
        vmax2, awake, force_scale = reach(t1, dt, bodies, walls, ws)
        status = refresh_lists(dt, vmax2, awake, bodies, walls, laws_in, slots, damage, ws)
        if status != OK:
            return status
        status, n_active, force_scale, dissip, scheme = contact_geometry(
            t0, dt, bodies, walls, laws_in, slots, damage, ws, force_scale, dissip, scheme)
        if status != OK:
            return status
        warm_start(step, bodies, walls, clock, ws)
        status = solve_velocities(t1, dt, h_v, n_active, force_scale, bodies, walls, laws_in,
                                  slots, clock, ws)
        if status != OK:
            return status
        status, work, scheme, e_start = move_bodies(t1, dt, h_v, record_start, bodies, walls,
                                                    clock, ws, work, scheme, e_start)
        if status != OK:
            return status
        work, dissip, scheme, e_start, elastic = update_contacts(
            t0, dt, h_v, last, record_start, n_active, walls, laws_in, slots, clock, damage,
            ws, work, dissip, scheme, e_start)
        energy[E_WORK] += work
        energy[E_DISSIPATED] += dissip
        energy[E_SCHEME] += scheme
        if record_start:
            energy[E_START] = e_start
            energy[E_STARTED] = 1.0
        time[0] = t1
        time[1] = dt
        counters[0] += 1
        if not last:
            continue
        # the energies are read between calls: computed on the last step only
        kinetic, potential = kinetic_potential(bodies[1], bodies[2], bodies[0], bodies[4],
                                               bodies[5], clock[1], walls[2], walls[9],
                                               walls[1], walls[10], walls[11])
        elastic += kv2_energy(laws, ws.search.slot_law, delta2, slots[11], slots[9][0])
        energy[E_KINETIC] = kinetic
        energy[E_ELASTIC] = elastic
        energy[E_POTENTIAL] = potential
        if not (math.isfinite(kinetic) and math.isfinite(elastic)):
            return NONFINITE
    return OK
