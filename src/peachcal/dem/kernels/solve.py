"""The velocity solve of a step: (M + h C) u+ = M u + h F over the free DOFs, the
dashpots implicit, repeated until the contact states it implies (clipped, stick, slip)
agree with the ones it was solved with (docs/dem.md, §1).

The DOFs that no dashpot of the solve couples have their mass alone on the diagonal and
are solved at once; the coupled rest by conjugate gradients, warm-started from the
velocity extrapolated from the last two steps, preconditioned by Jacobi or, where that
takes more than IC_WORTH iterations, by a block incomplete Cholesky of the translations
(:func:`factor_translations`), kept for the steps whose contacts are the same.

Per-DOF arrays are indexed by the DOF k, the per-contact ones by the place q in the
active list, the factor's lower blocks by the slot c (layout.py).
"""

from numba import njit

from peachcal.dem.kernels.law import contact_state
from peachcal.dem.kernels.layout import (
    CLIP_BAND,
    CLIPPED,
    CS,
    HELPER,
    IC_EPOCH,
    IC_FRESH,
    IC_GOOD,
    IC_N,
    IC_PROBE_MAX_STEPS,
    IC_PROBE_STEPS,
    IC_REFRESH_STEPS,
    IC_STEP,
    IC_WORTH,
    INLINED,
    LOADED,
    MAX_CG_ITERATIONS,
    MAX_STATE_CHANGES,
    MAX_STATE_PASSES,
    N_MOVING,
    OK,
    PREFER_IC,
    PROBE_EVERY,
    SINCE_PROBE,
    SOLVE_RTOL,
    SOLVER_FAILED,
    STICK,
)
from peachcal.dem.kernels.walls import _table


@njit(**HELPER)
def _contact_velocities(u, n_s, active, n_active, slot_a, slot_b, slot_wall, w_kind, nrm, la,
                        lb, vwall, tangential, out, out_n):
    """out_n[q] = the normal component, along nrm[q], of the velocity of body a relative
    to body b at the active contact q (slot active[q]), from the DOF vector u and the
    walls' prescribed velocities vwall[q]; out[q] = the whole relative velocity where
    the slot is tangential (a contact with no tangential spring or dashpot needs only
    the normal part, which the spins do not move). Per-contact arrays are indexed by
    the place in the active list, per-slot ones by the slot (layout.py)."""
    spin0 = u.shape[0] - 3 * n_s  # the DOF layout: layout.py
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
def factor_translations(h, n_s, mass, free, is_coupled, active, n_active, slot_a, slot_b,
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
    the slot (layout.py)."""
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
    factor_translations listed it. inv_diag is 1 on the factorization's translations
    (assemble leaves them so), which makes z = r there, where the factor starts."""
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
    spins only when a tangential dashpot couples one: the DOF layout, layout.py). Returns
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


@njit(**INLINED)
def warm_start(step, bodies, walls, clock, ws):
    """The solve's start: the velocity extrapolated from the last two steps, u = 2 u -
    u_prev (after a call's first step, u holds the velocities the last one wrote; on the
    first, the bodies' and loaded walls' own); u_prev keeps the old velocities (the
    ledger's). The spins a call holds (N_MOVING) keep their value."""
    vel, angvel, free = bodies[1], bodies[2], bodies[6]
    w_kind, w_sdot = walls[2], walls[11]
    u_prev = clock[2]
    u = ws.dofs.u
    n_s, n_w = vel.shape[0], w_kind.shape[0]
    n_dof = u.shape[0]
    spin0 = 3 * n_s + n_w
    n_moving = ws.count[N_MOVING]
    if step == 0:
        for i in range(n_s):
            for d in range(3):
                u[3 * i + d] = vel[i, d]
                u[spin0 + 3 * i + d] = angvel[i, d]
        for j in range(n_w):
            u[3 * n_s + j] = w_sdot[j] if w_kind[j] == LOADED else 0.0
        for k in range(n_moving, n_dof):  # the spins held (see N_MOVING)
            u[k] *= free[k]
            u_prev[k] = u[k]
    for k in range(n_moving):
        v_now = u[k]
        u[k] = (2.0 * v_now - u_prev[k]) * free[k]
        u_prev[k] = v_now


@njit(**INLINED)
def _explicit_load(q, c, stick, bc, cs, wall, loaded, b, ia, ib, ra, rb, n_s, h_v, shear,
                   tangential, con, rhs):
    """Contact q's (slot c) explicit force onto the right-hand side, h g on a and -h g on
    b (or on a loaded wall's DOF, along its normal), and its torques: g = gn n + e, the
    normal spring part gn and the shear (elastic when it sticks, else the slip force) e;
    a prescribed wall's velocity adds its known drag through the dashpots to both. The
    shear the solve applies goes into f_used[q]."""
    nrm, la, lb, a_expl, f_tan, f_used, vwall = con.nrm, con.la, con.lb, con.a_expl, \
        con.f_tan, con.f_used, con.vwall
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


@njit(**INLINED)
def assemble(t1, h_v, n_active, bodies, walls, laws_in, slots, clock, ws):
    """The solve's system for this pass: the right-hand side M u + h F (gravity, loads,
    the loaded walls' loads and weights, each contact's explicit force and a prescribed
    wall's known drag through its dashpots, and their torques), the Jacobi diagonal of
    M + h C, the dashpots of the contacts as their trial states have them (b_eff,
    cs_eff; the plain normal ones packed for the solve, the others listed), and the
    DOFs a dashpot couples. Returns (same, n_plain, n_general, n_cg): whether the
    contacts and dashpots are those of the last factorization, the two lists' lengths,
    and the solve's DOFs (the spins join when a tangential dashpot couples one)."""
    shear, slot_a, slot_b, slot_wall = slots[4], slots[0], slots[1], slots[2]
    w_normal, w_kind, w_tab_t, w_tab_v, w_tab_n, w_mass = walls[1], walls[2], walls[6], \
        walls[7], walls[8], walls[9]
    laws = laws_in[3]
    gravity, u_prev = clock[1], clock[2]
    dofs, con, fac, search = ws.dofs, ws.contacts, ws.factor, ws.search
    rhs, diag, mass_dof, is_coupled, body_load = dofs.rhs, dofs.diag, dofs.mass, \
        dofs.coupled, dofs.load
    active, trial_state, speculative, nrm, la, lb = con.active, con.trial, con.speculative, \
        con.nrm, con.la, con.lb
    b_full, b_eff, cs_eff, f_used = con.b_full, con.b_eff, con.cs_eff, con.f_used
    plain_dof, plain_n, plain_hb, general = con.plain_dof, con.plain_n, con.plain_hb, \
        con.general
    ic_stamp, ic_b, ic_cs = fac.stamp, fac.b, fac.cs
    slot_law, tangential = search.slot_law, search.tangential
    count = ws.count
    n_s, n_w = bodies[0].shape[0], w_kind.shape[0]
    n_dof = rhs.shape[0]
    spin0 = 3 * n_s + n_w
    for k in range(count[N_MOVING]):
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
    ic_epoch = count[IC_EPOCH]
    ic_same = count[IC_STEP] >= 0 and n_active == count[IC_N]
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
        _explicit_load(q, c, stick, bc, cs, wall, loaded, b, ia, ib, ra, rb, n_s, h_v, shear,
                       tangential, con, rhs)
        n0, n1, n2 = nrm[q, 0], nrm[q, 1], nrm[q, 2]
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
    return ic_same, n_plain, n_general, n_cg


@njit(**INLINED)
def precondition_setup(h_v, n_active, n_cg, ic_same, step_count, bodies, slots, ws):
    """The uncoupled DOFs solved at once (a blocked one held at zero), the coupled ones'
    warm start kept; then the preconditioner: the block incomplete Cholesky used while
    Jacobi alone would take more than IC_WORTH iterations (tried again every PROBE_EVERY
    steps), made anew when the solve's contacts or dashpots change, every
    IC_REFRESH_STEPS steps, or when the CG needs more than one iteration beyond a fresh
    one's; the Jacobi part, 1/diag, where the factorization leaves it a DOF. Returns
    (use_ic, reused)."""
    mass, free = bodies[4], bodies[6]
    slot_a, slot_b, slot_wall = slots[0], slots[1], slots[2]
    dofs, con, fac, count = ws.dofs, ws.contacts, ws.factor, ws.count
    u, rhs, diag, inv_diag, inv_mass, is_coupled = dofs.u, dofs.rhs, dofs.diag, \
        dofs.inv_diag, dofs.inv_mass, dofs.coupled
    active, b_eff, cs_eff = con.active, con.b_eff, con.cs_eff
    in_ic = fac.in_ic
    n_s = mass.shape[0]
    # branch-free (it vectorises): a blocked DOF is held at zero, a coupled
    # one keeps its warm start for the CG (inv_diag marks it: 1/diag below),
    # the others are solved here
    for k in range(count[N_MOVING]):
        cf = free[k] * is_coupled[k]
        inv_diag[k] = cf
        u[k] = free[k] * (u[k] if cf > 0.0 else rhs[k] * inv_mass[k])
    use_ic = False
    reused = False
    if count[PREFER_IC] == 1 and count[SINCE_PROBE] < count[PROBE_EVERY]:
        if ic_same and step_count - count[IC_STEP] < IC_REFRESH_STEPS:
            use_ic = count[IC_GOOD] == 1
            reused = True
        else:
            use_ic = factor_translations(h_v, n_s, mass, free, is_coupled, active, n_active,
                                         slot_a, slot_b, slot_wall, con.nrm, b_eff, cs_eff,
                                         in_ic, fac.block, fac.block_inv, fac.lower,
                                         fac.pairs, fac.bodies, fac.count)
            count[IC_GOOD] = 1 if use_ic else 0
            count[IC_STEP] = step_count
            count[IC_EPOCH] += 1
            count[IC_N] = n_active
            ic_epoch = count[IC_EPOCH]
            for q in range(n_active):
                c = active[q]
                fac.stamp[c] = ic_epoch
                fac.b[c] = b_eff[q]
                fac.cs[c] = cs_eff[q]
    # the Jacobi part, 1/diag, where the factorization leaves it a DOF (the
    # factorization's translations keep the mark: _precondition overwrites them)
    for i in range(n_s):
        if not (use_ic and in_ic[i] == 1):
            for k in range(3 * i, 3 * i + 3):
                inv_diag[k] /= diag[k]
    for k in range(3 * n_s, n_cg):
        inv_diag[k] /= diag[k]
    return use_ic, reused


@njit(**INLINED)
def probe_update(iterations, use_ic, reused, count):
    """What the solve's iterations say of the preconditioner: with Jacobi alone, whether
    the factorization is worth it (and, while Jacobi keeps losing, trials at twice the
    interval); with a fresh factorization, its iterations; with a kept one that needs
    more than one beyond those, a new one next time."""
    if not use_ic:
        if count[PREFER_IC] == 1 and iterations > 2 * count[IC_FRESH] + 1:
            count[PROBE_EVERY] = min(2 * count[PROBE_EVERY], IC_PROBE_MAX_STEPS)
        else:
            count[PROBE_EVERY] = IC_PROBE_STEPS
        count[PREFER_IC] = 1 if iterations > IC_WORTH else 0
        count[SINCE_PROBE] = 0
    elif not reused:
        count[IC_FRESH] = iterations
    elif iterations > count[IC_FRESH] + 1:
        count[IC_STEP] = -1  # the normals have turned too far: factor anew


@njit(**INLINED)
def contact_states(dt, n_active, force_scale, laws_in, slots, ws):
    """The contact states implied by u+ (law.contact_state): a contact may change its
    state twice per step at most (the contact problem is a complementarity problem, and
    a free active-set iteration can cycle between two states; a change refused here is
    made on the next step). Returns whether any changed."""
    laws = laws_in[3]
    shear = slots[4]
    con, search = ws.contacts, ws.search
    active, trial_state, flips = con.active, con.trial, con.flips
    slot_law, tangential = search.slot_law, search.tangential
    changed = False
    # a dead band around zero keeps the state of a contact whose force is
    # nil either way (touching neighbours): flipping those costs passes and
    # changes nothing beyond CLIP_BAND of the force scale
    band = CLIP_BAND * force_scale
    for q in range(n_active):
        c = active[q]
        wn = con.wrel_n[q]
        fn = con.a_expl[q] - con.b_full[q] * wn
        new_state = contact_state(laws, slot_law[c], c, q, fn, band, trial_state[q],
                                  con.speculative[q], tangential[c], dt, shear, con.nrm,
                                  con.wrel, wn, con.f_tan, ws.scratch)
        if new_state != trial_state[q] and flips[q] < MAX_STATE_CHANGES:
            changed = True
            flips[q] += 1
            trial_state[q] = new_state
    return changed


@njit(**INLINED)
def solve_velocities(t1, dt, h_v, n_active, force_scale, bodies, walls, laws_in, slots,
                     clock, ws):
    """The velocities u+ of the step (in ws.dofs.u), solved again with the contact
    states they imply until those agree (at most MAX_STATE_PASSES passes); the contact
    velocities of u+ in wrel and wrel_n. Returns the status."""
    counters = clock[4]
    dofs, con, count = ws.dofs, ws.contacts, ws.count
    n_s = bodies[0].shape[0]
    tol = SOLVE_RTOL * max(force_scale, 1e-30) * h_v
    count[SINCE_PROBE] += 1
    passes = 0
    for q in range(n_active):
        con.flips[q] = 0
    while True:
        passes += 1
        ic_same, n_plain, n_general, n_cg = assemble(t1, h_v, n_active, bodies, walls,
                                                     laws_in, slots, clock, ws)
        use_ic, reused = precondition_setup(h_v, n_active, n_cg, ic_same, counters[0],
                                            bodies, slots, ws)
        fac = ws.factor
        iterations = _solve_coupled(dofs.u, dofs.rhs, h_v, n_s, n_cg, dofs.mass,
                                    dofs.inv_diag, use_ic, fac.block_inv, fac.lower,
                                    fac.pairs, fac.bodies, fac.count, con.active, n_active,
                                    slots[0], slots[1], slots[2], walls[2], con.nrm, con.la,
                                    con.lb, con.b_eff, con.cs_eff, tol, dofs.r, dofs.z,
                                    dofs.p, dofs.ap, n_plain, con.plain_dof, con.plain_n,
                                    con.plain_hb, con.general, n_general)
        if iterations < 0:
            return SOLVER_FAILED
        probe_update(iterations, use_ic, reused, count)
        counters[1] += iterations
        _contact_velocities(dofs.u, n_s, con.active, n_active, slots[0], slots[1], slots[2],
                            walls[2], con.nrm, con.la, con.lb, con.vwall, ws.search.tangential,
                            con.wrel, con.wrel_n)
        changed = contact_states(dt, n_active, force_scale, laws_in, slots, ws)
        if not changed or passes >= MAX_STATE_PASSES:
            break
    counters[2] += passes
    return OK
