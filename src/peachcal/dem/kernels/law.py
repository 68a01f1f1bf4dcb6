"""The contact law, in one place: the normal chain (a Kelvin–Voigt element with, in
series, an instantaneous spring, a second Kelvin–Voigt element and a flow dashpot)
eliminated by backward Euler, the tangential spring and dashpot with Coulomb's limit,
the no-tension clip, and the ledger terms each of them books (docs/dem.md, §2 and
"Energy ledger").

The step calls these per contact: :func:`normal_force` and :func:`turn_shear` for the
explicit parts before the solve, :func:`contact_state` for the state the solve's
velocities imply, :func:`update_history` for the histories and energies after it, and
:func:`relax_apart` for a contact that is apart. A new term of the law goes into these
functions, its coefficient into layout.LAW_FIELDS (and dem.contact.Material), and its
chain coefficients, if any, into :func:`chain_table`.

Indices: ``li`` a law row, ``c`` a slot, ``q`` the contact's place in the active list
(layout.py). The ledger's running sums (work, dissipation, the scheme's share, the start
energy, the elastic energy) are passed in and returned, so that every term is added in
the order the ledger defines.
"""

import math

from numba import njit

from peachcal.dem.kernels.layout import (
    B_CHAIN,
    C_FLOW,
    C_INST,
    C_KV2,
    CLIPPED,
    CN,
    CN2,
    CS,
    FLOW_STEP,
    HELPER,
    INLINED,
    INV_DEN,
    INV_K_INST,
    K_INST,
    KN,
    KN2,
    KS,
    KV2_GAIN,
    MU,
    SLIP,
    STICK,
)


@njit(**HELPER)
def chain_table(laws, dt, out):
    """Each law's normal chain eliminated by backward Euler for a step dt, into ``out``
    (n_laws, N_CHAIN) (docs/dem.md §2): the force is a - b w_n with a = (kn d1 + C_INST
    f_prev + C_KV2 delta2) INV_DEN and b = B_CHAIN, d1 = delta - f_prev INV_K_INST -
    delta2 - flow. A plain KV contact gives a = kn delta and b = cn exactly (YADE's
    law)."""
    for li in range(laws.shape[0]):
        for k in range(out.shape[1]):
            out[li, k] = 0.0
        cn = laws[li, CN]
        k_inst, kn2 = laws[li, K_INST], laws[li, KN2]
        cn2, c_flow = laws[li, CN2], laws[li, C_FLOW]
        den = 1.0
        if k_inst > 0.0:
            out[li, INV_K_INST] = 1.0 / k_inst
            den += cn / (k_inst * dt)
            out[li, C_INST] = cn / (k_inst * dt)
        if kn2 > 0.0 or cn2 > 0.0:
            den += cn / (cn2 + dt * kn2)
            out[li, C_KV2] = cn * kn2 / (cn2 + dt * kn2)
            # the second element's update: delta2+ = (cn2/dt delta2 + f) KV2_GAIN
            out[li, KV2_GAIN] = 1.0 / (cn2 / dt + kn2)
        if c_flow > 0.0:
            den += cn / c_flow
            out[li, FLOW_STEP] = dt / c_flow  # the flow's step: dt f / c_flow
        out[li, INV_DEN] = 1.0 / den
        out[li, B_CHAIN] = cn / den


@njit(**INLINED)
def is_tangential(laws, li, shear, c):
    """Whether slot c (law row li) has a tangential spring or dashpot, or a shear force to
    keep: a slot without either never makes one, so the flag holds for a call."""
    return laws[li, KS] != 0.0 or laws[li, CS] != 0.0 or shear[c, 0] != 0.0 \
        or shear[c, 1] != 0.0 or shear[c, 2] != 0.0


@njit(**INLINED)
def relax_apart(laws, li, c, delta2, dt):
    """An apart contact's second Kelvin–Voigt element recovers under no force (the flow, a
    permanent dent, stays): updates delta2[c]; returns what its dashpot dissipated and
    what its spring's explicit step lost to the scheme [J]."""
    if not (laws[li, CN2] > 0.0 or laws[li, KN2] > 0.0):
        return 0.0, 0.0
    d2_old = delta2[c]
    delta2[c] = laws[li, CN2] * delta2[c] / dt / (laws[li, CN2] / dt + laws[li, KN2])
    dd2 = delta2[c] - d2_old
    return laws[li, CN2] * dd2 * dd2 / dt, 0.5 * laws[li, KN2] * dd2 * dd2


@njit(**INLINED)
def speculative_force(laws, li, gap_overlap, dt):
    """A speculative contact (a gap the step can close): no spring, no shear, only the
    dashpot on the approach beyond the gap (d+ = d + dt d' > 0); returns (a, b) of its
    force a - b w_n."""
    return laws[li, CN] * gap_overlap / dt, laws[li, CN]


@njit(**INLINED)
def normal_force(laws, chain, li, c, overlap, fprev, delta2, dflow):
    """The normal chain's explicit part: (a, b) of the force a - b w_n of slot c at this
    overlap [m] (chain_table)."""
    d1 = overlap - fprev[c] * chain[li, INV_K_INST] - delta2[c] - dflow[c]
    num = laws[li, KN] * d1 + chain[li, C_INST] * fprev[c] + chain[li, C_KV2] * delta2[c]
    return num * chain[li, INV_DEN], chain[li, B_CHAIN]


@njit(**INLINED)
def turn_shear(c, q, shear, nrm):
    """The stored elastic shear force of slot c turned into the new tangent plane (normal
    nrm[q]), its magnitude kept."""
    sn = shear[c, 0] * nrm[q, 0] + shear[c, 1] * nrm[q, 1] + shear[c, 2] * nrm[q, 2]
    old2 = shear[c, 0] ** 2 + shear[c, 1] ** 2 + shear[c, 2] ** 2
    if old2 > 0.0:
        for d in range(3):
            shear[c, d] -= sn * nrm[q, d]
        new = math.sqrt(shear[c, 0] ** 2 + shear[c, 1] ** 2 + shear[c, 2] ** 2)
        if new > 0.0:
            for d in range(3):
                shear[c, d] *= math.sqrt(old2) / new


@njit(**INLINED)
def contact_state(laws, li, c, q, fn, band, trial, speculative, tangential, dt, shear, nrm,
                  wrel, wn, f_tan, tmp):
    """The state that the solve's velocities imply for contact q (slot c) with normal
    force fn [N]: clipped (the dashpot never pulls; a dead band of ``band`` [N] around
    zero keeps the state of a contact whose force is nil either way), stick, or slip
    (the trial shear beyond Coulomb's limit mu fn: its slip force into f_tan[q]).
    ``trial``: the contact's trial state; ``tmp`` (3,) scratch."""
    limit = laws[li, MU] * fn  # Coulomb's limit at this normal force
    if fn < (-band if trial != CLIPPED else band):
        return CLIPPED
    if speculative:
        return STICK
    if not tangential:
        # no shear to trial: it slips (with none) only under a pull
        if limit < 0.0:
            for d in range(3):
                f_tan[q, d] = 0.0
            return SLIP
        return STICK
    ks_dt = laws[li, KS] * dt
    trial2 = 0.0
    for d in range(3):
        tmp[d] = shear[c, d] - ks_dt * (wrel[q, d] - wn * nrm[q, d])
        trial2 += tmp[d] ** 2
    # |trial| > limit, without the root unless it slips
    if limit < 0.0 or trial2 > limit * limit:
        t = math.sqrt(trial2)
        for d in range(3):
            f_tan[q, d] = tmp[d] * (limit / t) if t > 0.0 else 0.0
        return SLIP
    return STICK


@njit(**INLINED)
def update_history(laws, chain, li, c, q, st, fn, overlap, dn, wn, dt, inv_dt, tangential,
                   prescribed, slots, wrel, nrm, vwall, f_used, f_tan, d_c, scheme, e_start,
                   record_start):
    """The histories of contact q (slot c, law row li) after the solve, in state ``st``
    with normal force fn [N] (no pull), its overlap at the step's start and its change
    dn [m], and its relative normal velocity wn [m/s]: the shear (stick: the spring
    takes the tangential motion; slip: Coulomb's force scaled to fn; clipped: dropped),
    the normal chain (second element, flow) and the contact's state and last force.
    Returns the energy it dissipated in the step (``d_c`` in: what the landing booked),
    the scheme's running sum, the start energy's running sum, and the tangential power
    of a prescribed wall on it [W]."""
    state, shear, delta2, dflow, fprev = slots[3], slots[4], slots[5], slots[6], slots[7]
    kn, cn, ks, cs = laws[li, KN], laws[li, CN], laws[li, KS], laws[li, CS]
    k_inst, kn2, cn2, c_flow = laws[li, K_INST], laws[li, KN2], laws[li, CN2], \
        laws[li, C_FLOW]
    # shear: its power on the bodies, then its history
    # (a slot with no tangential law keeps no shear and takes no tangential work)
    s0 = 0.0
    tan_wall = 0.0
    if tangential:
        s0 = shear[c, 0] ** 2 + shear[c, 1] ** 2 + shear[c, 2] ** 2
        if st == STICK:
            # (no tangential spring or dashpot: the shear stays zero, nothing to do)
            if ks != 0.0 or cs != 0.0:
                wt2 = 0.0
                for d in range(3):
                    wt = wrel[q, d] - wn * nrm[q, d]
                    wt2 += wt * wt
                    if prescribed:
                        tan_wall += (shear[c, d] - cs * wt) * vwall[q, d]
                    shear[c, d] -= ks * dt * wt
                d_c += cs * wt2 * dt
                scheme -= 0.5 * ks * dt * dt * wt2
        elif st == SLIP:
            slide = 0.0
            for d in range(3):
                slide += f_used[q, d] * (wrel[q, d] - wn * nrm[q, d])
                if prescribed:
                    tan_wall += f_used[q, d] * vwall[q, d]
                shear[c, d] = f_tan[q, d]
            # the slip force scaled to the final normal force
            mag = math.sqrt(shear[c, 0] ** 2 + shear[c, 1] ** 2 + shear[c, 2] ** 2)
            if mag > 0.0:
                for d in range(3):
                    shear[c, d] *= laws[li, MU] * fn / mag
            # Coulomb: the sliding work less what the shear spring keeps
            d_c -= dt * slide
            if ks > 0.0:
                s1 = shear[c, 0] ** 2 + shear[c, 1] ** 2 + shear[c, 2] ** 2
                d_c -= 0.5 * (s1 - s0) / ks
        else:
            for d in range(3):
                shear[c, d] = 0.0
            if ks > 0.0:
                d_c += 0.5 * s0 / ks  # a clipped contact drops its shear spring
    # normal chain: main spring d1, instantaneous spring, second KV element, flow
    inv_k_inst = chain[li, INV_K_INST]
    d1_0 = overlap - fprev[c] * inv_k_inst - delta2[c] - dflow[c]
    d2_0 = delta2[c]
    flow0 = dflow[c]
    if cn2 > 0.0 or kn2 > 0.0:
        delta2[c] = (cn2 * inv_dt * delta2[c] + fn) * chain[li, KV2_GAIN]
    if c_flow > 0.0:
        dflow[c] += fn * chain[li, FLOW_STEP]
    d_inst1 = fn * inv_k_inst
    d1_1 = overlap + dn - d_inst1 - delta2[c] - dflow[c]
    dd1 = d1_1 - d1_0
    dd2 = delta2[c] - d2_0
    was_clipped = state[c] == CLIPPED
    if st == CLIPPED:
        # the no-tension law: a clipped contact's main spring holds no energy
        if not was_clipped:
            d_c += 0.5 * kn * d1_0 * d1_0
    else:
        d_c += cn * dd1 * dd1 * inv_dt
        scheme -= 0.5 * kn * dd1 * dd1  # the explicit spring
        if was_clipped:
            d_c -= 0.5 * kn * d1_0 * d1_0  # engaged again
    if k_inst > 0.0:
        scheme += 0.5 * (fn - fprev[c]) ** 2 * inv_k_inst  # the implicit spring
    d_c += cn2 * dd2 * dd2 * inv_dt + fn * (dflow[c] - flow0)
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
    return d_c, scheme, e_start, tan_wall, d1_1


@njit(**INLINED)
def elastic_energy(laws, li, c, st, fn, d1, shear, elastic):
    """``elastic`` [J] plus the energy the springs of slot c hold after the step, with the
    main spring's part d1 [m] (the second elements' springs: kv2_energy)."""
    if st != CLIPPED:
        elastic += 0.5 * laws[li, KN] * d1 * d1
    if laws[li, K_INST] > 0.0:
        elastic += 0.5 * fn * fn / laws[li, K_INST]
    if laws[li, KS] > 0.0:
        elastic += 0.5 * (shear[c, 0] ** 2 + shear[c, 1] ** 2 + shear[c, 2] ** 2) \
            / laws[li, KS]
    return elastic


@njit(**HELPER)
def kv2_energy(laws, slot_law, delta2, order, n_used):
    """Energy of the second KV elements' springs over the slots in use [J], summed in
    the order of their keys (``order``)."""
    e = 0.0
    for q in range(n_used):
        c = order[q]
        kn2 = laws[slot_law[c], KN2]
        if kn2 > 0.0 and delta2[c] != 0.0:
            e += 0.5 * kn2 * delta2[c] ** 2
    return e

