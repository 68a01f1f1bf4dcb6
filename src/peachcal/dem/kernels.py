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
of blowing up. The system is symmetric positive definite. The DOFs no dashpot
touches (the spins when no contact has a tangential dashpot, free-flying bodies)
have their mass alone on the diagonal and are solved directly; the coupled rest
matrix-free by conjugate gradients, warm-started from an extrapolated velocity and
preconditioned by Jacobi, or, where that would take more than one iteration, by a
block incomplete Cholesky of the translations (:func:`_factor_translations`, kept for
the steps whose contacts are the same). Clipped normal forces (the dashpot never pulls) and
Coulomb sliding are found by re-solving with the contact states the solution implies.

Contact slots are dense: one per sphere pair (i < j) and one per sphere–wall
pair, so history (shear force, flow, second KV element) lives in fixed arrays.
That is O(n^2) in memory, right for the tens of fruits of a box. The contact loop
visits a candidate list (:func:`_candidates`, a Verlet list with a skin), not
every slot, skips the slots that stay apart beyond any step's reach ("dormant"
in :func:`advance`), and each law's backward-Euler chain coefficients for the call's
dt are computed once (:func:`_chain`). These change the cost, not the result
(docs/dem.md, "Cost of a step").
"""

import math
from collections import namedtuple

import numpy as np
from numba import njit

#: the helpers of advance allocate nothing, so they are compiled without the runtime's
#: reference counts (numba's ``_nrt`` option; one that allocated would not compile):
#: with them, every call made an atomic increment and decrement per array argument,
#: about 130 a step and 17 % of the paper box's step (docs/dem.md, "Cost of a step")
HELPER = {"cache": True, "_nrt": False}

(OK, NONFINITE, EXCESSIVE_OVERLAP, SOLVER_FAILED, STEP_TOO_LARGE, STREAM_ENDED,
 EVENTS_FULL) = range(7)

# wall kinds
FIXED, SINE, TRACE, LOADED, STREAM = 0, 1, 2, 3, 4
# contact states
INACTIVE, STICK, SLIP, CLIPPED = 0, 1, 2, 3
# columns of the law table
KN, CN, KS, CS, MU, K_INST, KN2, CN2, C_FLOW = range(9)

#: relative force imbalance at which the velocity solve stops (of the force scale)
SOLVE_RTOL = 1e-10
MAX_CG_ITERATIONS = 400
#: Jacobi-preconditioned CG iterations above which the block incomplete Cholesky of
#: the translations is worth its cost, and how often (steps) Jacobi alone is tried again
IC_WORTH = 1
IC_PROBE_STEPS = 100
#: while Jacobi alone keeps taking more than twice the factorization's iterations (+1),
#: the trials come at twice the interval each time, up to this many steps
IC_PROBE_MAX_STEPS = 1600
#: a factorization serves as the preconditioner of later solves while the contacts of
#: the solve and their dashpots are those it was made for, for at most this many steps
#: (only the normals have turned since: the preconditioner is then inexact, still
#: symmetric positive definite, and the CG's tolerance is unchanged)
IC_REFRESH_STEPS = 20
MAX_STATE_PASSES = 6
MAX_STATE_CHANGES = 2
#: share of the force scale below which a contact's force counts as nil
CLIP_BAND = 1e-6
#: largest overlap and largest move in one step, as shares of the radius
MAX_OVERLAP_SHARE = 0.5
MAX_MOVE_SHARE = 0.2
#: a gap below this share of the radius is round-off: the bodies touch
TOUCH_TOLERANCE = 1e-9
#: round-off allowance of the cheap apart test, as a share of the radius
REACH_SLACK = 1e-9
#: the skin of the candidate list, as a share of the smallest radius: a slot whose gap is
#: wider than this (and has nothing to relax) is left out of the contact loop until some
#: body or wall has moved far enough to close it
SKIN_SHARE = 0.15


@njit(**HELPER)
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


@njit(**HELPER)
def wall_displacements(t, w_kind, w_normal, w_amp, w_freq, w_phase, w_tab_t, w_tab_v,
                       w_tab_n, w_s, out):
    """Displacement of every wall from its reference point at time t [m], into out (nw, 3)."""
    g = 0.0
    for j in range(w_kind.shape[0]):
        kind = w_kind[j]
        for d in range(3):
            out[j, d] = 0.0
        if kind == SINE:
            # walls of one table share one motion: its sine is taken once
            if not (j > 0 and w_kind[j - 1] == SINE and w_freq[j - 1] == w_freq[j]
                    and w_phase[j - 1] == w_phase[j]):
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
        elif kind == STREAM:
            # a window of a long signal, sampled at w_freq from the time in tab_t[j, 0]
            # (run.py refills it ahead of the steps), linear between the samples
            x = (t - w_tab_t[j, 0]) * w_freq[j]
            k = min(max(math.floor(x), 0), w_tab_n[j] - 2)
            f = min(max(x - k, 0.0), 1.0)
            for d in range(3):
                out[j, d] = w_tab_v[j, k, d] * (1.0 - f) + w_tab_v[j, k + 1, d] * f
        elif kind == LOADED:
            for d in range(3):
                out[j, d] = w_s[j] * w_normal[j, d]


@njit(**HELPER)
def stream_end(w_kind, w_freq, w_tab_t, w_tab_n):
    """The last time [s] every STREAM wall's window covers (inf without one)."""
    end = math.inf
    for j in range(w_kind.shape[0]):
        if w_kind[j] == STREAM:
            end = min(end, w_tab_t[j, 0] + (w_tab_n[j] - 1) / w_freq[j])
    return end


@njit(**HELPER)
def _contact_velocities(u, n_s, active, n_active, slot_a, slot_b, slot_wall, w_kind, nrm, la,
                        lb, vwall, tangential, out, out_n):
    """out_n[q] = the normal component, along nrm[q], of the velocity of body a relative
    to body b at the active contact q (slot active[q]), from the DOF vector u and the
    walls' prescribed velocities vwall[q]; out[q] = the whole relative velocity where
    the slot is tangential (a contact with no tangential spring or dashpot needs only
    the normal part, which the spins do not move). Per-contact arrays are indexed by
    the place in the active list, per-slot ones by the slot (advance's layout)."""
    spin0 = u.shape[0] - 3 * n_s  # the DOF layout: see advance
    for q in range(n_active):
        c = active[q]
        a, b = slot_a[c], slot_b[c]
        ia = 3 * a
        w0, w1, w2 = u[ia], u[ia + 1], u[ia + 2]
        if slot_wall[c]:
            if w_kind[b] == LOADED:
                s_dot = u[3 * n_s + b]
                w0 -= s_dot * nrm[q, 0]
                w1 -= s_dot * nrm[q, 1]
                w2 -= s_dot * nrm[q, 2]
            else:
                w0 -= vwall[q, 0]
                w1 -= vwall[q, 1]
                w2 -= vwall[q, 2]
        else:
            ib = 3 * b
            w0 -= u[ib]
            w1 -= u[ib + 1]
            w2 -= u[ib + 2]
        if not tangential[c]:
            out_n[q] = w0 * nrm[q, 0] + w1 * nrm[q, 1] + w2 * nrm[q, 2]
            continue
        # rotational part: (l_a w_a + l_b w_b) x n
        ra = spin0 + 3 * a
        r0 = la[q] * u[ra]
        r1 = la[q] * u[ra + 1]
        r2 = la[q] * u[ra + 2]
        if not slot_wall[c]:
            rb = spin0 + 3 * b
            r0 += lb[q] * u[rb]
            r1 += lb[q] * u[rb + 1]
            r2 += lb[q] * u[rb + 2]
        o0 = w0 - (r1 * nrm[q, 2] - r2 * nrm[q, 1])
        o1 = w1 - (r2 * nrm[q, 0] - r0 * nrm[q, 2])
        o2 = w2 - (r0 * nrm[q, 1] - r1 * nrm[q, 0])
        out[q, 0], out[q, 1], out[q, 2] = o0, o1, o2
        out_n[q] = o0 * nrm[q, 0] + o1 * nrm[q, 1] + o2 * nrm[q, 2]


@njit(**HELPER)
def _normal_dashpots(u, y, n_plain, plain_dof, plain_n, plain_hb):
    """y += h C u over the contacts with a normal dashpot alone between two spheres or
    a sphere and a prescribed wall, as the solve's setup packed them: the DOFs of a and
    b (-1 for a wall) in plain_dof (n, 2), the normal, and h times the dashpot; returns
    u.(h C u) over them. The sums of _dashpots' normal branch, without the slots'
    look-ups."""
    quad = 0.0
    for q in range(n_plain):
        ia, ib = plain_dof[q, 0], plain_dof[q, 1]
        n0, n1, n2 = plain_n[q, 0], plain_n[q, 1], plain_n[q, 2]
        wn = u[ia] * n0 + u[ia + 1] * n1 + u[ia + 2] * n2
        if ib >= 0:
            wn -= u[ib] * n0 + u[ib + 1] * n1 + u[ib + 2] * n2
        s = plain_hb[q] * wn
        quad += s * wn
        y[ia] += s * n0
        y[ia + 1] += s * n1
        y[ia + 2] += s * n2
        if ib >= 0:
            y[ib] -= s * n0
            y[ib + 1] -= s * n1
            y[ib + 2] -= s * n2
    return quad


@njit(**HELPER)
def _dashpots(u, y, h, n_s, listed, n_listed, active, slot_a, slot_b, slot_wall, w_kind, nrm,
              la, lb, b_eff, cs_eff):
    """y += h C u, the contact dashpots' part of (M + h C) u, over the active contacts
    listed (by their place in the active list) in the first n_listed of ``listed``;
    returns u.(h C u). The walls' prescribed velocities are excluded (they are in the
    right-hand side)."""
    quad = 0.0
    spin0 = u.shape[0] - 3 * n_s
    for k in range(n_listed):
        q = listed[k]
        c = active[q]
        if b_eff[q] == 0.0 and cs_eff[q] == 0.0:
            continue
        a, b = slot_a[c], slot_b[c]
        ia = 3 * a
        ib = 3 * b
        ra = spin0 + 3 * a
        rb = spin0 + 3 * b
        n0, n1, n2 = nrm[q, 0], nrm[q, 1], nrm[q, 2]
        wall = slot_wall[c]
        loaded = wall and w_kind[b] == LOADED
        if cs_eff[q] == 0.0:
            # the normal dashpot alone: the spins neither move the contact point along
            # n nor feel a force along n, so only the translations enter
            wn = u[ia] * n0 + u[ia + 1] * n1 + u[ia + 2] * n2
            if loaded:
                wn -= u[3 * n_s + b] * (n0 * n0 + n1 * n1 + n2 * n2)
            elif not wall:
                wn -= u[ib] * n0 + u[ib + 1] * n1 + u[ib + 2] * n2
            s = h * b_eff[q] * wn
            quad += s * wn
            y[ia] += s * n0
            y[ia + 1] += s * n1
            y[ia + 2] += s * n2
            if loaded:
                y[3 * n_s + b] -= s * (n0 * n0 + n1 * n1 + n2 * n2)
            elif not wall:
                y[ib] -= s * n0
                y[ib + 1] -= s * n1
                y[ib + 2] -= s * n2
            continue
        # relative velocity of a to b at the contact point
        r0 = la[q] * u[ra]
        r1 = la[q] * u[ra + 1]
        r2 = la[q] * u[ra + 2]
        w0, w1, w2 = u[ia], u[ia + 1], u[ia + 2]
        if loaded:
            s_dot = u[3 * n_s + b]
            w0 -= s_dot * n0
            w1 -= s_dot * n1
            w2 -= s_dot * n2
        elif not wall:
            w0 -= u[ib]
            w1 -= u[ib + 1]
            w2 -= u[ib + 2]
            r0 += lb[q] * u[rb]
            r1 += lb[q] * u[rb + 1]
            r2 += lb[q] * u[rb + 2]
        w0 -= r1 * n2 - r2 * n1
        w1 -= r2 * n0 - r0 * n2
        w2 -= r0 * n1 - r1 * n0
        # the dashpot forces on a, f = -b w_n n - cs w_t, and their torques
        wn = w0 * n0 + w1 * n1 + w2 * n2
        f0 = -b_eff[q] * wn * n0 - cs_eff[q] * (w0 - wn * n0)
        f1 = -b_eff[q] * wn * n1 - cs_eff[q] * (w1 - wn * n1)
        f2 = -b_eff[q] * wn * n2 - cs_eff[q] * (w2 - wn * n2)
        quad -= h * (f0 * w0 + f1 * w1 + f2 * w2)
        t0 = n1 * f2 - n2 * f1
        t1 = n2 * f0 - n0 * f2
        t2 = n0 * f1 - n1 * f0
        y[ia] -= h * f0
        y[ia + 1] -= h * f1
        y[ia + 2] -= h * f2
        y[ra] += h * la[q] * t0
        y[ra + 1] += h * la[q] * t1
        y[ra + 2] += h * la[q] * t2
        if loaded:
            y[3 * n_s + b] += h * (f0 * n0 + f1 * n1 + f2 * n2)
        elif not wall:
            y[ib] += h * f0
            y[ib + 1] += h * f1
            y[ib + 2] += h * f2
            y[rb] += h * lb[q] * t0
            y[rb + 1] += h * lb[q] * t1
            y[rb + 2] += h * lb[q] * t2
    return quad


@njit(**HELPER)
def _invert_block(block, i, out):
    """out[i] = block[i]^-1 for the symmetric 3x3 blocks stored row-major in rows of 9;
    False when block[i] is not positive definite."""
    m00, m01, m02 = block[i, 0], block[i, 1], block[i, 2]
    m11, m12, m22 = block[i, 4], block[i, 5], block[i, 8]
    c00 = m11 * m22 - m12 * m12
    c01 = m12 * m02 - m01 * m22
    c02 = m01 * m12 - m11 * m02
    det = m00 * c00 + m01 * c01 + m02 * c02
    if not (m00 > 0.0 and m00 * m11 - m01 * m01 > 0.0 and det > 0.0):
        return False
    inv = 1.0 / det
    out[i, 0] = c00 * inv
    out[i, 1] = out[i, 3] = c01 * inv
    out[i, 2] = out[i, 6] = c02 * inv
    out[i, 4] = (m00 * m22 - m02 * m02) * inv
    out[i, 5] = out[i, 7] = (m02 * m01 - m00 * m12) * inv
    out[i, 8] = (m00 * m11 - m01 * m01) * inv
    return True


@njit(**HELPER)
def _factor_translations(h, n_s, mass, free, is_coupled, active, n_active, slot_a, slot_b,
                         slot_wall, nrm, b_eff, cs_eff, in_ic, block, block_inv, lower,
                         ic_pairs, ic_bodies, ic_count):
    """Block incomplete Cholesky, A ~ L D L^T, of the translational part of M + h C:
    one 3x3 block per body, one off-diagonal block per sphere pair in contact, no fill
    (IC(0)), eliminated in body order. A contact's block is K = h (b n n^T + cs (I -
    n n^T)) = alpha n n^T + beta I; the translations' coupling to spins and loaded walls
    is left to the Jacobi part of the preconditioner. Exact where each body touches at
    most one body of a higher index, as in the columns of a box (eliminating a body then
    makes no fill): CG ends in one iteration whatever the materials; elsewhere (cycles,
    a body under two others) approximate and still symmetric positive definite. The
    factor is listed for _precondition: the eliminated pairs in order as rows (3 a,
    3 b, slot) of ic_pairs, the bodies in it in ic_bodies, their numbers in ic_count.
    Returns False when a pivot block is not positive definite (the caller uses Jacobi
    alone). nrm, b_eff and cs_eff are indexed by the place in the active list, lower by
    the slot (advance's layout)."""
    for i in range(n_s):
        k = 3 * i
        ok = (is_coupled[k] == 1 and is_coupled[k + 1] == 1 and is_coupled[k + 2] == 1
              and free[k] == 1.0 and free[k + 1] == 1.0 and free[k + 2] == 1.0)
        in_ic[i] = 2 if ok else 0  # 2: in, block not inverted yet; 1: inverted
        for d in range(3):
            for e in range(3):
                block[i, 3 * d + e] = mass[i] if d == e else 0.0
    for q in range(n_active):
        c = active[q]
        bc, cs = b_eff[q], cs_eff[q]
        if bc == 0.0 and cs == 0.0:
            continue
        a, b = slot_a[c], slot_b[c]
        alpha, beta = h * (bc - cs), h * cs
        pair = not slot_wall[c]
        for d in range(3):
            for e in range(3):
                v = alpha * nrm[q, d] * nrm[q, e] + (beta if d == e else 0.0)
                if in_ic[a]:
                    block[a, 3 * d + e] += v
                if pair and in_ic[b]:
                    block[b, 3 * d + e] += v
    # elimination in slot order: pairs (a < b) are ordered by a, so every contact of a
    # body with a lower one comes before its own: its block is final when first used
    n_pairs = 0
    for q in range(n_active):
        c = active[q]
        a, b = slot_a[c], slot_b[c]
        if slot_wall[c] or in_ic[a] == 0 or in_ic[b] == 0:
            continue
        bc, cs = b_eff[q], cs_eff[q]
        if bc == 0.0 and cs == 0.0:
            continue
        if in_ic[a] == 2:
            if not _invert_block(block, a, block_inv):
                return False
            in_ic[a] = 1
        alpha, beta = h * (bc - cs), h * cs
        n0, n1, n2 = nrm[q, 0], nrm[q, 1], nrm[q, 2]
        # w = D_a^-1 n; L_ba = -K D_a^-1 = -(alpha n w^T + beta D_a^-1)
        w0 = block_inv[a, 0] * n0 + block_inv[a, 1] * n1 + block_inv[a, 2] * n2
        w1 = block_inv[a, 3] * n0 + block_inv[a, 4] * n1 + block_inv[a, 5] * n2
        w2 = block_inv[a, 6] * n0 + block_inv[a, 7] * n1 + block_inv[a, 8] * n2
        for d in range(3):
            nd = alpha * nrm[q, d]
            lower[c, 3 * d] = -(nd * w0 + beta * block_inv[a, 3 * d])
            lower[c, 3 * d + 1] = -(nd * w1 + beta * block_inv[a, 3 * d + 1])
            lower[c, 3 * d + 2] = -(nd * w2 + beta * block_inv[a, 3 * d + 2])
        # D_b -= K D_a^-1 K = D_b + L_ba K, L_ba K = alpha (L_ba n) n^T + beta L_ba
        for d in range(3):
            ln = lower[c, 3 * d] * n0 + lower[c, 3 * d + 1] * n1 + lower[c, 3 * d + 2] * n2
            for e in range(3):
                block[b, 3 * d + e] += alpha * ln * nrm[q, e] + beta * lower[c, 3 * d + e]
        ic_pairs[n_pairs, 0] = 3 * a
        ic_pairs[n_pairs, 1] = 3 * b
        ic_pairs[n_pairs, 2] = c
        n_pairs += 1
    n_bodies = 0
    for i in range(n_s):
        if in_ic[i] == 2:
            if not _invert_block(block, i, block_inv):
                return False
            in_ic[i] = 1
        if in_ic[i]:
            ic_bodies[n_bodies] = i
            n_bodies += 1
    ic_count[0] = n_pairs
    ic_count[1] = n_bodies
    return True


@njit(**HELPER)
def _precondition(r, z, n_cg, inv_diag, use_ic, block_inv, lower, ic_pairs, ic_bodies,
                  ic_count):
    """z = P^-1 r over the solve's first n_cg DOFs: Jacobi on every coupled DOF, then,
    when ``use_ic``, the block incomplete Cholesky of the translations over it, as
    _factor_translations listed it. inv_diag is 1 on the factorization's translations
    (advance leaves them so), which makes z = r there, where the factor starts."""
    for k in range(n_cg):
        z[k] = r[k] * inv_diag[k]
    if not use_ic:
        return
    n_pairs, n_bodies = ic_count[0], ic_count[1]
    # forward: y = L^-1 r, in elimination order
    for q in range(n_pairs):
        ia, ib, c = ic_pairs[q, 0], ic_pairs[q, 1], ic_pairs[q, 2]
        y0, y1, y2 = z[ia], z[ia + 1], z[ia + 2]
        for d in range(3):
            z[ib + d] -= (lower[c, 3 * d] * y0 + lower[c, 3 * d + 1] * y1
                          + lower[c, 3 * d + 2] * y2)
    # y = D^-1 y
    for q in range(n_bodies):
        i = ic_bodies[q]
        k = 3 * i
        y0, y1, y2 = z[k], z[k + 1], z[k + 2]
        for d in range(3):
            z[k + d] = block_inv[i, 3 * d] * y0 + block_inv[i, 3 * d + 1] * y1 \
                + block_inv[i, 3 * d + 2] * y2
    # backward: x = L^-T y, in reverse order
    for q in range(n_pairs - 1, -1, -1):
        ia, ib, c = ic_pairs[q, 0], ic_pairs[q, 1], ic_pairs[q, 2]
        x0, x1, x2 = z[ib], z[ib + 1], z[ib + 2]
        for d in range(3):
            z[ia + d] -= lower[c, d] * x0 + lower[c, 3 + d] * x1 + lower[c, 6 + d] * x2


#: the CG's sums may be reassociated (vectorised); nothing else of fast-math (NaN and
#: infinities keep their meaning)
CG_FASTMATH = {"reassoc", "contract"}


@njit(**HELPER, fastmath=CG_FASTMATH)
def _solve_coupled(u, rhs, h, n_s, n_cg, mass_dof, inv_diag, use_ic, block_inv, lower,
                   ic_pairs, ic_bodies, ic_count, active, n_active, slot_a, slot_b, slot_wall,
                   w_kind, nrm, la, lb, b_eff, cs_eff, tol, r, z, p, ap, n_plain, plain_dof,
                   plain_n, plain_hb, general, n_general):
    """Preconditioned CG for (M + h C) u = rhs over the coupled DOFs (those with
    inv_diag > 0), u warm-started there (the others are solved already); the
    preconditioner is _precondition's. The coupled DOFs lie in the first n_cg (the
    spins only when a tangential dashpot couples one: advance's DOF layout). Returns
    the number of iterations, or -1 without convergence."""
    n = n_cg
    for k in range(n):
        ap[k] = mass_dof[k] * u[k]
    _normal_dashpots(u, ap, n_plain, plain_dof, plain_n, plain_hb)
    if n_general:
        _dashpots(u, ap, h, n_s, general, n_general, active, slot_a, slot_b, slot_wall,
                  w_kind, nrm, la, lb, b_eff, cs_eff)
    rmax = 0.0
    for k in range(n):
        rk = (rhs[k] - ap[k]) if inv_diag[k] > 0.0 else 0.0
        r[k] = rk
        rmax = max(rmax, abs(rk))
    _precondition(r, z, n, inv_diag, use_ic, block_inv, lower, ic_pairs, ic_bodies,
                  ic_count)
    rz = 0.0
    for k in range(n):
        p[k] = z[k]  # zero off the coupled DOFs: the search lives on them
        rz += r[k] * z[k]
    it = 0
    while rmax > tol:
        if it >= MAX_CG_ITERATIONS:
            return -1
        pap = 0.0
        for k in range(n):
            apk = mass_dof[k] * p[k]
            ap[k] = apk
            pap += apk * p[k]
        pap += _normal_dashpots(p, ap, n_plain, plain_dof, plain_n, plain_hb)
        if n_general:
            pap += _dashpots(p, ap, h, n_s, general, n_general, active, slot_a, slot_b,
                             slot_wall, w_kind, nrm, la, lb, b_eff, cs_eff)
        if pap <= 0.0:
            return -1
        alpha = rz / pap
        rmax = 0.0
        for k in range(n):
            u[k] += alpha * p[k]
            rk = r[k] - alpha * ap[k] * (1.0 if inv_diag[k] > 0.0 else 0.0)
            r[k] = rk
            rmax = max(rmax, abs(rk))
        it += 1
        if rmax <= tol:
            break
        _precondition(r, z, n, inv_diag, use_ic, block_inv, lower, ic_pairs, ic_bodies,
                      ic_count)
        rz_new = 0.0
        for k in range(n):
            rz_new += r[k] * z[k]
        beta = rz_new / rz
        rz = rz_new
        for k in range(n):
            p[k] = z[k] + beta * p[k]
    return it


# columns of the chain table (_chain)
INV_K_INST, C_INST, C_KV2, INV_DEN, B_CHAIN, KV2_GAIN, FLOW_STEP = range(7)


@njit(**HELPER)
def episode_row(c, t, episode, dissipated, row):
    """Slot c's contact episode ended at time t [s] as a row of events (EV_* columns),
    into ``row`` (7,); dem.run.Simulation.episodes ends the open ones with it too."""
    row[EV_SLOT] = c
    row[EV_START] = episode[c, EP_START]
    row[EV_END] = t
    row[EV_PEAK] = episode[c, EP_PEAK]
    row[EV_ENERGY] = dissipated[c] - episode[c, EP_ENERGY]
    row[EV_IMPACT] = episode[c, EP_IMPACT]
    row[EV_SPEED] = episode[c, EP_SPEED]


@njit(**HELPER)
def _lose(c, t, apart, episode, dissipated, events, n_events):
    """Slot c's gap opened at time t [s] (it was touching): its contact episode ends (a
    row of events) and its next touch is an impact."""
    if apart[c] == 0.0:
        episode_row(c, t, episode, dissipated, events[n_events[0]])
        n_events[0] += 1
    apart[c] = 1.0


@njit(cache=True)
def _chain(laws, dt):
    """Each law's normal chain eliminated by backward Euler for a step dt (docs/dem.md
    §2): the force is a - b w_n with a = (kn d1 + C_INST f_prev + C_KV2 delta2) INV_DEN
    and b = B_CHAIN, d1 = delta - f_prev INV_K_INST - delta2 - flow. A plain KV contact
    gives a = kn delta and b = cn exactly (YADE's law)."""
    out = np.zeros((laws.shape[0], 7))
    for li in range(laws.shape[0]):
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
    return out


@njit(**HELPER)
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


@njit(**HELPER)
def _kv2_energy(laws, slot_law, delta2):
    """Energy of the second KV elements' springs over all slots [J]."""
    e = 0.0
    for c in range(delta2.shape[0]):
        kn2 = laws[slot_law[c], KN2]
        if kn2 > 0.0 and delta2[c] != 0.0:
            e += 0.5 * kn2 * delta2[c] ** 2
    return e


@njit(**HELPER)
def _candidates(n_candidates, built, candidates, skin, dt, accel_scale, vmax, pos, pos_ref,
                wdisp, wdisp_ref, radius, slot_a, slot_b, slot_wall, w_point, w_normal, state,
                delta2):
    """The slots the contact loop visits, in slot order; returns their number.

    A slot is left out when its gap exceeds ``skin`` at the build and it has nothing to
    relax (inactive, second element at rest). It stays out while the largest move of a
    body or wall since the build, twice, plus the reach of one step stays below the skin:
    its gap then stays beyond the reach, which is exactly when the full loop skips it, so
    the list changes the cost and never the result. Rebuilt otherwise, or when built[0]
    is 0; built[1] counts the builds. ``vmax``: the largest speed of a body or wall
    [m/s]."""
    n_s, n_w, n_slots = pos.shape[0], wdisp.shape[0], slot_a.shape[0]
    # the reach of one step, as in the contact loop, with a margin for round-off
    reach = 4.0 * dt * vmax + 2.0 * dt * dt * accel_scale + 1e-9 * skin
    if built[0] == 1:
        # moves relative to a frame (the first wall's): a gap changes by no more than
        # the relative moves of its two sides, so a box moving as one rebuilds nothing
        f0, f1, f2 = 0.0, 0.0, 0.0
        if n_w > 0:
            f0 = wdisp[0, 0] - wdisp_ref[0, 0]
            f1 = wdisp[0, 1] - wdisp_ref[0, 1]
            f2 = wdisp[0, 2] - wdisp_ref[0, 2]
        move2 = 0.0
        for i in range(n_s):
            m2 = (pos[i, 0] - pos_ref[i, 0] - f0) ** 2 + (pos[i, 1] - pos_ref[i, 1] - f1) ** 2 \
                + (pos[i, 2] - pos_ref[i, 2] - f2) ** 2
            move2 = max(move2, m2)
        for j in range(n_w):
            m2 = (wdisp[j, 0] - wdisp_ref[j, 0] - f0) ** 2 \
                + (wdisp[j, 1] - wdisp_ref[j, 1] - f1) ** 2 \
                + (wdisp[j, 2] - wdisp_ref[j, 2] - f2) ** 2
            move2 = max(move2, m2)
        if 2.0 * math.sqrt(move2) + reach < skin:
            return n_candidates
    for i in range(n_s):
        for d in range(3):
            pos_ref[i, d] = pos[i, d]
    for j in range(n_w):
        for d in range(3):
            wdisp_ref[j, d] = wdisp[j, d]
    everything = reach >= skin  # a step reaches beyond the skin: no slot may be left out
    n = 0
    for c in range(n_slots):
        a, b = slot_a[c], slot_b[c]
        if not everything and state[c] == INACTIVE and delta2[c] == 0.0:
            if slot_wall[c]:
                height = 0.0
                for d in range(3):
                    height += (pos[a, d] - w_point[b, d] - wdisp[b, d]) * w_normal[b, d]
                gap = height - radius[a]
            else:
                dist2 = 0.0
                for d in range(3):
                    dist2 += (pos[a, d] - pos[b, d]) ** 2
                gap = math.sqrt(dist2) - radius[a] - radius[b]
            if gap > skin:
                continue
        candidates[n] = c
        n += 1
    built[0] = 0 if everything else 1
    built[1] += 1
    return n


#: the kernel's inputs, grouped; built in one place (scene.PackedScene.kernel_inputs)
Bodies = namedtuple("Bodies", "pos vel angvel radius mass inertia free ext_force")
Walls = namedtuple("Walls", "point normal kind amp freq phase tab_t tab_v tab_n mass s sdot")
Laws = namedtuple("Laws", "mat_s mat_w law_index table")
Slots = namedtuple("Slots", "a b wall state shear delta2 dflow fprev")
Clock = namedtuple("Clock", "time gravity u_prev energy counters")
#: per slot, since the record's start: the energy its dashpots, sliding and clipping
#: dissipated [J], whether it is apart now (1) or touching (0), and its current
#: contact episode (EP_* columns); the episodes that ended, one row each (EV_*
#: columns) in events, n_events[0] of them. A slot's peak force and impacts are its
#: episodes' (dem.run.Simulation.contact_totals)
Damage = namedtuple("Damage", "dissipated apart episode events n_events")
#: an episode: its start [s], peak normal force [N], the slot's dissipated energy at its
#: start [J] (an ended one's EV_ENERGY is what it dissipated since), whether an impact
#: began it (1) or the record's start (0), and the approach speed then [m/s]
EP_START, EP_PEAK, EP_ENERGY, EP_IMPACT, EP_SPEED = range(5)
EV_SLOT, EV_START, EV_END, EV_PEAK, EV_ENERGY, EV_IMPACT, EV_SPEED = range(7)

#: a contact is lost when its gap opens wider than this share of the smaller radius
#: (3 um for a peach): every lift-off counts, touching neighbours at rest do not
IMPACT_GAP_SHARE = 1e-4

# the energy record (docs/dem.md, "Energy ledger"): energies after the last call [J], then
# the ledger since its start: work put in, physical dissipation, the scheme's own
# dissipation, the mechanical energy at the start and whether that start is recorded
E_KINETIC, E_ELASTIC, E_POTENTIAL, E_WORK, E_DISSIPATED, E_SCHEME, E_START, E_STARTED = range(8)
N_ENERGY = 8


@njit(cache=True)
def advance(n_steps, dt, bodies, walls, laws_in, slots, clock, damage):
    """Advance the scene ``n_steps`` steps of ``dt`` [s] in place.

    The degrees of freedom (DOFs) are laid out as the translations of the bodies (3 n),
    the loaded walls' motions along their normals (nw, one per wall) and the bodies'
    spins (3 n): body i's translation d is DOF 3 i + d, wall j's is 3 n + j, body i's
    spin d is 3 n + nw + 3 i + d. The spins come last so that the solve's vectors stop
    before them when no tangential dashpot couples a spin.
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
    u_prev (6 n + nw,) the DOF velocities one step back (warm start only); energy (N_ENERGY,)
    the energy record (E_* indices; all zero: the ledger starts at the next step);
    counters (3,) steps done, CG iterations and velocity solves (state passes), in total.
    damage (Damage): per slot, dissipated [J] and apart (1.0 when apart, 0.0 when
    touching), accumulated over the steps; the
    current contact episodes (ns, 5) and the ended ones, events (cap, 7) with
    n_events (1,) rows: the call returns EVENTS_FULL between two steps when a step
    could overflow it (the caller empties it and calls again for the rest).
    Returns OK or an error status; the state is then that of the failed step.
    """
    pos, vel, angvel, radius, mass, inertia, free, ext_force = bodies
    (w_point, w_normal, w_kind, w_amp, w_freq, w_phase, w_tab_t, w_tab_v, w_tab_n, w_mass,
     w_s, w_sdot) = walls
    mat_s, mat_w, law_index, laws = laws_in
    slot_a, slot_b, slot_wall, state, shear, delta2, dflow, fprev = slots
    time, gravity, u_prev, energy, counters = clock
    dissipated, apart, episode, events, n_events = damage
    n_s = pos.shape[0]
    n_w = w_point.shape[0]
    n_dof = 6 * n_s + n_w
    spin0 = 3 * n_s + n_w  # the first spin DOF
    n_slots = slot_a.shape[0]
    slot_law = np.empty(n_slots, dtype=np.int64)
    for c in range(n_slots):
        mb = mat_w[slot_b[c]] if slot_wall[c] else mat_s[slot_b[c]]
        slot_law[c] = law_index[mat_s[slot_a[c]], mb]
    # the slots with a tangential spring or dashpot (or a shear force to keep: a slot
    # without either never makes one, so the flag holds for the call)
    # with no tangential slot nothing puts a torque on a body: every spin keeps its
    # value (a blocked one is zero), and the step's loops over the DOFs stop before
    # the spins (the DOF layout puts them last)
    n_moving = spin0
    tangential = np.empty(n_slots, dtype=np.bool_)
    for c in range(n_slots):
        li = slot_law[c]
        tangential[c] = laws[li, KS] != 0.0 or laws[li, CS] != 0.0 or shear[c, 0] != 0.0 \
            or shear[c, 1] != 0.0 or shear[c, 2] != 0.0
        if tangential[c]:
            n_moving = n_dof

    chain = _chain(laws, dt)
    inv_dt = 1.0 / dt
    mass_dof = np.empty(n_dof)
    for i in range(n_s):
        for d in range(3):
            mass_dof[3 * i + d] = mass[i]
            mass_dof[spin0 + 3 * i + d] = inertia[i]
    for j in range(n_w):
        mass_dof[3 * n_s + j] = w_mass[j] if w_kind[j] == LOADED else 1.0

    inv_mass = 1.0 / mass_dof
    body_load = np.zeros(n_dof)  # gravity and the constant loads on the translations [N]
    for i in range(n_s):
        for d in range(3):
            body_load[3 * i + d] = mass[i] * gravity[d] + ext_force[i, d]
    u = np.empty(n_dof)
    rhs = np.empty(n_dof)
    diag = np.empty(n_dof)
    cg_r = np.empty(n_dof)
    cg_z = np.empty(n_dof)
    cg_p = np.empty(n_dof)
    cg_ap = np.empty(n_dof)
    is_coupled = np.zeros(n_dof, dtype=np.int64)
    # the solve's dashpots: the plain normal ones packed, the others by slot
    plain_dof = np.zeros((n_slots, 2), dtype=np.int64)
    plain_n = np.zeros((n_slots, 3))
    plain_hb = np.zeros(n_slots)
    general = np.empty(n_slots, dtype=np.int64)
    in_ic = np.zeros(n_s, dtype=np.int64)
    prefer_ic = False
    since_probe = 0
    probe_every = IC_PROBE_STEPS
    # the factorization in ic_*: made at step ic_step (-1: none) for the contacts
    # stamped ic_epoch in ic_stamp with dashpots ic_b, ic_cs; ic_good: it succeeded;
    # ic_fresh: the CG iterations with it when new
    ic_step = -1
    ic_epoch = 0
    ic_n = 0
    ic_good = False
    ic_fresh = 0
    ic_stamp = np.zeros(n_slots, dtype=np.int64)
    ic_b = np.zeros(n_slots)
    ic_cs = np.zeros(n_slots)
    ic_block = np.zeros((n_s, 9))
    ic_block_inv = np.zeros((n_s, 9))
    ic_lower = np.zeros((n_slots, 9))
    ic_pairs = np.zeros((n_slots, 3), dtype=np.int64)
    ic_bodies = np.zeros(n_s, dtype=np.int64)
    ic_count = np.zeros(2, dtype=np.int64)
    inv_diag = np.ones(n_dof)
    # a step's contacts: the slots in active[:n_active]; their per-step arrays below are
    # indexed by the place q in that list (active[q] is the slot), so that the few
    # contacts of a step sit together in memory whatever their slots (a slot's own
    # state, shear and histories stay indexed by the slot)
    active = np.empty(n_slots, dtype=np.int64)
    wrel = np.zeros((n_slots, 3))  # contact velocities (tangential contacts)
    wrel_n = np.zeros(n_slots)  # their normal parts (every contact)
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
    trial_state = np.zeros(n_slots, dtype=np.int64)
    speculative = np.zeros(n_slots, dtype=np.bool_)
    flips = np.zeros(n_slots, dtype=np.int64)
    wvel = np.zeros((n_w, 3))
    wvel_last = np.zeros((n_w, 3))  # the walls' velocities over the last step
    wdisp_back = np.zeros((n_w, 3))
    accel_scale = math.sqrt(gravity[0] ** 2 + gravity[1] ** 2 + gravity[2] ** 2)
    for i in range(n_s):
        accel_scale = max(accel_scale, math.sqrt(ext_force[i, 0] ** 2 + ext_force[i, 1] ** 2
                                                 + ext_force[i, 2] ** 2) / mass[i])
    wdisp0 = np.zeros((n_w, 3))
    # what any gap may close in one step besides the relative velocity's part
    reach_fixed = 2.0 * dt * dt * accel_scale
    for i in range(n_s):
        reach_fixed = max(reach_fixed, 2.0 * dt * dt * accel_scale
                          + TOUCH_TOLERANCE * radius[i])
    has_loaded = False
    for j in range(n_w):
        has_loaded = has_loaded or w_kind[j] == LOADED
    # the force scale of the bodies' own loads (the loaded walls' join it per step)
    body_force_scale = 0.0
    for i in range(n_s):
        body_force_scale = max(body_force_scale, mass[i] * math.sqrt(
            gravity[0] ** 2 + gravity[1] ** 2 + gravity[2] ** 2))
        body_force_scale = max(body_force_scale, math.sqrt(
            ext_force[i, 0] ** 2 + ext_force[i, 1] ** 2 + ext_force[i, 2] ** 2))
    wdisp1 = np.zeros((n_w, 3))
    tmp2 = np.zeros(3)
    f_used = np.zeros((n_slots, 3))  # tangential force the solve applied
    candidates = np.empty(n_slots, dtype=np.int64)
    n_candidates = 0
    built = np.zeros(2, dtype=np.int64)  # the list is built on the first step
    pos_ref = np.zeros((n_s, 3))
    wdisp_ref = np.zeros((n_w, 3))
    skin = SKIN_SHARE * np.min(radius) if n_s > 0 else 0.0
    # dormant slots (docs/dem.md, "Cost of a step"): a slot found apart, at rest and
    # beyond the step's margin keeps, as its key, its gap plus the travel so far that
    # could close it, and is not looked at while the key stays above that travel now
    # plus the largest margin of a step. Travel and speeds are relative to the first
    # wall: a pair's gap closes by no more than twice the largest move of a body or
    # wall, a wall's gap by no more than the moves along its normal, axis by axis
    dormant = np.full(n_slots, -math.inf)
    # the candidates not dormant, in their order (what the contact loop visits), made
    # anew when a slot falls dormant, one may wake (its key reaches the threshold: the
    # smallest keys of the pairs and of each wall's slots tell) or the list is rebuilt
    looked = np.empty(n_slots, dtype=np.int64)
    n_looked = 0
    looked_valid = False
    looked_build = -1
    min_pair_key = math.inf
    min_wall_key = np.full(n_w, math.inf)
    travel = 0.0  # the sum over this call's steps of the largest move
    travel_build = 0.0  # travel when the Verlet list was built
    travel_axis = np.zeros(3)  # the same per axis, bodies' and walls' largest added
    speed_axis = np.zeros(3)  # the largest speed per axis, bodies' and walls' added
    wall_travel = np.zeros(n_w)  # travel_axis along each wall's normal
    wall_awake = np.zeros(n_w)  # the threshold of each wall's slots
    slack = REACH_SLACK * (np.max(radius) if n_s > 0 else 0.0)
    # a streamed wall's window must hold every step of this call
    if time[0] + n_steps * dt > stream_end(w_kind, w_freq, w_tab_t, w_tab_n) * (1.0 + 1e-12):
        return STREAM_ENDED

    for step in range(n_steps):
        if n_events[0] > events.shape[0] - n_slots:
            return EVENTS_FULL  # a step ends at most one episode per slot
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
        if step == 0 or has_loaded:
            wall_displacements(t0, w_kind, w_normal, w_amp, w_freq, w_phase, w_tab_t, w_tab_v,
                               w_tab_n, w_s, wdisp0)
        else:
            for j in range(n_w):  # the last step's end: the same time, the same motion
                for d in range(3):
                    wdisp0[j, d] = wdisp1[j, d]
        wall_displacements(t1, w_kind, w_normal, w_amp, w_freq, w_phase, w_tab_t, w_tab_v,
                           w_tab_n, w_s, wdisp1)

        # the walls' velocities over the last step (for the landings' booking): kept
        # from it, or on a call's first step taken from the motion (none before the
        # first step: the current ones)
        if step > 0:
            for j in range(n_w):
                for d in range(3):
                    wvel_last[j, d] = wvel[j, d]
        elif time[1] > 0.0:
            wall_displacements(t0 - time[1], w_kind, w_normal, w_amp, w_freq, w_phase,
                               w_tab_t, w_tab_v, w_tab_n, w_s, wdisp_back)
            for j in range(n_w):
                for d in range(3):
                    wvel_last[j, d] = (wdisp0[j, d] - wdisp_back[j, d]) / time[1]
        else:
            for j in range(n_w):
                for d in range(3):
                    wvel_last[j, d] = (wdisp1[j, d] - wdisp0[j, d]) / dt

        # --- contacts: geometry and the explicit parts of their forces ---------------
        vmax2 = 0.0  # the largest speed of a body or wall, squared
        for j in range(n_w):
            for d in range(3):
                wvel[j, d] = (wdisp1[j, d] - wdisp0[j, d]) / dt
            vmax2 = max(vmax2, wvel[j, 0] ** 2 + wvel[j, 1] ** 2 + wvel[j, 2] ** 2)
        # the same relative to the first wall (the frame of the dormant slots)
        f0, f1, f2 = (wvel[0, 0], wvel[0, 1], wvel[0, 2]) if n_w > 0 else (0.0, 0.0, 0.0)
        vrel2 = 0.0
        s0, s1, s2 = 0.0, 0.0, 0.0
        for j in range(n_w):
            vrel2 = max(vrel2, (wvel[j, 0] - f0) ** 2 + (wvel[j, 1] - f1) ** 2
                        + (wvel[j, 2] - f2) ** 2)
            s0 = max(s0, abs(wvel[j, 0] - f0))
            s1 = max(s1, abs(wvel[j, 1] - f1))
            s2 = max(s2, abs(wvel[j, 2] - f2))
        speed_axis[0], speed_axis[1], speed_axis[2] = s0, s1, s2
        s0, s1, s2 = 0.0, 0.0, 0.0
        for i in range(n_s):
            vmax2 = max(vmax2, vel[i, 0] ** 2 + vel[i, 1] ** 2 + vel[i, 2] ** 2)
            vrel2 = max(vrel2, (vel[i, 0] - f0) ** 2 + (vel[i, 1] - f1) ** 2
                        + (vel[i, 2] - f2) ** 2)
            s0 = max(s0, abs(vel[i, 0] - f0))
            s1 = max(s1, abs(vel[i, 1] - f1))
            s2 = max(s2, abs(vel[i, 2] - f2))
        speed_axis[0] += s0
        speed_axis[1] += s1
        speed_axis[2] += s2
        # a dormant slot's gap is at least its key less the travel since; the margin
        # of the speculative test is at most 2 dt |(v_a - v_b).n| + reach_fixed
        awake = 2.0 * travel + 4.0 * dt * math.sqrt(vrel2) + reach_fixed + slack
        for j in range(n_w):
            wall_travel[j] = 0.0
            wall_awake[j] = reach_fixed + slack
            for d in range(3):
                wall_travel[j] += abs(w_normal[j, d]) * travel_axis[d]
                wall_awake[j] += abs(w_normal[j, d]) * 2.0 * dt * speed_axis[d]
            wall_awake[j] += wall_travel[j]
        n_active = 0
        force_scale = body_force_scale
        for j in range(n_w):
            if w_kind[j] == LOADED:
                force_scale = max(force_scale, abs(_table(w_tab_t, w_tab_v, w_tab_n, j,
                                                          t1, 0)))
        # the Verlet list is not looked at while the travel since its build (which
        # bounds every move since, relative to the first wall) keeps it valid: that is
        # _candidates' own test with a larger move
        list_reach = 4.0 * dt * math.sqrt(vmax2) + 2.0 * dt * dt * accel_scale + 1e-9 * skin
        if built[0] == 0 or 2.0 * (travel - travel_build) + list_reach >= skin:
            n_candidates = _candidates(n_candidates, built, candidates, skin, dt,
                                       accel_scale, math.sqrt(vmax2), pos, pos_ref, wdisp0,
                                       wdisp_ref, radius, slot_a, slot_b, slot_wall, w_point,
                                       w_normal, state, delta2)
            if built[1] != looked_build:
                travel_build = travel
        wake = awake >= min_pair_key
        for j in range(n_w):
            wake = wake or wall_awake[j] >= min_wall_key[j]
        if wake or not looked_valid or looked_build != built[1]:
            n_looked = 0
            min_pair_key = math.inf
            for j in range(n_w):
                min_wall_key[j] = math.inf
            for q_c in range(n_candidates):
                c = candidates[q_c]
                b = slot_b[c]
                key = dormant[c]
                if slot_wall[c]:
                    if key > wall_awake[b]:
                        min_wall_key[b] = min(min_wall_key[b], key)
                        continue  # inactive, at rest and apart, beyond this step's reach
                elif key > awake:
                    min_pair_key = min(min_pair_key, key)
                    continue
                looked[n_looked] = c
                n_looked += 1
            looked_valid = True
            looked_build = built[1]
        for q_c in range(n_looked):
            c = looked[q_c]
            q = n_active  # its place in the active list, if it is active
            a, b = slot_a[c], slot_b[c]
            if slot_wall[c]:
                height = 0.0
                for d in range(3):
                    height += (pos[a, d] - w_point[b, d] - wdisp0[b, d]) * w_normal[b, d]
                dl = radius[a] - height
                # apart beyond what this step can close, and nothing to relax: skip
                # (the margin below is no larger than this reach, so such a slot would
                # come out apart there and change nothing)
                if state[c] == INACTIVE and delta2[c] == 0.0:
                    # |v_a - v_wall| bounded by its 1-norm (no root)
                    rel1 = abs(vel[a, 0] - wvel[b, 0]) + abs(vel[a, 1] - wvel[b, 1]) \
                        + abs(vel[a, 2] - wvel[b, 2])
                    reach = 2.0 * dt * rel1 + reach_fixed + REACH_SLACK * radius[a]
                    if -dl > reach:
                        if apart[c] == 0.0 and -dl > IMPACT_GAP_SHARE * radius[a]:
                            _lose(c, t0, apart, episode, dissipated, events, n_events)
                        if apart[c] == 1.0:
                            dormant[c] = -dl + wall_travel[b]
                            looked_valid = False
                        continue
                for d in range(3):
                    nrm[q, d] = w_normal[b, d]
                    vwall[q, d] = wvel[b, d]
                la[q] = radius[a] - 0.5 * dl
                lb[q] = 0.0
            else:
                dist2 = 0.0
                for d in range(3):
                    dist2 += (pos[a, d] - pos[b, d]) ** 2
                # apart beyond what this step can close, and nothing to relax: skip
                if state[c] == INACTIVE and delta2[c] == 0.0:
                    rel1 = abs(vel[a, 0] - vel[b, 0]) + abs(vel[a, 1] - vel[b, 1]) \
                        + abs(vel[a, 2] - vel[b, 2])
                    reach = radius[a] + radius[b] + 2.0 * dt * rel1 + reach_fixed \
                        + REACH_SLACK * radius[a]
                    if dist2 > reach * reach:
                        if apart[c] == 0.0:
                            lost = radius[a] + radius[b] \
                                + IMPACT_GAP_SHARE * min(radius[a], radius[b])
                            if dist2 > lost * lost:
                                _lose(c, t0, apart, episode, dissipated, events, n_events)
                        if apart[c] == 1.0:
                            dormant[c] = math.sqrt(dist2) - radius[a] - radius[b] \
                                + 2.0 * travel
                            looked_valid = False
                        continue
                dist = math.sqrt(dist2)
                dl = radius[a] + radius[b] - dist
                if dist > 0.0:
                    inv_dist = 1.0 / dist
                    for d in range(3):
                        nrm[q, d] = (pos[a, d] - pos[b, d]) * inv_dist
                la[q] = radius[a] - 0.5 * dl
                lb[q] = radius[b] - 0.5 * dl
            dormant[c] = -math.inf  # looked at: not dormant (unless found apart below)
            delta[q] = dl
            rmin = radius[a] if slot_wall[c] else min(radius[a], radius[b])
            if apart[c] == 0.0 and -dl > IMPACT_GAP_SHARE * rmin:
                # the contact is lost: its next touch is an impact (the test on apart
                # first: most slots here are apart already, and the call costs)
                _lose(c, t0, apart, episode, dissipated, events, n_events)
            # a gap this step can close is a speculative contact (docs/dem.md §2)
            closing = 0.0
            for d in range(3):
                rel = vel[a, d] - (vwall[q, d] if slot_wall[c] else vel[b, d])
                closing -= rel * nrm[q, d]
            margin = 2.0 * dt * max(closing, 0.0) + 2.0 * dt * dt * accel_scale \
                + TOUCH_TOLERANCE * radius[a]
            speculative[q] = dl < -TOUCH_TOLERANCE * radius[a]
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
                    dissipated[c] += laws[li, CN2] * dd2 * dd2 / dt
                    scheme += 0.5 * laws[li, KN2] * dd2 * dd2
                if delta2[c] == 0.0 and apart[c] == 1.0:
                    dormant[c] = -dl + (wall_travel[b] if slot_wall[c] else 2.0 * travel)
                    looked_valid = False
                continue
            if dl > MAX_OVERLAP_SHARE * rmin:
                return EXCESSIVE_OVERLAP
            active[n_active] = c
            n_active += 1
            if speculative[q]:
                # no spring, no shear: only the dashpot, on the approach beyond the gap
                # (d+ = d + dt d' > 0); a force < 0 clips it, as for any contact
                b_full[q] = laws[slot_law[c], CN]
                a_expl[q] = laws[slot_law[c], CN] * dl / dt
                # it starts out of the solve; it joins when the solution would close
                # the gap (force c (d + dt d')/dt > 0)
                trial_state[q] = CLIPPED
                for d in range(3):
                    f_tan[q, d] = 0.0
                continue
            if state[c] == INACTIVE:
                state[c] = STICK
            # normal: the series chain eliminated by backward Euler (docs/dem.md §2);
            # a plain KV contact gives a = kn * delta and b = cn exactly (YADE's law)
            # (the law's coefficients for this dt: _chain)
            li = slot_law[c]
            d1 = dl - fprev[c] * chain[li, INV_K_INST] - delta2[c] - dflow[c]
            num = laws[li, KN] * d1 + chain[li, C_INST] * fprev[c] \
                + chain[li, C_KV2] * delta2[c]
            a_expl[q] = num * chain[li, INV_DEN]
            b_full[q] = chain[li, B_CHAIN]
            force_scale = max(force_scale, abs(a_expl[q]))
            trial_state[q] = state[c]
            if not tangential[c]:
                continue  # no shear
            # shear: the stored elastic force turned into the new tangent plane
            sn = shear[c, 0] * nrm[q, 0] + shear[c, 1] * nrm[q, 1] + shear[c, 2] * nrm[q, 2]
            old2 = shear[c, 0] ** 2 + shear[c, 1] ** 2 + shear[c, 2] ** 2
            if old2 > 0.0:
                for d in range(3):
                    shear[c, d] -= sn * nrm[q, d]
                new = math.sqrt(shear[c, 0] ** 2 + shear[c, 1] ** 2 + shear[c, 2] ** 2)
                if new > 0.0:
                    for d in range(3):
                        shear[c, d] *= math.sqrt(old2) / new
            if state[c] == SLIP:
                # slip force from the last normal force, along the shear force
                for d in range(3):
                    f_tan[q, d] = shear[c, d]

        # --- velocity solve, repeated until the contact states agree ------------------
        # warm start: the velocity extrapolated from the last two steps (after the
        # first step, u holds the velocities the last one wrote)
        if step == 0:
            for i in range(n_s):
                for d in range(3):
                    u[3 * i + d] = vel[i, d]
                    u[spin0 + 3 * i + d] = angvel[i, d]
            for j in range(n_w):
                u[3 * n_s + j] = w_sdot[j] if w_kind[j] == LOADED else 0.0
            for k in range(n_moving, n_dof):  # the spins held (see n_moving)
                u[k] *= free[k]
                u_prev[k] = u[k]
        for k in range(n_moving):
            v_now = u[k]
            u[k] = (2.0 * v_now - u_prev[k]) * free[k]
            u_prev[k] = v_now
        tol = SOLVE_RTOL * max(force_scale, 1e-30) * h_v
        since_probe += 1
        passes = 0
        for q in range(n_active):
            flips[q] = 0
        while True:
            passes += 1
            for k in range(n_moving):
                rhs[k] = mass_dof[k] * u_prev[k] + h_v * body_load[k]
                diag[k] = mass_dof[k]
                is_coupled[k] = 0
            for j in range(n_w):
                if w_kind[j] == LOADED:
                    load = _table(w_tab_t, w_tab_v, w_tab_n, j, t1, 0)
                    g_n = (gravity[0] * w_normal[j, 0] + gravity[1] * w_normal[j, 1]
                           + gravity[2] * w_normal[j, 2])
                    rhs[3 * n_s + j] += h_v * (load + w_mass[j] * g_n)
            # per contact: its dashpots for the solve, its explicit force onto the
            # right-hand side, its part of the Jacobi diagonal, and the DOFs it couples
            # the contacts and dashpots of the last factorization, unchanged?
            ic_same = ic_step >= 0 and n_active == ic_n
            n_plain = 0
            n_general = 0
            n_cg = spin0  # the solve's DOFs: the spins join when a dashpot couples one
            for q in range(n_active):
                c = active[q]
                st = trial_state[q]
                if st == CLIPPED:
                    b_eff[q] = 0.0
                    cs_eff[q] = 0.0
                    for d in range(3):
                        f_used[q, d] = 0.0
                    if ic_stamp[c] != ic_epoch or ic_b[c] != 0.0 or ic_cs[c] != 0.0:
                        ic_same = False
                    continue
                a, b = slot_a[c], slot_b[c]
                ia = 3 * a
                ib = 3 * b
                ra = spin0 + 3 * a
                rb = spin0 + 3 * b
                wall = slot_wall[c]
                loaded = wall and w_kind[b] == LOADED
                stick = st == STICK and not speculative[q]
                bc = b_full[q]
                cs = laws[slot_law[c], CS] if stick else 0.0
                b_eff[q] = bc
                cs_eff[q] = cs
                if ic_stamp[c] != ic_epoch or ic_b[c] != bc or ic_cs[c] != cs:
                    ic_same = False
                n0, n1, n2 = nrm[q, 0], nrm[q, 1], nrm[q, 2]
                # explicit force on a, g = gn n + e: the normal spring part, and the
                # shear (elastic or slip) as e; a prescribed wall's velocity adds its
                # known drag through the dashpots to both
                gn = a_expl[q]
                e0, e1, e2 = 0.0, 0.0, 0.0  # (a slot with no tangential law has none)
                if tangential[c]:
                    e0 = shear[c, 0] if stick else f_tan[q, 0]
                    e1 = shear[c, 1] if stick else f_tan[q, 1]
                    e2 = shear[c, 2] if stick else f_tan[q, 2]
                    f_used[q, 0], f_used[q, 1], f_used[q, 2] = e0, e1, e2
                if wall and not loaded:
                    v0, v1, v2 = vwall[q, 0], vwall[q, 1], vwall[q, 2]
                    vn = v0 * n0 + v1 * n1 + v2 * n2
                    gn += bc * vn
                    if cs != 0.0:
                        e0 += cs * (v0 - vn * n0)
                        e1 += cs * (v1 - vn * n1)
                        e2 += cs * (v2 - vn * n2)
                g0 = gn * n0 + e0
                g1 = gn * n1 + e1
                g2 = gn * n2 + e2
                rhs[ia] += h_v * g0
                rhs[ia + 1] += h_v * g1
                rhs[ia + 2] += h_v * g2
                if loaded:
                    rhs[3 * n_s + b] -= h_v * (g0 * n0 + g1 * n1 + g2 * n2)
                elif not wall:
                    rhs[ib] -= h_v * g0
                    rhs[ib + 1] -= h_v * g1
                    rhs[ib + 2] -= h_v * g2
                # the torque: n x g = n x e (a force along n has none)
                if e0 != 0.0 or e1 != 0.0 or e2 != 0.0:
                    q0 = n1 * e2 - n2 * e1
                    q1 = n2 * e0 - n0 * e2
                    q2 = n0 * e1 - n1 * e0
                    rhs[ra] -= h_v * la[q] * q0
                    rhs[ra + 1] -= h_v * la[q] * q1
                    rhs[ra + 2] -= h_v * la[q] * q2
                    if not wall:
                        rhs[rb] -= h_v * lb[q] * q0
                        rhs[rb + 1] -= h_v * lb[q] * q1
                        rhs[rb + 2] -= h_v * lb[q] * q2
                # Jacobi preconditioner: the diagonal of dt C
                if cs == 0.0:
                    for d in range(3):
                        tr = h_v * bc * nrm[q, d] ** 2
                        diag[ia + d] += tr
                        if not wall:
                            diag[ib + d] += tr
                else:
                    for d in range(3):
                        n2d = nrm[q, d] ** 2
                        tr = h_v * (bc * n2d + cs * (1.0 - n2d))
                        rot = h_v * cs * (1.0 - n2d)
                        diag[ia + d] += tr
                        diag[ra + d] += rot * la[q] ** 2
                        if not wall:
                            diag[ib + d] += tr
                            diag[rb + d] += rot * lb[q] ** 2
                if loaded:
                    diag[3 * n_s + b] += h_v * bc
                # the DOFs a dashpot of this solve couples; every other free DOF has
                # its mass alone on the diagonal and is solved at once
                if bc == 0.0 and cs == 0.0:
                    continue
                if cs == 0.0 and not loaded:
                    plain_dof[n_plain, 0] = ia
                    plain_dof[n_plain, 1] = -1 if wall else ib
                    plain_n[n_plain, 0], plain_n[n_plain, 1], plain_n[n_plain, 2] = n0, n1, n2
                    plain_hb[n_plain] = h_v * bc
                    n_plain += 1
                else:
                    general[n_general] = q
                    n_general += 1
                for d in range(3):
                    is_coupled[ia + d] = 1
                if loaded:
                    is_coupled[3 * n_s + b] = 1
                elif not wall:
                    for d in range(3):
                        is_coupled[ib + d] = 1
                if cs > 0.0:  # a tangential dashpot couples the spins too
                    n_cg = n_dof
                    for d in range(3):
                        is_coupled[ra + d] = 1
                        if not wall:
                            is_coupled[rb + d] = 1
            # branch-free (it vectorises): a blocked DOF is held at zero, a coupled
            # one keeps its warm start for the CG (inv_diag marks it: 1/diag below),
            # the others are solved here
            for k in range(n_moving):
                cf = free[k] * is_coupled[k]
                inv_diag[k] = cf
                u[k] = free[k] * (u[k] if cf > 0.0 else rhs[k] * inv_mass[k])
            # the block incomplete Cholesky: used while Jacobi alone would take more
            # than IC_WORTH iterations (tried again every probe_every steps), made
            # anew when the solve's contacts or dashpots change, every IC_REFRESH_STEPS
            # steps, or when the CG needs more than one iteration beyond a fresh one's
            use_ic = False
            reused = False
            if prefer_ic and since_probe < probe_every:
                if ic_same and counters[0] - ic_step < IC_REFRESH_STEPS:
                    use_ic = ic_good
                    reused = True
                else:
                    use_ic = _factor_translations(h_v, n_s, mass, free, is_coupled, active,
                                                  n_active, slot_a, slot_b, slot_wall, nrm,
                                                  b_eff, cs_eff, in_ic, ic_block,
                                                  ic_block_inv, ic_lower, ic_pairs,
                                                  ic_bodies, ic_count)
                    ic_good = use_ic
                    ic_step = counters[0]
                    ic_epoch += 1
                    ic_n = n_active
                    for q in range(n_active):
                        c = active[q]
                        ic_stamp[c] = ic_epoch
                        ic_b[c] = b_eff[q]
                        ic_cs[c] = cs_eff[q]
            # the Jacobi part, 1/diag, where the factorization leaves it a DOF (the
            # factorization's translations keep the mark: _precondition overwrites them)
            for i in range(n_s):
                if not (use_ic and in_ic[i] == 1):
                    for k in range(3 * i, 3 * i + 3):
                        inv_diag[k] /= diag[k]
            for k in range(3 * n_s, n_cg):
                inv_diag[k] /= diag[k]
            iterations = _solve_coupled(u, rhs, h_v, n_s, n_cg, mass_dof, inv_diag, use_ic,
                                        ic_block_inv, ic_lower, ic_pairs, ic_bodies,
                                        ic_count, active, n_active, slot_a, slot_b,
                                        slot_wall, w_kind, nrm, la, lb, b_eff, cs_eff, tol,
                                        cg_r, cg_z, cg_p, cg_ap, n_plain, plain_dof,
                                        plain_n, plain_hb, general, n_general)
            if iterations < 0:
                return SOLVER_FAILED
            if not use_ic:
                if prefer_ic and iterations > 2 * ic_fresh + 1:
                    probe_every = min(2 * probe_every, IC_PROBE_MAX_STEPS)
                else:
                    probe_every = IC_PROBE_STEPS
                prefer_ic = iterations > IC_WORTH
                since_probe = 0
            elif not reused:
                ic_fresh = iterations
            elif iterations > ic_fresh + 1:
                ic_step = -1  # the normals have turned too far: factor anew
            counters[1] += iterations
            # contact states implied by u+: clipped normal force, Coulomb sliding
            changed = False
            _contact_velocities(u, n_s, active, n_active, slot_a, slot_b, slot_wall, w_kind,
                                nrm, la, lb, vwall, tangential, wrel, wrel_n)
            for q in range(n_active):
                c = active[q]
                wn = wrel_n[q]
                fn = a_expl[q] - b_full[q] * wn
                # a dead band around zero keeps the state of a contact whose force is
                # nil either way (touching neighbours): flipping those costs passes and
                # changes nothing beyond CLIP_BAND of the force scale
                band = CLIP_BAND * force_scale
                limit = laws[slot_law[c], MU] * fn  # Coulomb's limit at this normal force
                if fn < (-band if trial_state[q] != CLIPPED else band):
                    new_state = CLIPPED
                elif speculative[q]:
                    new_state = STICK
                elif not tangential[c]:
                    # no shear to trial: it slips (with none) only under a pull
                    if limit < 0.0:
                        new_state = SLIP
                        for d in range(3):
                            f_tan[q, d] = 0.0
                    else:
                        new_state = STICK
                else:
                    ks_dt = laws[slot_law[c], KS] * dt
                    trial2 = 0.0
                    for d in range(3):
                        tmp2[d] = shear[c, d] - ks_dt * (wrel[q, d] - wn * nrm[q, d])
                        trial2 += tmp2[d] ** 2
                    # |trial| > limit, without the root unless it slips
                    if limit < 0.0 or trial2 > limit * limit:
                        new_state = SLIP
                        trial = math.sqrt(trial2)
                        for d in range(3):
                            f_tan[q, d] = tmp2[d] * (limit / trial) if trial > 0.0 else 0.0
                    else:
                        new_state = STICK
                # a contact may change its state twice per step at most: the contact
                # problem is a complementarity problem, and a free active-set
                # iteration can cycle between two states; a change refused here is
                # made on the next step
                if new_state != trial_state[q] and flips[q] < MAX_STATE_CHANGES:
                    changed = True
                    flips[q] += 1
                    trial_state[q] = new_state
            if not changed or passes >= MAX_STATE_PASSES:
                break
        counters[2] += passes

        # --- update: positions, contact histories, energy -----------------------------
        # the bodies' side of the ledger (docs/dem.md, "Energy ledger"): u_prev holds the
        # old velocities; (M + h C) u+ = M u + h F gives dt F.u+ = dKE + |du|^2_M / 2
        # - (1 - dt/h) u+.M du
        p_sum = 0.0
        q_sum = 0.0
        for k in range(n_moving):  # (a held spin has du = 0)
            du = u[k] - u_prev[k]
            p_sum += mass_dof[k] * u[k] * du
            q_sum += mass_dof[k] * du * du
        scheme += 0.5 * q_sum - (1.0 - dt / h_v) * p_sum
        if record_start:
            kinetic0, potential0 = _kinetic_potential(vel, angvel, pos, mass, inertia, gravity,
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
                return NONFINITE
            if move2 > (MAX_MOVE_SHARE * radius[i]) ** 2:
                return STEP_TOO_LARGE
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
        travel += math.sqrt(travel2)
        travel_axis[0] += s0
        travel_axis[1] += s1
        travel_axis[2] += s2
        elastic = 0.0
        # wrel and wrel_n hold the contact velocities of u+ (from the last state check)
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
            kn, cn, ks, cs = laws[li, KN], laws[li, CN], laws[li, KS], laws[li, CS]
            k_inst, kn2, cn2, c_flow = laws[li, K_INST], laws[li, KN2], laws[li, CN2], \
                laws[li, C_FLOW]
            # shear: its power on the bodies, then its history
            # (a slot with no tangential law keeps no shear and takes no tangential work)
            s0 = 0.0
            tan_wall = 0.0
            if tangential[c]:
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
            d1_0 = delta[q] - fprev[c] * inv_k_inst - delta2[c] - dflow[c]
            d2_0 = delta2[c]
            flow0 = dflow[c]
            if cn2 > 0.0 or kn2 > 0.0:
                delta2[c] = (cn2 * inv_dt * delta2[c] + fn) * chain[li, KV2_GAIN]
            if c_flow > 0.0:
                dflow[c] += fn * chain[li, FLOW_STEP]
            d_inst1 = fn * inv_k_inst
            d1_1 = delta[q] + dn - d_inst1 - delta2[c] - dflow[c]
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
            dissip += d_c
            dissipated[c] += d_c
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
