"""Numba kernels of the DEM: the only module that imports numba.

Flat float64/int64 arrays in SI, written in place; no Python objects, no I/O, no
exceptions: :func:`advance` returns a status code and ``run.py`` raises.

The scheme (derived in docs/dem.md) is semi-implicit Euler with the dashpots
implicit. Each step solves, for the velocities u+ of all free degrees of
freedom (sphere translations and rotations, loaded walls),

    (M + dt C) u+ = M u + dt F(x, t+dt),        x+ = x + dt u+,

where F holds gravity, loads, and the contact springs at the current positions
(explicit), and C collects every contact dashpot (implicit), so that the
stiff velocity mode of a contact with c*dt >> m is damped in one step instead
of blowing up. The system is symmetric positive definite and solved matrix-free
by Jacobi-preconditioned conjugate gradients, warm-started from an extrapolated
velocity. Clipped normal forces (the dashpot never pulls) and Coulomb sliding are
found by re-solving with the contact states the solution implies.

Contact slots are dense: one per sphere pair (i < j) and one per sphere–wall
pair, so history (shear force, flow, second KV element) lives in fixed arrays.
That is O(n^2) in memory and detection, right for the tens of fruits of a box.
"""

import math
from collections import namedtuple

import numpy as np
from numba import njit

OK, NONFINITE, EXCESSIVE_OVERLAP, SOLVER_FAILED, STEP_TOO_LARGE = 0, 1, 2, 3, 4

# wall kinds
FIXED, SINE, TRACE, LOADED = 0, 1, 2, 3
# contact states
INACTIVE, STICK, SLIP, CLIPPED = 0, 1, 2, 3
# columns of the law table
KN, CN, KS, CS, MU, K_INST, KN2, CN2, C_FLOW = range(9)

#: relative force imbalance at which the velocity solve stops (of the force scale)
SOLVE_RTOL = 1e-10
MAX_CG_ITERATIONS = 400
MAX_STATE_PASSES = 6
MAX_STATE_CHANGES = 2
#: share of the force scale below which a contact's force counts as nil
CLIP_BAND = 1e-6
#: largest overlap and largest move in one step, as shares of the radius
MAX_OVERLAP_SHARE = 0.5
MAX_MOVE_SHARE = 0.2
#: a gap below this share of the radius is round-off: the bodies touch
TOUCH_TOLERANCE = 1e-9


@njit(cache=True)
def _table(tab_t, tab_v, tab_n, j, t, column):
    """Linear interpolation in table j of padded tables, held at its ends."""
    n = tab_n[j]
    if n == 0:
        return 0.0
    if t <= tab_t[j, 0]:
        return tab_v[j, 0, column]
    if t >= tab_t[j, n - 1]:
        return tab_v[j, n - 1, column]
    lo, hi = 0, n - 1
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if tab_t[j, mid] <= t:
            lo = mid
        else:
            hi = mid
    f = (t - tab_t[j, lo]) / (tab_t[j, hi] - tab_t[j, lo])
    return tab_v[j, lo, column] * (1.0 - f) + tab_v[j, hi, column] * f


@njit(cache=True)
def wall_displacements(t, w_kind, w_normal, w_amp, w_freq, w_phase, w_tab_t, w_tab_v,
                       w_tab_n, w_s, out):
    """Displacement of every wall from its reference point at time t [m], into out (nw, 3)."""
    for j in range(w_kind.shape[0]):
        kind = w_kind[j]
        for d in range(3):
            out[j, d] = 0.0
        if kind == SINE:
            omega = 2.0 * math.pi * w_freq[j]
            g = math.sin(omega * t + w_phase[j]) - math.sin(w_phase[j])
            for d in range(3):
                out[j, d] = w_amp[j, d] * g
        elif kind == TRACE:
            # a trace repeats: a short recording drives a long run
            n = w_tab_n[j]
            tt = t
            if n > 1:
                span = w_tab_t[j, n - 1] - w_tab_t[j, 0]
                tt = w_tab_t[j, 0] + (t - w_tab_t[j, 0]) % span
            for d in range(3):
                out[j, d] = _table(w_tab_t, w_tab_v, w_tab_n, j, tt, d)
        elif kind == LOADED:
            for d in range(3):
                out[j, d] = w_s[j] * w_normal[j, d]


@njit(cache=True)
def _contact_velocities(u, n_s, active, n_active, slot_a, slot_b, slot_wall, w_kind, nrm, la,
                        lb, vwall, out):
    """out[c] = velocity of body a relative to body b at each active contact c, from the
    DOF vector u and the walls' prescribed velocities vwall[c]."""
    for q in range(n_active):
        c = active[q]
        a, b = slot_a[c], slot_b[c]
        ia = 6 * a
        # rotational part: (l_a w_a + l_b w_b) x n
        r0 = la[c] * u[ia + 3]
        r1 = la[c] * u[ia + 4]
        r2 = la[c] * u[ia + 5]
        w0, w1, w2 = u[ia], u[ia + 1], u[ia + 2]
        if slot_wall[c]:
            if w_kind[b] == LOADED:
                s_dot = u[6 * n_s + b]
                w0 -= s_dot * nrm[c, 0]
                w1 -= s_dot * nrm[c, 1]
                w2 -= s_dot * nrm[c, 2]
            else:
                w0 -= vwall[c, 0]
                w1 -= vwall[c, 1]
                w2 -= vwall[c, 2]
        else:
            ib = 6 * b
            w0 -= u[ib]
            w1 -= u[ib + 1]
            w2 -= u[ib + 2]
            r0 += lb[c] * u[ib + 3]
            r1 += lb[c] * u[ib + 4]
            r2 += lb[c] * u[ib + 5]
        out[c, 0] = w0 - (r1 * nrm[c, 2] - r2 * nrm[c, 1])
        out[c, 1] = w1 - (r2 * nrm[c, 0] - r0 * nrm[c, 2])
        out[c, 2] = w2 - (r0 * nrm[c, 1] - r1 * nrm[c, 0])


@njit(cache=True)
def _scatter(forces, scale, y, n_s, active, n_active, slot_a, slot_b, slot_wall, w_kind, nrm,
             la, lb):
    """y += scale * (generalised forces on every DOF of the contact forces forces[c] on a)."""
    for q in range(n_active):
        c = active[q]
        a, b = slot_a[c], slot_b[c]
        ia = 6 * a
        f0, f1, f2 = forces[c, 0], forces[c, 1], forces[c, 2]
        n0, n1, n2 = nrm[c, 0], nrm[c, 1], nrm[c, 2]
        t0 = n1 * f2 - n2 * f1  # n x f
        t1 = n2 * f0 - n0 * f2
        t2 = n0 * f1 - n1 * f0
        y[ia] += scale * f0
        y[ia + 1] += scale * f1
        y[ia + 2] += scale * f2
        y[ia + 3] -= scale * la[c] * t0
        y[ia + 4] -= scale * la[c] * t1
        y[ia + 5] -= scale * la[c] * t2
        if slot_wall[c]:
            if w_kind[b] == LOADED:
                y[6 * n_s + b] -= scale * (f0 * n0 + f1 * n1 + f2 * n2)
        else:
            ib = 6 * b
            y[ib] -= scale * f0
            y[ib + 1] -= scale * f1
            y[ib + 2] -= scale * f2
            y[ib + 3] -= scale * lb[c] * t0
            y[ib + 4] -= scale * lb[c] * t1
            y[ib + 5] -= scale * lb[c] * t2


@njit(cache=True)
def _apply(u, y, dt, n_s, mass_dof, free, active, n_active, slot_a, slot_b, slot_wall,
           w_kind, nrm, la, lb, b_eff, cs_eff, zero_wall, wrel, forces):
    """y = (M + dt C) u on the free DOFs (prescribed wall velocities excluded)."""
    for k in range(u.shape[0]):
        y[k] = mass_dof[k] * u[k]
    _contact_velocities(u, n_s, active, n_active, slot_a, slot_b, slot_wall, w_kind, nrm, la,
                        lb, zero_wall, wrel)
    for q in range(n_active):
        c = active[q]
        wn = wrel[c, 0] * nrm[c, 0] + wrel[c, 1] * nrm[c, 1] + wrel[c, 2] * nrm[c, 2]
        for d in range(3):
            forces[c, d] = -b_eff[c] * wn * nrm[c, d] - cs_eff[c] * (wrel[c, d] - wn * nrm[c, d])
    _scatter(forces, -dt, y, n_s, active, n_active, slot_a, slot_b, slot_wall, w_kind, nrm,
             la, lb)
    for k in range(u.shape[0]):
        if free[k] == 0.0:
            y[k] = u[k]


@njit(cache=True)
def _solve(u, rhs, dt, n_s, mass_dof, free, diag, active, n_active, slot_a, slot_b,
           slot_wall, w_kind, nrm, la, lb, b_eff, cs_eff, zero_wall, tol, r, z, p, ap, wrel,
           forces):
    """Jacobi-preconditioned CG for (M + dt C) u = rhs, u warm-started. Returns the
    number of iterations, or -1 without convergence."""
    _apply(u, ap, dt, n_s, mass_dof, free, active, n_active, slot_a, slot_b, slot_wall,
           w_kind, nrm, la, lb, b_eff, cs_eff, zero_wall, wrel, forces)
    rz = 0.0
    rmax = 0.0
    for k in range(u.shape[0]):
        r[k] = (rhs[k] - ap[k]) * free[k]
        z[k] = r[k] / diag[k]
        p[k] = z[k]
        rz += r[k] * z[k]
        rmax = max(rmax, abs(r[k]))
    it = 0
    while rmax > tol:
        if it >= MAX_CG_ITERATIONS:
            return -1
        _apply(p, ap, dt, n_s, mass_dof, free, active, n_active, slot_a, slot_b, slot_wall,
               w_kind, nrm, la, lb, b_eff, cs_eff, zero_wall, wrel, forces)
        pap = 0.0
        for k in range(u.shape[0]):
            pap += p[k] * ap[k]
        if pap <= 0.0:
            return -1
        alpha = rz / pap
        rz_new = 0.0
        rmax = 0.0
        for k in range(u.shape[0]):
            u[k] += alpha * p[k]
            r[k] -= alpha * ap[k]
            z[k] = r[k] / diag[k]
            rz_new += r[k] * z[k]
            rmax = max(rmax, abs(r[k]))
        beta = rz_new / rz
        rz = rz_new
        for k in range(u.shape[0]):
            p[k] = z[k] + beta * p[k]
        it += 1
    return it


@njit(cache=True)
def _kinetic_potential(vel, angvel, pos, mass, inertia, gravity, w_kind, w_mass, w_normal,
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


@njit(cache=True)
def _kv2_energy(laws, slot_law, delta2):
    """Energy of the second KV elements' springs over all slots [J]."""
    e = 0.0
    for c in range(delta2.shape[0]):
        kn2 = laws[slot_law[c], KN2]
        if kn2 > 0.0 and delta2[c] != 0.0:
            e += 0.5 * kn2 * delta2[c] ** 2
    return e


#: the kernel's inputs, grouped; built in one place (scene.PackedScene.kernel_inputs)
Bodies = namedtuple("Bodies", "pos vel angvel radius mass inertia free ext_force")
Walls = namedtuple("Walls", "point normal kind amp freq phase tab_t tab_v tab_n mass s sdot")
Laws = namedtuple("Laws", "mat_s mat_w law_index table")
Slots = namedtuple("Slots", "a b wall state shear delta2 dflow fprev")
Clock = namedtuple("Clock", "time gravity u_prev energy counters")

# the energy record (docs/dem.md, "Energy ledger"): energies after the last call [J], then
# the ledger since its start: work put in, physical dissipation, the scheme's own
# dissipation, the mechanical energy at the start and whether that start is recorded
E_KINETIC, E_ELASTIC, E_POTENTIAL, E_WORK, E_DISSIPATED, E_SCHEME, E_START, E_STARTED = range(8)
N_ENERGY = 8


@njit(cache=True)
def advance(n_steps, dt, bodies, walls, laws_in, slots, clock):
    """Advance the scene ``n_steps`` steps of ``dt`` [s] in place.

    bodies (Bodies): pos, vel, angvel (n, 3); radius, mass, inertia (n,); free (6 n + nw,)
    1 for a free DOF, 0 for a blocked one (held at zero velocity); ext_force (n, 3)
    constant loads [N].
    walls (Walls): point, normal (unit, into the domain) (nw, 3); kind (nw,) FIXED, SINE
    (amp (nw, 3) [m], freq [Hz], phase [rad]), TRACE (displacement table tab_t (nw, L),
    tab_v (nw, L, 3), tab_n lengths) or LOADED (mass [kg], load [N] along the normal in
    column 0 of the table, position s and velocity sdot along the normal).
    laws_in (Laws): table (nl, 9) rows picked by law_index[mat_s[a], mat_s or mat_w[b]].
    slots (Slots): a, b, wall; their state, shear force (ns, 3) [N] on a, second-element
    overlap delta2, flow dflow [m] and last normal force fprev [N].
    clock (Clock): time (2,) current time and the last step [s]; gravity (3,) [m/s^2];
    u_prev (6 n + nw,) the DOF velocities one step back (warm start); energy (N_ENERGY,)
    the energy record (E_* indices; all zero: the ledger starts at the next step);
    counters (3,) steps done, CG iterations and velocity solves (state passes), in total.
    Returns OK or an error status; the state is then that of the failed step.
    """
    pos, vel, angvel, radius, mass, inertia, free, ext_force = bodies
    (w_point, w_normal, w_kind, w_amp, w_freq, w_phase, w_tab_t, w_tab_v, w_tab_n, w_mass,
     w_s, w_sdot) = walls
    mat_s, mat_w, law_index, laws = laws_in
    slot_a, slot_b, slot_wall, state, shear, delta2, dflow, fprev = slots
    time, gravity, u_prev, energy, counters = clock
    n_s = pos.shape[0]
    n_w = w_point.shape[0]
    n_dof = 6 * n_s + n_w
    n_slots = slot_a.shape[0]
    slot_law = np.empty(n_slots, dtype=np.int64)
    for c in range(n_slots):
        mb = mat_w[slot_b[c]] if slot_wall[c] else mat_s[slot_b[c]]
        slot_law[c] = law_index[mat_s[slot_a[c]], mb]

    mass_dof = np.empty(n_dof)
    for i in range(n_s):
        for d in range(3):
            mass_dof[6 * i + d] = mass[i]
            mass_dof[6 * i + 3 + d] = inertia[i]
    for j in range(n_w):
        mass_dof[6 * n_s + j] = w_mass[j] if w_kind[j] == LOADED else 1.0

    u = np.empty(n_dof)
    rhs = np.empty(n_dof)
    diag = np.empty(n_dof)
    cg_r = np.empty(n_dof)
    cg_z = np.empty(n_dof)
    cg_p = np.empty(n_dof)
    cg_ap = np.empty(n_dof)
    wrel = np.zeros((n_slots, 3))
    forces = np.zeros((n_slots, 3))
    active = np.empty(n_slots, dtype=np.int64)
    nrm = np.zeros((n_slots, 3))
    la = np.zeros(n_slots)
    lb = np.zeros(n_slots)
    delta = np.zeros(n_slots)
    a_expl = np.zeros(n_slots)
    b_full = np.zeros(n_slots)
    b_eff = np.zeros(n_slots)
    cs_eff = np.zeros(n_slots)
    f_tan = np.zeros((n_slots, 3))
    vwall = np.zeros((n_slots, 3))
    zero_wall = np.zeros((n_slots, 3))
    trial_state = np.zeros(n_slots, dtype=np.int64)
    speculative = np.zeros(n_slots, dtype=np.bool_)
    flips = np.zeros(n_slots, dtype=np.int64)
    speed = np.zeros(n_s)
    wvel = np.zeros((n_w, 3))
    wspeed = np.zeros(n_w)
    accel_scale = math.sqrt(gravity[0] ** 2 + gravity[1] ** 2 + gravity[2] ** 2)
    for i in range(n_s):
        accel_scale = max(accel_scale, math.sqrt(ext_force[i, 0] ** 2 + ext_force[i, 1] ** 2
                                                 + ext_force[i, 2] ** 2) / mass[i])
    wdisp0 = np.zeros((n_w, 3))
    wdisp1 = np.zeros((n_w, 3))
    tmp2 = np.zeros(3)
    f_used = np.zeros((n_slots, 3))  # tangential force the solve applied

    for step in range(n_steps):
        last = step == n_steps - 1
        # the ledger: what this step puts in, dissipates, and loses to the scheme
        record_start = energy[E_STARTED] == 0.0
        work = 0.0
        dissip = 0.0
        scheme = 0.0
        e_start = _kv2_energy(laws, slot_law, delta2) if record_start else 0.0
        t0 = time[0]
        t1 = t0 + dt
        # velocities live at half steps (as in leapfrog): between the velocity of the
        # last step and this one lie (dt_last + dt) / 2, which keeps a shorter step
        # (landing on a record time) consistent with the ones around it
        h_v = 0.5 * (time[1] + dt) if time[1] > 0.0 else dt
        # --- walls: position now, mean velocity over the step -----------------------
        wall_displacements(t0, w_kind, w_normal, w_amp, w_freq, w_phase, w_tab_t, w_tab_v,
                           w_tab_n, w_s, wdisp0)
        wall_displacements(t1, w_kind, w_normal, w_amp, w_freq, w_phase, w_tab_t, w_tab_v,
                           w_tab_n, w_s, wdisp1)

        # --- contacts: geometry and the explicit parts of their forces ---------------
        for i in range(n_s):
            speed[i] = math.sqrt(vel[i, 0] ** 2 + vel[i, 1] ** 2 + vel[i, 2] ** 2)
        for j in range(n_w):
            for d in range(3):
                wvel[j, d] = (wdisp1[j, d] - wdisp0[j, d]) / dt
            wspeed[j] = math.sqrt(wvel[j, 0] ** 2 + wvel[j, 1] ** 2 + wvel[j, 2] ** 2)
        n_active = 0
        force_scale = 0.0
        for i in range(n_s):
            force_scale = max(force_scale, mass[i] * math.sqrt(
                gravity[0] ** 2 + gravity[1] ** 2 + gravity[2] ** 2))
            force_scale = max(force_scale, math.sqrt(
                ext_force[i, 0] ** 2 + ext_force[i, 1] ** 2 + ext_force[i, 2] ** 2))
        for j in range(n_w):
            if w_kind[j] == LOADED:
                force_scale = max(force_scale, abs(_table(w_tab_t, w_tab_v, w_tab_n, j,
                                                          t1, 0)))
        for c in range(n_slots):
            a, b = slot_a[c], slot_b[c]
            if slot_wall[c]:
                height = 0.0
                for d in range(3):
                    height += (pos[a, d] - w_point[b, d] - wdisp0[b, d]) * w_normal[b, d]
                dl = radius[a] - height
                # far from the wall and nothing to relax: skip cheaply
                reach = 2.0 * dt * (speed[a] + wspeed[b]) + 2.0 * dt * dt * accel_scale
                if -dl > reach and state[c] == INACTIVE and delta2[c] == 0.0:
                    delta[c] = dl
                    speculative[c] = False
                    continue
                for d in range(3):
                    nrm[c, d] = w_normal[b, d]
                    vwall[c, d] = wvel[b, d]
                la[c] = radius[a] - 0.5 * dl
                lb[c] = 0.0
            else:
                dist2 = 0.0
                for d in range(3):
                    dist2 += (pos[a, d] - pos[b, d]) ** 2
                # far apart and nothing to relax: skip cheaply
                reach = radius[a] + radius[b] + 2.0 * dt * (speed[a] + speed[b]) \
                    + 2.0 * dt * dt * accel_scale
                if dist2 > reach * reach and state[c] == INACTIVE and delta2[c] == 0.0:
                    delta[c] = radius[a] + radius[b] - math.sqrt(dist2)
                    speculative[c] = False
                    continue
                dist = math.sqrt(dist2)
                dl = radius[a] + radius[b] - dist
                if dist > 0.0:
                    for d in range(3):
                        nrm[c, d] = (pos[a, d] - pos[b, d]) / dist
                la[c] = radius[a] - 0.5 * dl
                lb[c] = radius[b] - 0.5 * dl
            delta[c] = dl
            # a gap this step can close is a speculative contact (docs/dem.md §2)
            closing = 0.0
            for d in range(3):
                rel = vel[a, d] - (vwall[c, d] if slot_wall[c] else vel[b, d])
                closing -= rel * nrm[c, d]
            margin = 2.0 * dt * max(closing, 0.0) + 2.0 * dt * dt * accel_scale \
                + TOUCH_TOLERANCE * radius[a]
            speculative[c] = dl < -TOUCH_TOLERANCE * radius[a]
            if dl < -margin:
                # apart: no force, no shear history; the second KV element recovers,
                # the flow (a permanent dent) stays
                if state[c] != INACTIVE:
                    state[c] = INACTIVE
                    fprev[c] = 0.0
                    for d in range(3):
                        shear[c, d] = 0.0
                li = slot_law[c]
                if laws[li, CN2] > 0.0 or laws[li, KN2] > 0.0:
                    d2_old = delta2[c]
                    delta2[c] = laws[li, CN2] * delta2[c] / dt / (laws[li, CN2] / dt
                                                                  + laws[li, KN2])
                    dd2 = delta2[c] - d2_old
                    dissip += laws[li, CN2] * dd2 * dd2 / dt
                    scheme += 0.5 * laws[li, KN2] * dd2 * dd2
                continue
            rmin = radius[a] if slot_wall[c] else min(radius[a], radius[b])
            if dl > MAX_OVERLAP_SHARE * rmin:
                return EXCESSIVE_OVERLAP
            active[n_active] = c
            n_active += 1
            if speculative[c]:
                # no spring, no shear: only the dashpot, on the approach beyond the gap
                # (d+ = d + dt d' > 0); a force < 0 clips it, as for any contact
                b_full[c] = laws[slot_law[c], CN]
                a_expl[c] = laws[slot_law[c], CN] * dl / dt
                # it starts out of the solve; it joins when the solution would close
                # the gap (force c (d + dt d')/dt > 0)
                trial_state[c] = CLIPPED
                for d in range(3):
                    f_tan[c, d] = 0.0
                continue
            if state[c] == INACTIVE:
                state[c] = STICK
            # normal: the series chain eliminated by backward Euler (docs/dem.md §2);
            # a plain KV contact gives a = kn * delta and b = cn exactly (YADE's law)
            li = slot_law[c]
            kn, cn = laws[li, KN], laws[li, CN]
            k_inst, kn2 = laws[li, K_INST], laws[li, KN2]
            cn2, c_flow = laws[li, CN2], laws[li, C_FLOW]
            d_inst = fprev[c] / k_inst if k_inst > 0.0 else 0.0
            d1 = dl - d_inst - delta2[c] - dflow[c]
            den = 1.0
            num = kn * d1
            if k_inst > 0.0:
                den += cn / (k_inst * dt)
                num += cn * fprev[c] / (k_inst * dt)
            if kn2 > 0.0 or cn2 > 0.0:
                den += cn / (cn2 + dt * kn2)
                num += cn * kn2 * delta2[c] / (cn2 + dt * kn2)
            if c_flow > 0.0:
                den += cn / c_flow
            a_expl[c] = num / den
            b_full[c] = cn / den
            force_scale = max(force_scale, abs(a_expl[c]))
            # shear: the stored elastic force turned into the new tangent plane
            sn = shear[c, 0] * nrm[c, 0] + shear[c, 1] * nrm[c, 1] + shear[c, 2] * nrm[c, 2]
            old = math.sqrt(shear[c, 0] ** 2 + shear[c, 1] ** 2 + shear[c, 2] ** 2)
            for d in range(3):
                shear[c, d] -= sn * nrm[c, d]
            new = math.sqrt(shear[c, 0] ** 2 + shear[c, 1] ** 2 + shear[c, 2] ** 2)
            if new > 0.0:
                for d in range(3):
                    shear[c, d] *= old / new
            if state[c] == SLIP:
                # slip force from the last normal force, along the shear force
                for d in range(3):
                    f_tan[c, d] = shear[c, d]
            trial_state[c] = state[c]

        # --- velocity solve, repeated until the contact states agree ------------------
        # warm start: the velocity extrapolated from the last two steps
        for i in range(n_s):
            for d in range(3):
                u[6 * i + d] = vel[i, d]
                u[6 * i + 3 + d] = angvel[i, d]
        for j in range(n_w):
            u[6 * n_s + j] = w_sdot[j] if w_kind[j] == LOADED else 0.0
        for k in range(n_dof):
            v_now = u[k]
            u[k] = (2.0 * v_now - u_prev[k]) * free[k]
            u_prev[k] = v_now
        tol = SOLVE_RTOL * max(force_scale, 1e-30) * h_v
        passes = 0
        for q in range(n_active):
            flips[active[q]] = 0
        while True:
            passes += 1
            for k in range(n_dof):
                rhs[k] = mass_dof[k] * u_prev[k]
                diag[k] = mass_dof[k]
            for i in range(n_s):
                for d in range(3):
                    rhs[6 * i + d] += h_v * (mass[i] * gravity[d] + ext_force[i, d])
            for j in range(n_w):
                if w_kind[j] == LOADED:
                    load = _table(w_tab_t, w_tab_v, w_tab_n, j, t1, 0)
                    g_n = (gravity[0] * w_normal[j, 0] + gravity[1] * w_normal[j, 1]
                           + gravity[2] * w_normal[j, 2])
                    rhs[6 * n_s + j] += h_v * (load + w_mass[j] * g_n)
            for q in range(n_active):
                c = active[q]
                st = trial_state[c]
                if st == CLIPPED:
                    b_eff[c] = 0.0
                    cs_eff[c] = 0.0
                    for d in range(3):
                        forces[c, d] = 0.0
                        f_used[c, d] = 0.0
                    continue
                b_eff[c] = b_full[c]
                cs_eff[c] = laws[slot_law[c], CS] if st == STICK and not speculative[c] else 0.0
                # explicit force on a: normal spring part and shear (elastic or slip)
                for d in range(3):
                    f_used[c, d] = shear[c, d] if st == STICK and not speculative[c] \
                        else f_tan[c, d]
                    forces[c, d] = a_expl[c] * nrm[c, d] + f_used[c, d]
                # prescribed wall velocity: its drag through the dashpots is known
                if slot_wall[c] and w_kind[slot_b[c]] != LOADED:
                    vn = (vwall[c, 0] * nrm[c, 0] + vwall[c, 1] * nrm[c, 1]
                          + vwall[c, 2] * nrm[c, 2])
                    for d in range(3):
                        forces[c, d] += b_eff[c] * vn * nrm[c, d] + cs_eff[c] * (
                            vwall[c, d] - vn * nrm[c, d])
                # Jacobi preconditioner: the diagonal of dt C
                a, b = slot_a[c], slot_b[c]
                for d in range(3):
                    n2 = nrm[c, d] ** 2
                    tr = h_v * (b_eff[c] * n2 + cs_eff[c] * (1.0 - n2))
                    rot = h_v * cs_eff[c] * (1.0 - n2)
                    diag[6 * a + d] += tr
                    diag[6 * a + 3 + d] += rot * la[c] ** 2
                    if not slot_wall[c]:
                        diag[6 * b + d] += tr
                        diag[6 * b + 3 + d] += rot * lb[c] ** 2
                if slot_wall[c] and w_kind[b] == LOADED:
                    diag[6 * n_s + b] += h_v * b_eff[c]
            _scatter(forces, h_v, rhs, n_s, active, n_active, slot_a, slot_b, slot_wall, w_kind,
                     nrm, la, lb)
            iterations = _solve(u, rhs, h_v, n_s, mass_dof, free, diag, active, n_active,
                                slot_a, slot_b, slot_wall, w_kind, nrm, la, lb, b_eff, cs_eff,
                                zero_wall, tol, cg_r, cg_z, cg_p, cg_ap, wrel, forces)
            if iterations < 0:
                return SOLVER_FAILED
            counters[1] += iterations
            # contact states implied by u+: clipped normal force, Coulomb sliding
            changed = False
            _contact_velocities(u, n_s, active, n_active, slot_a, slot_b, slot_wall, w_kind,
                                nrm, la, lb, vwall, wrel)
            for q in range(n_active):
                c = active[q]
                wn = wrel[c, 0] * nrm[c, 0] + wrel[c, 1] * nrm[c, 1] + wrel[c, 2] * nrm[c, 2]
                fn = a_expl[c] - b_full[c] * wn
                # a dead band around zero keeps the state of a contact whose force is
                # nil either way (touching neighbours): flipping those costs passes and
                # changes nothing beyond CLIP_BAND of the force scale
                band = CLIP_BAND * force_scale
                if fn < (-band if trial_state[c] != CLIPPED else band):
                    new_state = CLIPPED
                elif speculative[c]:
                    new_state = STICK
                else:
                    limit = laws[slot_law[c], MU] * fn
                    trial = 0.0
                    for d in range(3):
                        tmp2[d] = shear[c, d] - laws[slot_law[c], KS] * dt * (
                            wrel[c, d] - wn * nrm[c, d])
                        trial += tmp2[d] ** 2
                    trial = math.sqrt(trial)
                    if trial > limit:
                        new_state = SLIP
                        for d in range(3):
                            f_tan[c, d] = tmp2[d] * (limit / trial) if trial > 0.0 else 0.0
                    else:
                        new_state = STICK
                # a contact may change its state twice per step at most: the contact
                # problem is a complementarity problem, and a free active-set
                # iteration can cycle between two states; a change refused here is
                # made on the next step
                if new_state != trial_state[c] and flips[c] < MAX_STATE_CHANGES:
                    changed = True
                    flips[c] += 1
                    trial_state[c] = new_state
            if not changed or passes >= MAX_STATE_PASSES:
                break
        counters[2] += passes

        # --- update: positions, contact histories, energy -----------------------------
        # the bodies' side of the ledger (docs/dem.md, "Energy ledger"): u_prev holds the
        # old velocities; (M + h C) u+ = M u + h F gives dt F.u+ = dKE + |du|^2_M / 2
        # - (1 - dt/h) u+.M du
        p_sum = 0.0
        q_sum = 0.0
        for k in range(n_dof):
            du = u[k] - u_prev[k]
            p_sum += mass_dof[k] * u[k] * du
            q_sum += mass_dof[k] * du * du
        scheme += 0.5 * q_sum - (1.0 - dt / h_v) * p_sum
        if record_start:
            kinetic0, potential0 = _kinetic_potential(vel, angvel, pos, mass, inertia, gravity,
                                                      w_kind, w_mass, w_normal, w_s, w_sdot)
            e_start += kinetic0 + potential0
        for i in range(n_s):
            move2 = 0.0
            for d in range(3):
                v = u[6 * i + d]
                work += dt * ext_force[i, d] * v
                vel[i, d] = v
                angvel[i, d] = u[6 * i + 3 + d]
                pos[i, d] += dt * v
                move2 += (dt * v) ** 2
            if not math.isfinite(move2):
                return NONFINITE
            if math.sqrt(move2) > MAX_MOVE_SHARE * radius[i]:
                return STEP_TOO_LARGE
        for j in range(n_w):
            if w_kind[j] == LOADED:
                w_sdot[j] = u[6 * n_s + j]
                work += dt * _table(w_tab_t, w_tab_v, w_tab_n, j, t1, 0) * w_sdot[j]
                w_s[j] += dt * w_sdot[j]
        elastic = 0.0
        _contact_velocities(u, n_s, active, n_active, slot_a, slot_b, slot_wall, w_kind, nrm,
                            la, lb, vwall, wrel)
        for q in range(n_active):
            c = active[q]
            st = trial_state[c]
            w = wrel[c]
            wn = w[0] * nrm[c, 0] + w[1] * nrm[c, 1] + w[2] * nrm[c, 2]
            # the force the solve applied, and the one the histories take (no pull)
            f_solve = 0.0 if st == CLIPPED else a_expl[c] - b_full[c] * wn
            fn = max(f_solve, 0.0)
            dn = -dt * wn  # change of the overlap over the step
            prescribed = slot_wall[c] and w_kind[slot_b[c]] != LOADED
            vn_wall = 0.0
            if prescribed:
                vn_wall = vwall[c, 0] * nrm[c, 0] + vwall[c, 1] * nrm[c, 1] \
                    + vwall[c, 2] * nrm[c, 2]
            if speculative[c]:
                # closed within the step: a contact from the next step on; its dashpot
                # took the approach beyond the gap
                fprev[c] = fn
                state[c] = STICK if fn > 0.0 else INACTIVE
                dissip += f_solve * dn
                work += dt * f_solve * vn_wall
                continue
            li = slot_law[c]
            kn, cn, ks, cs = laws[li, KN], laws[li, CN], laws[li, KS], laws[li, CS]
            k_inst, kn2, cn2, c_flow = laws[li, K_INST], laws[li, KN2], laws[li, CN2], \
                laws[li, C_FLOW]
            # shear: its power on the bodies, then its history
            s0 = shear[c, 0] ** 2 + shear[c, 1] ** 2 + shear[c, 2] ** 2
            tan_wall = 0.0
            if st == STICK:
                wt2 = 0.0
                for d in range(3):
                    wt = w[d] - wn * nrm[c, d]
                    wt2 += wt * wt
                    if prescribed:
                        tan_wall += (shear[c, d] - cs * wt) * vwall[c, d]
                    shear[c, d] -= ks * dt * wt
                dissip += cs * wt2 * dt
                scheme -= 0.5 * ks * dt * dt * wt2
            elif st == SLIP:
                slide = 0.0
                for d in range(3):
                    slide += f_used[c, d] * (w[d] - wn * nrm[c, d])
                    if prescribed:
                        tan_wall += f_used[c, d] * vwall[c, d]
                    shear[c, d] = f_tan[c, d]
                # the slip force scaled to the final normal force
                mag = math.sqrt(shear[c, 0] ** 2 + shear[c, 1] ** 2 + shear[c, 2] ** 2)
                if mag > 0.0:
                    for d in range(3):
                        shear[c, d] *= laws[li, MU] * fn / mag
                # Coulomb: the sliding work less what the shear spring keeps
                dissip -= dt * slide
                if ks > 0.0:
                    s1 = shear[c, 0] ** 2 + shear[c, 1] ** 2 + shear[c, 2] ** 2
                    dissip -= 0.5 * (s1 - s0) / ks
            else:
                for d in range(3):
                    shear[c, d] = 0.0
                if ks > 0.0:
                    dissip += 0.5 * s0 / ks  # a clipped contact drops its shear spring
            # normal chain: main spring d1, instantaneous spring, second KV element, flow
            d_inst0 = fprev[c] / k_inst if k_inst > 0.0 else 0.0
            d1_0 = delta[c] - d_inst0 - delta2[c] - dflow[c]
            d2_0 = delta2[c]
            flow0 = dflow[c]
            if cn2 > 0.0 or kn2 > 0.0:
                delta2[c] = (cn2 * delta2[c] / dt + fn) / (cn2 / dt + kn2)
            if c_flow > 0.0:
                dflow[c] += dt * fn / c_flow
            d_inst1 = fn / k_inst if k_inst > 0.0 else 0.0
            d1_1 = delta[c] + dn - d_inst1 - delta2[c] - dflow[c]
            dd1 = d1_1 - d1_0
            dd2 = delta2[c] - d2_0
            was_clipped = state[c] == CLIPPED
            if st == CLIPPED:
                # the no-tension law: a clipped contact's main spring holds no energy
                if not was_clipped:
                    dissip += 0.5 * kn * d1_0 * d1_0
            else:
                dissip += cn * dd1 * dd1 / dt
                scheme -= 0.5 * kn * dd1 * dd1  # the explicit spring
                if was_clipped:
                    dissip -= 0.5 * kn * d1_0 * d1_0  # engaged again
            if k_inst > 0.0:
                scheme += 0.5 * (fn - fprev[c]) ** 2 / k_inst  # the implicit spring
            dissip += cn2 * dd2 * dd2 / dt + fn * (dflow[c] - flow0)
            scheme += 0.5 * kn2 * dd2 * dd2
            if record_start:
                if not was_clipped:
                    e_start += 0.5 * kn * d1_0 * d1_0
                if k_inst > 0.0:
                    e_start += 0.5 * fprev[c] ** 2 / k_inst
                if ks > 0.0:
                    e_start += 0.5 * s0 / ks
            fprev[c] = fn
            state[c] = st
            # power of a prescribed wall on the sphere it pushes
            work += dt * (f_solve * vn_wall + tan_wall)
            if not last:
                continue
            if st != CLIPPED:
                elastic += 0.5 * kn * d1_1 * d1_1
            if k_inst > 0.0:
                elastic += 0.5 * fn * fn / k_inst
            if ks > 0.0:
                elastic += 0.5 * (shear[c, 0] ** 2 + shear[c, 1] ** 2 + shear[c, 2] ** 2) / ks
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
        kinetic, potential = _kinetic_potential(vel, angvel, pos, mass, inertia, gravity,
                                                w_kind, w_mass, w_normal, w_s, w_sdot)
        elastic += _kv2_energy(laws, slot_law, delta2)
        energy[E_KINETIC] = kinetic
        energy[E_ELASTIC] = elastic
        energy[E_POTENTIAL] = potential
        if not (math.isfinite(kinetic) and math.isfinite(elastic)):
            return NONFINITE
    return OK
