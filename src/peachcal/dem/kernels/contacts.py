"""The contact search and geometry: which slots a step looks at (the Verlet list with a
skin, and the dormant slots beyond any step's reach), their overlaps and normals, the
speculative contacts (gaps the step can close), the contact episodes of the damage
record, and the explicit parts of each contact's force (through law.py).

Per-slot arrays are indexed by the slot c, the step's per-contact arrays by the place q
in the active list, the walls' by the wall j (layout.py). The list and the dormant
slots change the cost, never the result (docs/dem.md, "Cost of a step").
"""

import math

from numba import njit

from peachcal.dem.kernels.law import (
    is_tangential,
    normal_force,
    relax_apart,
    speculative_force,
    turn_shear,
)
from peachcal.dem.kernels.layout import (
    ACCEL_SCALE,
    BODY_FORCE_SCALE,
    CLIPPED,
    EP_ENERGY,
    EP_IMPACT,
    EP_PEAK,
    EP_SPEED,
    EP_START,
    EV_END,
    EV_ENERGY,
    EV_IMPACT,
    EV_PEAK,
    EV_SLOT,
    EV_SPEED,
    EV_START,
    EXCESSIVE_OVERLAP,
    HELPER,
    IMPACT_GAP_SHARE,
    INACTIVE,
    INLINED,
    LOADED,
    LOOKED_BUILD,
    LOOKED_VALID,
    MAX_OVERLAP_SHARE,
    MIN_PAIR_KEY,
    N_CANDIDATES,
    N_LOOKED,
    OK,
    REACH_FIXED,
    REACH_SLACK,
    SKIN,
    SLACK,
    SLIP,
    SLOTS_FULL,
    STICK,
    TOUCH_TOLERANCE,
    TRAVEL,
    TRAVEL_BUILD,
)
from peachcal.dem.kernels.walls import _table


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


@njit(**HELPER)
def pair_key(a, b, n_s):
    """The key of the pair of spheres a < b: its place among all pairs taken sphere by
    sphere (0 .. n(n-1)/2 - 1), which orders the contacts of every loop."""
    return a * n_s - a * (a + 1) // 2 + (b - a - 1)


@njit(**HELPER)
def wall_key(a, j, n_s, n_w):
    """The key of sphere a and wall j: after every pair's."""
    return n_s * (n_s - 1) // 2 + a * n_w + j


@njit(**HELPER)
def _hash(key, size):
    return (key * 2654435761) % size


@njit(**HELPER)
def slot_of_key(key, slot_key, table):
    """The slot holding ``key``, or -1 (the table: open addressing, linear probing)."""
    size = table.shape[0]
    h = _hash(key, size)
    while table[h] >= 0:
        if slot_key[table[h]] == key:
            return table[h]
        h = (h + 1) % size
    return -1


@njit(**HELPER)
def new_slot(key, a, b, wall, slots, laws_in, search):
    """A slot for ``key`` (sphere a and sphere or wall b), apart and without history (the
    capacity's entries are kept so: dem.scene.PackedScene); returns it, or -1 when the
    table is full. Its law row and tangential flag are set in the search's arrays."""
    slot_a, slot_b, slot_wall, shear = slots[0], slots[1], slots[2], slots[4]
    slot_key, used, table = slots[8], slots[9], slots[10]
    mat_s, mat_w, law_index, laws = laws_in
    c = used[0]
    if c >= slot_a.shape[0]:
        return -1
    used[0] = c + 1
    slot_a[c], slot_b[c], slot_wall[c], slot_key[c] = a, b, wall, key
    size = table.shape[0]
    h = _hash(key, size)
    while table[h] >= 0:
        h = (h + 1) % size
    table[h] = c
    search.slot_law[c] = law_index[mat_s[a], mat_w[b] if wall else mat_s[b]]
    search.tangential[c] = is_tangential(laws, search.slot_law[c], shear, c)
    return c


@njit(**HELPER)
def _sift(keys, start, end):
    root = start
    while 2 * root + 1 <= end:
        child = 2 * root + 1
        if child + 1 <= end and keys[child] < keys[child + 1]:
            child += 1
        if keys[root] < keys[child]:
            keys[root], keys[child] = keys[child], keys[root]
            root = child
        else:
            return


@njit(**HELPER)
def sort_keys(keys, n):
    """keys[:n] sorted in place (heapsort: no allocation)."""
    for start in range((n - 2) // 2, -1, -1):
        _sift(keys, start, n - 1)
    for end in range(n - 1, 0, -1):
        keys[0], keys[end] = keys[end], keys[0]
        _sift(keys, 0, end - 1)


@njit(**HELPER)
def sort_order(slots):
    """The slots' order by key (slots.order[:used]), made anew after slots were added:
    the sums over all slots run in it, as they did over the slots of every pair."""
    slot_key, used, order = slots[8], slots[9], slots[11]
    n = used[0]
    # keys and slots packed in one sortable number: key * capacity + slot
    cap = slot_key.shape[0]
    for c in range(n):
        order[c] = slot_key[c] * cap + c
    sort_keys(order, n)
    for q in range(n):
        order[q] = order[q] % cap


@njit(**HELPER)
def pairs_within(pos, radius, gap_max, cell_start, cell_body, body_cell, found, n_found):
    """The keys of the sphere pairs whose gap is at most ``gap_max`` [m], appended to
    found[n_found:] by a cell list (cells at least as wide as the widest pair's reach,
    so that such a pair lies in neighbouring cells); returns the new count, or -1 when
    ``found`` is full."""
    n_s = pos.shape[0]
    if n_s < 2:
        return n_found
    r_max = 0.0
    lo0, lo1, lo2 = math.inf, math.inf, math.inf
    hi0, hi1, hi2 = -math.inf, -math.inf, -math.inf
    for i in range(n_s):
        r_max = max(r_max, radius[i])
        lo0, lo1, lo2 = min(lo0, pos[i, 0]), min(lo1, pos[i, 1]), min(lo2, pos[i, 2])
        hi0, hi1, hi2 = max(hi0, pos[i, 0]), max(hi1, pos[i, 1]), max(hi2, pos[i, 2])
    width = 2.0 * r_max + gap_max
    cells_max = cell_start.shape[0] - 1
    while True:
        nx = int((hi0 - lo0) / width) + 1
        ny = int((hi1 - lo1) / width) + 1
        nz = int((hi2 - lo2) / width) + 1
        if nx * ny * nz <= cells_max:
            break
        width *= 1.5  # fewer, wider cells: still every close pair in neighbouring ones
    n_cells = nx * ny * nz
    for k in range(n_cells + 1):
        cell_start[k] = 0
    for i in range(n_s):
        ix = min(int((pos[i, 0] - lo0) / width), nx - 1)
        iy = min(int((pos[i, 1] - lo1) / width), ny - 1)
        iz = min(int((pos[i, 2] - lo2) / width), nz - 1)
        body_cell[i] = (ix * ny + iy) * nz + iz
        cell_start[body_cell[i] + 1] += 1
    for k in range(n_cells):
        cell_start[k + 1] += cell_start[k]
    for i in range(n_s):  # counting sort: the bodies of cell k in cell_start[k:k+2]
        k = body_cell[i]
        cell_body[cell_start[k]] = i
        cell_start[k] += 1
    for k in range(n_cells, 0, -1):
        cell_start[k] = cell_start[k - 1]
    cell_start[0] = 0
    for a in range(n_s):
        k = body_cell[a]
        iz = k % nz
        iy = (k // nz) % ny
        ix = k // (nz * ny)
        for jx in range(max(ix - 1, 0), min(ix + 2, nx)):
            for jy in range(max(iy - 1, 0), min(iy + 2, ny)):
                for jz in range(max(iz - 1, 0), min(iz + 2, nz)):
                    m = (jx * ny + jy) * nz + jz
                    for p in range(cell_start[m], cell_start[m + 1]):
                        b = cell_body[p]
                        if b <= a:
                            continue
                        dist2 = 0.0
                        for d in range(3):
                            dist2 += (pos[a, d] - pos[b, d]) ** 2
                        if math.sqrt(dist2) - radius[a] - radius[b] > gap_max:
                            continue
                        if n_found >= found.shape[0]:
                            return -1
                        found[n_found] = pair_key(a, b, n_s)
                        n_found += 1
    return n_found


@njit(**HELPER)
def candidate_list(dt, accel_scale, vmax, bodies, walls, laws_in, slots, damage, ws):
    """The slots the contact loop visits, in the order of their keys (pairs, then each
    sphere's walls); returns their number, or -1 when the slot table is full (the caller
    grows it and calls again).

    A slot is left out when its gap exceeds ``skin`` at the build and it has nothing to
    relax (inactive, second element at rest); a pair of spheres gets a slot when it is
    first in the list (pairs_within finds them, a cell list: the cost is linear in the
    spheres). The list stays while the largest move of a body or wall since the build,
    twice, plus the reach of one step stays below the skin: every gap left out then
    stays beyond the reach, where the contact loop skips it, so the list changes the
    cost and never the result. Rebuilt otherwise, or when built[0] is 0; built[1] counts
    the builds. ``vmax``: the largest speed of a body or wall [m/s]."""
    pos, radius = bodies[0], bodies[3]
    w_point, w_normal = walls[0], walls[1]
    slot_a, state, delta2, slot_key, used = slots[0], slots[3], slots[5], slots[8], \
        slots[9]
    apart = damage[1]
    search, count, level = ws.search, ws.count, ws.level
    built, candidates, pos_ref, wdisp_ref = search.built, search.candidates, search.pos_ref, \
        search.wdisp_ref
    wdisp = ws.motion.wdisp0
    skin = level[SKIN]
    n_s, n_w = pos.shape[0], wdisp.shape[0]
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
            return count[N_CANDIDATES]
    # a step reaches beyond the skin: every slot within its reach is looked at (those
    # beyond it the contact loop skips, as apart beyond what the step can close)
    everything = reach >= skin
    found = search.found
    n_found = pairs_within(pos, radius, max(skin, reach), search.cell_start,
                           search.cell_body, search.body_cell, found, 0)
    if n_found < 0:
        return -1
    n_wall_slots = n_s * n_w  # the first slots: sphere a's wall j at a n_w + j
    for c in range(n_wall_slots, used[0]):  # the pairs with something to relax
        if state[c] != INACTIVE or delta2[c] != 0.0 or (everything and apart[c] == 0.0):
            if n_found >= found.shape[0]:
                return -1
            found[n_found] = slot_key[c]
            n_found += 1
    sort_keys(found, n_found)
    n = 0
    added = False
    last_key = -1
    a = 0  # the first sphere of the pair of key (the keys come in order)
    for q in range(n_found):
        key = found[q]
        if key == last_key:
            continue
        last_key = key
        c = slot_of_key(key, slot_key, slots[10])
        if c < 0:
            while pair_key(a, n_s - 1, n_s) < key:
                a += 1
            b = key - pair_key(a, a + 1, n_s) + a + 1
            c = new_slot(key, a, b, 0, slots, laws_in, search)
            if c < 0:
                return -1
            added = True
        candidates[n] = c
        n += 1
    if added:
        sort_order(slots)
    for c in range(n_wall_slots):
        a, b = slot_a[c], c - slot_a[c] * n_w
        if not everything and state[c] == INACTIVE and delta2[c] == 0.0:
            height = 0.0
            for d in range(3):
                height += (pos[a, d] - w_point[b, d] - wdisp[b, d]) * w_normal[b, d]
            if height - radius[a] > skin:
                continue
        candidates[n] = c
        n += 1
    for i in range(n_s):
        for d in range(3):
            pos_ref[i, d] = pos[i, d]
    for j in range(n_w):
        for d in range(3):
            wdisp_ref[j, d] = wdisp[j, d]
    built[0] = 0 if everything else 1
    built[1] += 1
    return n


@njit(**INLINED)
def reach(t1, dt, bodies, walls, ws):
    """What a step can close: the largest speed of a body or wall (squared), and the
    thresholds at which a dormant slot wakes (returned for the pairs; per wall in
    wall_awake), from the speeds and the travel relative to the first wall (the frame
    of the dormant slots); also the force scale of the step (the bodies' loads and the
    loaded walls'). Returns (vmax2, awake, force_scale)."""
    pos, vel = bodies[0], bodies[1]
    w_normal, w_kind, w_tab_t, w_tab_v, w_tab_n = walls[1], walls[2], walls[6], walls[7], \
        walls[8]
    search, wvel, level = ws.search, ws.motion.wvel, ws.level
    speed_axis, travel_axis = search.speed_axis, search.travel_axis
    wall_travel, wall_awake = search.wall_travel, search.wall_awake
    n_s, n_w = pos.shape[0], w_kind.shape[0]
    vmax2 = 0.0  # the largest speed of a body or wall, squared
    for j in range(n_w):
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
    reach_fixed, slack = level[REACH_FIXED], level[SLACK]
    awake = 2.0 * level[TRAVEL] + 4.0 * dt * math.sqrt(vrel2) + reach_fixed + slack
    for j in range(n_w):
        wall_travel[j] = 0.0
        wall_awake[j] = reach_fixed + slack
        for d in range(3):
            wall_travel[j] += abs(w_normal[j, d]) * travel_axis[d]
            wall_awake[j] += abs(w_normal[j, d]) * 2.0 * dt * speed_axis[d]
        wall_awake[j] += wall_travel[j]
    force_scale = level[BODY_FORCE_SCALE]
    for j in range(n_w):
        if w_kind[j] == LOADED:
            force_scale = max(force_scale, abs(_table(w_tab_t, w_tab_v, w_tab_n, j, t1, 0)))
    return vmax2, awake, force_scale


@njit(**INLINED)
def refresh_lists(dt, vmax2, awake, bodies, walls, laws_in, slots, damage, ws):
    """The Verlet list rebuilt when the travel since its build could have closed a gap
    of the skin (candidate_list), and the list the contact loop visits (the candidates
    not dormant) made anew when a slot fell dormant, one may wake (its key reaches the
    threshold: the smallest keys of the pairs and of each wall's slots tell) or the
    Verlet list was rebuilt. Returns SLOTS_FULL when the slot table cannot hold the
    list's pairs (nothing of the step is done yet), else OK."""
    slot_b, slot_wall = slots[1], slots[2]
    search, count, level = ws.search, ws.count, ws.level
    built, candidates, dormant, looked = search.built, search.candidates, search.dormant, \
        search.looked
    min_wall_key, wall_awake = search.min_wall_key, search.wall_awake
    n_w = walls[0].shape[0]
    skin = level[SKIN]
    accel_scale = level[ACCEL_SCALE]
    travel = level[TRAVEL]
    # the Verlet list is not looked at while the travel since its build (which
    # bounds every move since, relative to the first wall) keeps it valid: that is
    # candidate_list's own test with a larger move
    list_reach = 4.0 * dt * math.sqrt(vmax2) + 2.0 * dt * dt * accel_scale + 1e-9 * skin
    if built[0] == 0 or 2.0 * (travel - level[TRAVEL_BUILD]) + list_reach >= skin:
        n = candidate_list(dt, accel_scale, math.sqrt(vmax2), bodies, walls, laws_in, slots,
                           damage, ws)
        if n < 0:
            return SLOTS_FULL
        count[N_CANDIDATES] = n
        if built[1] != count[LOOKED_BUILD]:
            level[TRAVEL_BUILD] = travel
    wake = awake >= level[MIN_PAIR_KEY]
    for j in range(n_w):
        wake = wake or wall_awake[j] >= min_wall_key[j]
    if not (wake or count[LOOKED_VALID] == 0 or count[LOOKED_BUILD] != built[1]):
        return OK
    n_looked = 0
    min_pair_key = math.inf
    for j in range(n_w):
        min_wall_key[j] = math.inf
    for q_c in range(count[N_CANDIDATES]):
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
    level[MIN_PAIR_KEY] = min_pair_key
    count[N_LOOKED] = n_looked
    count[LOOKED_VALID] = 1
    count[LOOKED_BUILD] = built[1]
    return OK


@njit(**INLINED)
def contact_geometry(t0, dt, bodies, walls, laws_in, slots, damage, ws, force_scale, dissip,
                     scheme):
    """Each looked-at slot's geometry at the step's start: apart beyond what the step can
    close (skipped; dormant when at rest), apart within the step's margin (its second
    element relaxes; no force), or a contact of the step, put in the active list with
    its normal, lever arms, overlap, wall velocity and the explicit parts of its force
    (law.py); a lost contact ends its episode. Returns (status, n_active, force_scale,
    dissip, scheme): the force scale with the contacts' explicit forces, and the
    ledger's running sums with the relaxing second elements."""
    pos, vel, radius = bodies[0], bodies[1], bodies[3]
    w_point, w_normal = walls[0], walls[1]
    laws = laws_in[3]
    slot_a, slot_b, slot_wall, state, shear, delta2, dflow, fprev = slots[:8]
    dissipated, apart, episode, events, n_events = damage
    con, search, level, chain = ws.contacts, ws.search, ws.level, ws.chain
    nrm, vwall, la, lb, delta = con.nrm, con.vwall, con.la, con.lb, con.delta
    a_expl, b_full, f_tan, trial_state, speculative, active = con.a_expl, con.b_full, \
        con.f_tan, con.trial, con.speculative, con.active
    slot_law, tangential, dormant, looked = search.slot_law, search.tangential, \
        search.dormant, search.looked
    wall_travel = search.wall_travel
    wdisp0, wvel = ws.motion.wdisp0, ws.motion.wvel
    travel, reach_fixed = level[TRAVEL], level[REACH_FIXED]
    accel_scale = level[ACCEL_SCALE]
    n_active = 0
    for q_c in range(ws.count[N_LOOKED]):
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
                reach_c = 2.0 * dt * rel1 + reach_fixed + REACH_SLACK * radius[a]
                if -dl > reach_c:
                    if apart[c] == 0.0 and -dl > IMPACT_GAP_SHARE * radius[a]:
                        _lose(c, t0, apart, episode, dissipated, events, n_events)
                    if apart[c] == 1.0:
                        dormant[c] = -dl + wall_travel[b]
                        ws.count[LOOKED_VALID] = 0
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
                reach_c = radius[a] + radius[b] + 2.0 * dt * rel1 + reach_fixed \
                    + REACH_SLACK * radius[a]
                if dist2 > reach_c * reach_c:
                    if apart[c] == 0.0:
                        lost = radius[a] + radius[b] \
                            + IMPACT_GAP_SHARE * min(radius[a], radius[b])
                        if dist2 > lost * lost:
                            _lose(c, t0, apart, episode, dissipated, events, n_events)
                    if apart[c] == 1.0:
                        dormant[c] = math.sqrt(dist2) - radius[a] - radius[b] \
                            + 2.0 * travel
                        ws.count[LOOKED_VALID] = 0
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
        li = slot_law[c]
        if dl < -margin:
            # apart: no force, no shear history; the second KV element recovers,
            # the flow (a permanent dent) stays
            if state[c] != INACTIVE:
                state[c] = INACTIVE
                fprev[c] = 0.0
                for d in range(3):
                    shear[c, d] = 0.0
            lost_j, stored_j = relax_apart(laws, li, c, delta2, dt)
            if lost_j != 0.0 or stored_j != 0.0:
                dissip += lost_j
                dissipated[c] += lost_j
                scheme += stored_j
            if delta2[c] == 0.0 and apart[c] == 1.0:
                dormant[c] = -dl + (wall_travel[b] if slot_wall[c] else 2.0 * travel)
                ws.count[LOOKED_VALID] = 0
            continue
        if dl > MAX_OVERLAP_SHARE * rmin:
            return EXCESSIVE_OVERLAP, n_active, force_scale, dissip, scheme
        active[n_active] = c
        n_active += 1
        if speculative[q]:
            # it starts out of the solve; it joins when the solution would close
            # the gap (force c (d + dt d')/dt > 0); a force < 0 clips it
            a_expl[q], b_full[q] = speculative_force(laws, li, dl, dt)
            trial_state[q] = CLIPPED
            for d in range(3):
                f_tan[q, d] = 0.0
            continue
        if state[c] == INACTIVE:
            state[c] = STICK
        a_expl[q], b_full[q] = normal_force(laws, chain, li, c, dl, fprev, delta2, dflow)
        force_scale = max(force_scale, abs(a_expl[q]))
        trial_state[q] = state[c]
        if not tangential[c]:
            continue  # no shear
        turn_shear(c, q, shear, nrm)
        if state[c] == SLIP:
            # slip force from the last normal force, along the shear force
            for d in range(3):
                f_tan[q, d] = shear[c, d]
    return OK, n_active, force_scale, dissip, scheme


@njit(**HELPER)
def index_slots(slots):
    """The hash table and the key order of the slots in use, made anew."""
    slot_key, used, table = slots[8], slots[9], slots[10]
    size = table.shape[0]
    for h in range(size):
        table[h] = -1
    for c in range(used[0]):
        h = _hash(slot_key[c], size)
        while table[h] >= 0:
            h = (h + 1) % size
        table[h] = c
    sort_order(slots)
