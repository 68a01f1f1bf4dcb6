"""The walls: their displacement at a time (sine, trace, stream, loaded platen), the end
of the streamed windows, and the step's first phase, where they are at its start and
end. Arrays are indexed by the wall j (layout.py)."""

import math

from numba import njit

from peachcal.dem.kernels.layout import HELPER, INLINED, LOADED, SINE, STREAM, TRACE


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


@njit(**INLINED)
def walls_now(step, t0, t1, dt, dt_last, walls, motion, moved_by_load):
    """The walls' displacements at the step's start and end (wdisp0, wdisp1), their
    velocities over the step (wvel) and over the last step (wvel_last, for the landings'
    booking: kept from it, or on a call's first step taken from the motion; none before
    the first step: the current ones). ``moved_by_load``: a loaded wall moves with the
    solve, so its start is taken anew each step; otherwise it is the last step's end."""
    (_, w_normal, w_kind, w_amp, w_freq, w_phase, w_tab_t, w_tab_v, w_tab_n, _, w_s,
     _) = walls
    wdisp0, wdisp1, wdisp_back, wvel, wvel_last = motion
    n_w = w_kind.shape[0]
    if step == 0 or moved_by_load:
        wall_displacements(t0, w_kind, w_normal, w_amp, w_freq, w_phase, w_tab_t, w_tab_v,
                           w_tab_n, w_s, wdisp0)
    else:
        for j in range(n_w):  # the last step's end: the same time, the same motion
            for d in range(3):
                wdisp0[j, d] = wdisp1[j, d]
    wall_displacements(t1, w_kind, w_normal, w_amp, w_freq, w_phase, w_tab_t, w_tab_v,
                       w_tab_n, w_s, wdisp1)
    if step > 0:
        for j in range(n_w):
            for d in range(3):
                wvel_last[j, d] = wvel[j, d]
    elif dt_last > 0.0:
        wall_displacements(t0 - dt_last, w_kind, w_normal, w_amp, w_freq, w_phase,
                           w_tab_t, w_tab_v, w_tab_n, w_s, wdisp_back)
        for j in range(n_w):
            for d in range(3):
                wvel_last[j, d] = (wdisp0[j, d] - wdisp_back[j, d]) / dt_last
    else:
        for j in range(n_w):
            for d in range(3):
                wvel_last[j, d] = (wdisp1[j, d] - wdisp0[j, d]) / dt
    for j in range(n_w):
        for d in range(3):
            wvel[j, d] = (wdisp1[j, d] - wdisp0[j, d]) / dt
