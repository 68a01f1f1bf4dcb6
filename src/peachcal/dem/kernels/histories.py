"""The contacts after the solve: each one's episode of the damage record (an impact
starts one, its peak force grows), the landing's share of the scheme's dissipation that
its dashpot takes, the speculative contacts that closed, and the contact law's
histories and ledger terms (law.update_history). Per-contact arrays are indexed by the
place q in the active list, per-slot ones by the slot c (layout.py).
"""

from numba import njit

from peachcal.dem.kernels.law import elastic_energy, update_history
from peachcal.dem.kernels.layout import (
    CLIPPED,
    EP_ENERGY,
    EP_IMPACT,
    EP_PEAK,
    EP_SPEED,
    EP_START,
    INACTIVE,
    INLINED,
    LOADED,
    STICK,
)


@njit(**INLINED)
def update_contacts(t0, dt, h_v, last, record_start, n_active, walls, laws_in, slots, clock,
                    damage, ws, work, dissip, scheme, e_start):
    """Every active contact's histories, energies and episode after the solve (its
    velocities in wrel, wrel_n). Returns the ledger's running sums (work, dissip, scheme,
    e_start) and, on the call's last step, the springs' elastic energy (the second
    elements' apart)."""
    w_normal, w_kind = walls[1], walls[2]
    laws = laws_in[3]
    slot_a, slot_b, slot_wall, state, shear, fprev = slots[0], slots[1], slots[2], slots[3], \
        slots[4], slots[7]
    u_prev = clock[2]
    dissipated, apart, episode = damage[0], damage[1], damage[2]
    con, search, chain = ws.contacts, ws.search, ws.chain
    active, trial_state, wrel_n, a_expl, b_full = con.active, con.trial, con.wrel_n, \
        con.a_expl, con.b_full
    nrm, vwall, speculative, delta = con.nrm, con.vwall, con.speculative, con.delta
    slot_law, tangential = search.slot_law, search.tangential
    wvel_last = ws.motion.wvel_last
    n_s = (u_prev.shape[0] - w_kind.shape[0]) // 6  # the DOF layout: 6 n + nw
    inv_dt = 1.0 / dt
    elastic = 0.0
    for q in range(n_active):
        c = active[q]
        st = trial_state[q]
        wn = wrel_n[q]
        # the force the solve applied, and the one the histories take (no pull)
        f_solve = 0.0 if st == CLIPPED else a_expl[q] - b_full[q] * wn
        fn = max(f_solve, 0.0)
        dn = -dt * wn  # change of the overlap over the step
        d_c = 0.0  # what this contact dissipates in the step
        if fn > 0.0:
            if apart[c] == 1.0:
                # an impact: a new episode, with the approach at the step's start
                apart[c] = 0.0
                a, b = slot_a[c], slot_b[c]
                closing = 0.0
                for d in range(3):
                    v_b = vwall[q, d] if slot_wall[c] else u_prev[3 * b + d]
                    closing -= (u_prev[3 * a + d] - v_b) * nrm[q, d]
                episode[c, EP_START] = t0
                episode[c, EP_PEAK] = fn
                episode[c, EP_ENERGY] = dissipated[c]
                episode[c, EP_IMPACT] = 1.0
                episode[c, EP_SPEED] = closing
            elif fn > episode[c, EP_PEAK]:
                episode[c, EP_PEAK] = fn
        prescribed = slot_wall[c] and w_kind[slot_b[c]] != LOADED
        vn_wall = 0.0
        if prescribed:
            vn_wall = vwall[q, 0] * nrm[q, 0] + vwall[q, 1] * nrm[q, 1] \
                + vwall[q, 2] * nrm[q, 2]
        # a landing: the kinetic energy that the step's dashpot force takes from the
        # change of the contact's relative normal velocity, 1/2 h f_d (w+ - w), is in
        # the scheme's 1/2 |du|^2_M (backward Euler stops it in one step); it is the
        # dashpot's, so the contact books it (docs/dem.md, "Energy ledger"). It
        # vanishes as the step resolves the motion (w+ - w = O(dt)). A speculative
        # contact's force is all dashpot
        landing = 0.0
        if st != CLIPPED and b_full[q] > 0.0:
            a, b = slot_a[c], slot_b[c]
            w_start = 0.0  # the relative normal velocity at the step's start
            for d in range(3):
                if not slot_wall[c]:
                    v_b = u_prev[3 * b + d]
                elif w_kind[b] == LOADED:
                    v_b = u_prev[3 * n_s + b] * w_normal[b, d]
                else:
                    v_b = wvel_last[b, d]
                w_start += (u_prev[3 * a + d] - v_b) * nrm[q, d]
            f_d = f_solve if speculative[q] else -b_full[q] * wn
            landing = 0.5 * h_v * f_d * (wn - w_start)
            scheme -= landing
        if speculative[q]:
            # closed within the step: a contact from the next step on; its dashpot
            # took the approach beyond the gap
            fprev[c] = fn
            state[c] = STICK if fn > 0.0 else INACTIVE
            d_c += f_solve * dn + landing
            dissip += d_c
            dissipated[c] += d_c
            work += dt * f_solve * vn_wall
            continue
        d_c += landing
        li = slot_law[c]
        d_c, scheme, e_start, tan_wall, d1 = update_history(
            laws, chain, li, c, q, st, fn, delta[q], dn, wn, dt, inv_dt, tangential[c],
            prescribed, slots, con.wrel, nrm, vwall, con.f_used, con.f_tan, d_c, scheme,
            e_start, record_start)
        dissip += d_c
        dissipated[c] += d_c
        # power of a prescribed wall on the sphere it pushes
        work += dt * (f_solve * vn_wall + tan_wall)
        if last:
            elastic = elastic_energy(laws, li, c, st, fn, d1, shear, elastic)
    return work, dissip, scheme, e_start, elastic
