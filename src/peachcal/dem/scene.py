"""A DEM scene as plain records, and its packing into the kernels' flat arrays.

Spheres carry radius, density-derived mass and inertia 2/5 m r^2, and optional
blocked degrees of freedom; walls are infinite planes (YADE's ``utils.wall``)
that are fixed, move with a prescribed sine or displacement trace, or are
loaded: a platen of given mass pushed along its normal by a load history.
"""

import math
from dataclasses import dataclass, field
from types import MappingProxyType

import numpy as np

from peachcal.dem import kernels
from peachcal.dem.contact import (
    LAW_FIELDS,
    Material,
    auto_dt,
    combine,
    stability_dt,
)
from peachcal.errors import InputError

__all__ = ["PackedScene", "Scene", "Wall"]

_KINDS = {"fixed": kernels.FIXED, "sine": kernels.SINE, "trace": kernels.TRACE,
          "loaded": kernels.LOADED, "stream": kernels.STREAM}

#: rows of ended contact episodes the kernel holds between two drains (besides one per
#: slot, the most a step can end)
EVENT_ROWS = 4096

#: samples of a stream wall's window (refilled by dem.run.Simulation as the run goes)
STREAM_WINDOW = 8193

#: the slots a table holds per sphere beyond its walls' when a scene is packed: the pairs
#: of spheres within the contact search's skin (a packed box has ~3 a sphere); it grows
SLOTS_PER_SPHERE = 8


@dataclass
class Wall:
    """An infinite plane through ``point`` [m] with unit ``normal`` pointing into the
    domain, of material index ``material``.

    kind "sine": displacement amplitude * (sin(2 pi f t + phase) - sin(phase)).
    kind "trace": displacement [m] (k, 3) interpolated at ``times`` [s], repeated with
    the period of its span (make its two ends equal).
    kind "loaded": a platen of ``mass`` [kg] moving along its normal, pushed into
    the domain by ``load`` [N] interpolated at ``times`` [s].
    kind "stream": a displacement [m] too long to hold, sampled at ``frequency`` [Hz]
    and linear between samples; ``feed(start, count)`` gives samples start ..
    start + count - 1 as a (count, 3) array (transport.synthesis.ExcitationStream.
    displacement). Walls with the same feed move together.
    """

    point: tuple
    normal: tuple
    material: int
    kind: str = "fixed"
    amplitude: tuple = (0.0, 0.0, 0.0)
    frequency: float = 0.0
    phase: float = 0.0
    times: np.ndarray | None = None
    values: np.ndarray | None = None
    mass: float = 0.0
    feed: object = None

    def __post_init__(self):
        if self.kind not in _KINDS:
            raise ValueError(f"wall kind {self.kind!r}: expected one of {', '.join(_KINDS)}")
        n = np.asarray(self.normal, dtype=float)
        if not np.isclose(np.linalg.norm(n), 1.0, rtol=1e-9):
            n = n / np.linalg.norm(n)
        self.normal = tuple(n)
        if self.kind == "loaded" and not self.mass > 0:
            raise ValueError("a loaded wall needs a positive mass")
        if self.kind in ("trace", "loaded") and (self.times is None or self.values is None):
            raise ValueError(f"a {self.kind} wall needs times and values")
        if self.kind == "stream" and (self.feed is None or not self.frequency > 0):
            raise ValueError("a stream wall needs a feed and its sample rate (frequency)")

    @property
    def excitation_period(self):
        return 1.0 / self.frequency if self.kind == "sine" and self.frequency > 0 else None


@dataclass
class Scene:
    """Spheres, walls, materials and gravity, in SI."""

    materials: list
    positions: np.ndarray
    radii: np.ndarray
    sphere_material: np.ndarray
    walls: list = field(default_factory=list)
    gravity: tuple = (0.0, 0.0, -9.80665)
    velocities: np.ndarray | None = None
    blocked: np.ndarray | None = None  # (n, 6) bool: vx vy vz wx wy wz held at zero
    loads: np.ndarray | None = None  # (n, 3) constant external force [N]
    #: contact_laws' list and what it was made from (the time step and the packing ask
    #: for it in turn; with a material per fruit it is long)
    _contact_laws: tuple | None = field(default=None, init=False, repr=False, compare=False)

    def __post_init__(self):
        self.positions = np.atleast_2d(np.asarray(self.positions, dtype=float))
        n = len(self.positions)
        self.radii = np.broadcast_to(np.asarray(self.radii, dtype=float), (n,)).copy()
        self.sphere_material = np.broadcast_to(
            np.asarray(self.sphere_material, dtype=np.int64), (n,)).copy()
        self.velocities = (np.zeros((n, 3)) if self.velocities is None
                           else np.asarray(self.velocities, dtype=float).reshape(n, 3))
        self.blocked = (np.zeros((n, 6), bool) if self.blocked is None
                        else np.asarray(self.blocked, bool).reshape(n, 6))
        self.loads = (np.zeros((n, 3)) if self.loads is None
                      else np.asarray(self.loads, dtype=float).reshape(n, 3))
        if np.any(self.radii <= 0):
            raise ValueError("sphere radii must be positive")
        for index in list(self.sphere_material) + [w.material for w in self.walls]:
            if not 0 <= index < len(self.materials):
                raise ValueError(f"material index {index} out of range")
        self.materials = [m if isinstance(m, Material) else Material(**m)
                          for m in self.materials]

    @property
    def masses(self):
        density = np.array([self.materials[m].density for m in self.sphere_material])
        return density * 4.0 / 3.0 * math.pi * self.radii**3

    def law(self, m1, m2):
        return combine(self.materials[m1], self.materials[m2])

    def contact_laws(self):
        """(law, effective mass) of every kind of sphere–sphere and sphere–wall pair. The
        spheres alike in material and radius are one kind: the list holds the same laws
        and masses as one taken pair by pair, and is as short as the kinds are few."""
        made_of = (tuple(self.materials), self.sphere_material.tobytes(), self.radii.tobytes(),
                   tuple(w.material for w in self.walls))
        if self._contact_laws is not None and self._contact_laws[0] == made_of:
            return self._contact_laws[1]
        masses = self.masses
        kinds = {}
        for i, (m, r) in enumerate(zip(self.sphere_material, self.radii, strict=True)):
            kinds.setdefault((int(m), float(r)), []).append(i)
        kinds = list(kinds.values())
        out = []
        for g, members in enumerate(kinds):
            i = members[0]
            mi = self.sphere_material[i]
            for w in self.walls:
                out.append((self.law(mi, w.material), masses[i]))
            partners = ([members[1]] if len(members) > 1 else []) + [k[0] for k in kinds[g + 1:]]
            for j in partners:
                m_eff = masses[i] * masses[j] / (masses[i] + masses[j])
                out.append((self.law(mi, self.sphere_material[j]), m_eff))
        self._contact_laws = (made_of, out)
        return out

    def auto_dt(self):
        """The automatic time step (dem.contact.auto_dt) of this scene [s]."""
        periods = [w.excitation_period for w in self.walls if w.excitation_period]
        dt = auto_dt(self.contact_laws(), periods, gravity=float(np.linalg.norm(self.gravity)),
                     radius=float(np.min(self.radii)))
        # a sampled trace or load history: no coarser than its samples
        for w in self.walls:
            if w.kind in ("trace", "loaded") and len(w.times) > 1:
                dt = min(dt, float(np.min(np.diff(w.times))))
            if w.kind == "stream":
                # a whole number of steps per sample: every sample is a step's end
                period = 1.0 / w.frequency
                dt = period / math.ceil(period / dt * (1 - 1e-12))
        return dt

    def stability_dt(self):
        """The largest stable dt [s] of the explicit springs (dem.contact.stability_dt)."""
        return min([stability_dt(law, m) for law, m in self.contact_laws()] + [math.inf])

    def check_laws(self):
        """Every contact law the integrator can take: series elements (k_inst, kn2/cn2,
        c_flow) act through the main dashpot, so they need cn > 0 (an InputError, a
        ValueError too; params.yaml's check names dem.cn.value before a scene is built)."""
        for law, _ in self.contact_laws():
            if not law.is_plain_kv and law.cn <= 0:
                raise InputError("series contact elements (k_inst, kn2/cn2, c_flow) need "
                                 f"cn > 0 on the main Kelvin–Voigt element, got {law.cn!r}",
                                 key="cn")

    def pack(self):
        return PackedScene(self)


class PackedScene:
    """The scene and its running state as the kernels' arrays (all SI)."""

    def __init__(self, scene):
        scene.check_laws()
        n, nw = len(scene.radii), len(scene.walls)
        self.pos = scene.positions.copy()
        self.vel = scene.velocities.copy()
        self.angvel = np.zeros((n, 3))
        self.radius = scene.radii.copy()
        self.mass = scene.masses
        self.inertia = 0.4 * self.mass * self.radius**2
        # the DOFs as kernels.advance lays them out: translations, loaded walls, spins
        free = (~scene.blocked).astype(float)
        self.free = np.concatenate([free[:, :3].ravel(), np.zeros(nw), free[:, 3:].ravel()])
        self.ext_force = scene.loads.copy()
        self.gravity = np.asarray(scene.gravity, dtype=float)
        self.w_point = np.array([w.point for w in scene.walls], float).reshape(nw, 3)
        self.w_normal = np.array([w.normal for w in scene.walls], float).reshape(nw, 3)
        self.w_kind = np.array([_KINDS[w.kind] for w in scene.walls], np.int64)
        self.w_amp = np.array([w.amplitude for w in scene.walls], float).reshape(nw, 3)
        self.w_freq = np.array([w.frequency for w in scene.walls], float)
        self.w_phase = np.array([w.phase for w in scene.walls], float)
        length = max([len(w.times) for w in scene.walls if w.times is not None]
                     + [STREAM_WINDOW if w.kind == "stream" else 1 for w in scene.walls] + [1])
        self.w_tab_t = np.zeros((nw, length))
        self.w_tab_v = np.zeros((nw, length, 3))
        self.w_tab_n = np.zeros(nw, np.int64)
        for j, w in enumerate(scene.walls):
            if w.times is not None:
                k = len(w.times)
                self.w_tab_t[j, :k] = w.times
                values = np.asarray(w.values, float)
                self.w_tab_v[j, :k] = values.reshape(k, -1) if values.ndim > 1 else \
                    np.column_stack([values, np.zeros(k), np.zeros(k)])
                self.w_tab_n[j] = k
        self.feeds = [w.feed if w.kind == "stream" else None for w in scene.walls]
        self.fill_streams(0.0)
        self.w_mass = np.array([w.mass for w in scene.walls], float)
        self.w_s = np.zeros(nw)
        self.w_sdot = np.zeros(nw)
        for j, w in enumerate(scene.walls):
            if w.kind == "loaded":
                self.free[3 * n + j] = 1.0

        self.laws, self.law_index = _law_table(scene.materials)
        self.mat_s = scene.sphere_material.copy()
        self.mat_w = np.array([w.material for w in scene.walls], np.int64)

        self.u_prev = np.concatenate([self.vel.ravel(), np.zeros(nw), self.angvel.ravel()])
        self.time = np.zeros(2)  # time [s], last step [s]
        # energies after the last call and the ledger since its start (kernels.E_*)
        self.energy = np.zeros(kernels.N_ENERGY)
        self.counters = np.zeros(3, np.int64)
        self.n_events = np.zeros(1, np.int64)
        #: energy scale [J]: the fruits' weight times the largest radius
        self.energy_scale = float(np.sum(self.mass) * 9.80665 * np.max(self.radius))
        self._tangential_laws = _tangential_laws(self.laws, self.law_index, self.mat_s,
                                                 self.mat_w)
        # the slot table (kernels.layout): the sphere–wall slots now, sphere i's wall j at
        # i nw + j; the pairs of spheres as they come within the contact search's skin
        self._allocate(n * nw + SLOTS_PER_SPHERE * n + 64)
        self._used[0] = n * nw
        self._slot_a[:n * nw] = np.repeat(np.arange(n), nw)
        self._slot_b[:n * nw] = np.tile(np.arange(nw), n)
        self._slot_wall[:n * nw] = 1
        self._key[:n * nw] = n * (n - 1) // 2 + np.arange(n * nw)  # kernels.wall_key
        self._index_slots()

    def _allocate(self, capacity, keep=0):
        """The slot table's arrays for ``capacity`` slots, the first ``keep`` of the old
        ones copied; the rest apart and without history; with the workspace and the
        kernel's inputs made anew for them."""
        def fresh(name, shape, dtype=float):
            array = np.full(shape, self.EMPTY.get(name[1:], 0), dtype)
            if keep:
                array[:keep] = getattr(self, name)[:keep]
            return array

        self._slot_a = fresh("_slot_a", capacity, np.int64)
        self._slot_b = fresh("_slot_b", capacity, np.int64)
        self._slot_wall = fresh("_slot_wall", capacity, np.int64)
        self._state = fresh("_state", capacity, np.int64)
        self._shear = fresh("_shear", (capacity, 3))
        self._delta2 = fresh("_delta2", capacity)
        self._dflow = fresh("_dflow", capacity)
        self._fprev = fresh("_fprev", capacity)
        self._key = fresh("_key", capacity, np.int64)
        # the damage record per slot (kernels.Damage): every slot starts apart (EMPTY)
        self._dissipated = fresh("_dissipated", capacity)
        self._apart = fresh("_apart", capacity)
        self._episode = fresh("_episode", (capacity, 5))
        events = np.zeros((capacity + EVENT_ROWS, 7))
        if keep:
            events[:self.n_events[0]] = self.events[:self.n_events[0]]
        else:
            self._used = np.zeros(1, np.int64)
        self.events = events
        self._table = np.full(2 * 1 << int(capacity).bit_length(), -1, np.int64)
        self._order = np.zeros(capacity, np.int64)
        #: the step's own arrays, allocated once for the table (kernels.layout.Workspace)
        self.workspace = kernels.workspace(len(self.radius), len(self.w_kind), capacity,
                                           len(self.laws), self._tangential_laws)
        self.kernel_inputs = self._kernel_inputs()

    def _index_slots(self):
        """The hash table and the key order of the slots in use."""
        kernels.index_slots(self.kernel_inputs[3])

    def grow(self):
        """Twice the slot table's capacity (kernels.SLOTS_FULL: a step needs more)."""
        self._allocate(2 * len(self._slot_a), keep=int(self._used[0]))
        self._index_slots()

    @property
    def n_slots(self):
        """The slots in use."""
        return int(self._used[0])

    # the slots in use, as views of the table: the kernels write through them
    slot_a = property(lambda self: self._slot_a[:self._used[0]])
    slot_b = property(lambda self: self._slot_b[:self._used[0]])
    slot_wall = property(lambda self: self._slot_wall[:self._used[0]])
    slot_key = property(lambda self: self._key[:self._used[0]])
    state = property(lambda self: self._state[:self._used[0]])
    shear = property(lambda self: self._shear[:self._used[0]])
    delta2 = property(lambda self: self._delta2[:self._used[0]])
    dflow = property(lambda self: self._dflow[:self._used[0]])
    fprev = property(lambda self: self._fprev[:self._used[0]])
    dissipated = property(lambda self: self._dissipated[:self._used[0]])
    apart = property(lambda self: self._apart[:self._used[0]])
    episode = property(lambda self: self._episode[:self._used[0]])

    def _kernel_inputs(self):
        """The kernel's inputs, grouped (kernels.Bodies, Walls, Laws, Slots, Clock,
        Damage, and the workspace): views of this object's arrays, built here only. A
        new kernel input goes into one group here and into kernels.layout's record."""
        return (
            kernels.Bodies(self.pos, self.vel, self.angvel, self.radius, self.mass,
                           self.inertia, self.free, self.ext_force),
            kernels.Walls(self.w_point, self.w_normal, self.w_kind, self.w_amp, self.w_freq,
                          self.w_phase, self.w_tab_t, self.w_tab_v, self.w_tab_n, self.w_mass,
                          self.w_s, self.w_sdot),
            kernels.Laws(self.mat_s, self.mat_w, self.law_index, self.laws),
            kernels.Slots(self._slot_a, self._slot_b, self._slot_wall, self._state,
                          self._shear, self._delta2, self._dflow, self._fprev, self._key,
                          self._used, self._table, self._order),
            kernels.Clock(self.time, self.gravity, self.u_prev, self.energy, self.counters),
            kernels.Damage(self._dissipated, self._apart, self._episode, self.events,
                           self.n_events),
            self.workspace,
        )

    def fill_streams(self, t):
        """Refill the stream walls' windows from the sample at or before time ``t`` [s];
        returns the last time they cover (inf without stream walls)."""
        made = {}
        for j, feed in enumerate(self.feeds):
            if feed is None:
                continue
            start = max(math.floor(t * self.w_freq[j]) - 1, 0)  # a sample early: round-off
            key = (id(feed), start)
            if key not in made:
                made[key] = feed(start, self.w_tab_v.shape[1])
            self.w_tab_v[j] = made[key]
            self.w_tab_t[j, 0] = start / self.w_freq[j]
            self.w_tab_n[j] = self.w_tab_v.shape[1]
        return self.stream_end()

    @property
    def has_streams(self):
        return any(feed is not None for feed in self.feeds)

    def stream_end(self):
        """The last time [s] the stream walls' windows cover (inf without them)."""
        return float(kernels.stream_end(self.w_kind, self.w_freq, self.w_tab_t, self.w_tab_n))

    STATE_FIELDS = ("pos", "vel", "angvel", "w_s", "w_sdot", "slot_key", "state", "shear",
                    "delta2", "dflow", "fprev", "u_prev", "time", "energy", "counters",
                    "dissipated", "apart", "episode")

    def state_arrays(self):
        """Copies of everything that evolves (for checkpoints and restarts)."""
        return {name: getattr(self, name).copy() for name in self.STATE_FIELDS}

    def restore(self, arrays):
        """Set the evolving arrays in place (every one of state_arrays' fields): the slot
        table is made anew for the slots of the state. Ended episodes not yet drained are
        dropped (Simulation keeps the drained)."""
        keys = np.asarray(arrays["slot_key"], np.int64)
        while len(keys) > len(self._slot_a):
            self.grow()
        n, nw = len(self.radius), len(self.w_kind)
        for name in ("_slot_a", "_slot_b", "_slot_wall", "_state", "_shear", "_delta2",
                     "_dflow", "_fprev", "_key", "_dissipated", "_apart", "_episode"):
            getattr(self, name)[...] = self.EMPTY.get(name[1:], 0)
        self._used[0] = len(keys)
        self._key[:len(keys)] = keys
        pairs = n * (n - 1) // 2
        wall = keys >= pairs
        self._slot_wall[:len(keys)] = wall
        self._slot_a[:len(keys)][wall] = (keys[wall] - pairs) // max(nw, 1)
        self._slot_b[:len(keys)][wall] = (keys[wall] - pairs) % max(nw, 1)
        a, b = _pair_of_key(keys[~wall], n)
        self._slot_a[:len(keys)][~wall] = a
        self._slot_b[:len(keys)][~wall] = b
        self._index_slots()
        for name in self.STATE_FIELDS:
            if name != "slot_key":
                getattr(self, name)[...] = np.asarray(arrays[name])
        self.n_events[0] = 0
        if self.has_streams:
            self.fill_streams(self.time[0])  # the windows of the restored time

    def restart_ledger(self):
        """Start the energy ledger afresh: it records its start at the next step."""
        self.energy[...] = 0.0

    def reset_damage(self):
        """Start the damage record afresh now: the contacts' apart flags are kept, and a
        touching contact's episode starts now, not by an impact."""
        self.dissipated[...] = 0.0
        self.episode[...] = 0.0
        self.episode[:, kernels.EP_START] = self.time[0]
        self.n_events[0] = 0

    #: what a slot holds that was never made (a pair that never came near)
    EMPTY = MappingProxyType({"state": 0, "shear": 0.0, "delta2": 0.0, "dflow": 0.0,
                              "fprev": 0.0, "dissipated": 0.0, "apart": 1.0, "episode": 0.0})

    def by_key(self, values, name=None):
        """Per-slot ``values`` (a field's name, or an array over the slots in use) laid
        out by key: every pair of spheres and every sphere and wall, the pairs without a
        slot holding ``EMPTY[name]`` (or zero). O(n^2): for small scenes and checks."""
        if isinstance(values, str):
            name, values = values, getattr(self, values)
        values = np.asarray(values)
        n, nw = len(self.radius), len(self.w_kind)
        out = np.full((n * (n - 1) // 2 + n * nw, *values.shape[1:]),
                      self.EMPTY.get(name, 0), values.dtype)
        out[self.slot_key] = values
        return out

    def key_of(self, a, b, wall=False):
        """The key of the pair of sphere a and sphere (or wall) b (kernels.layout)."""
        n = len(self.radius)
        if wall:
            return int(kernels.wall_key(a, b, n, len(self.w_kind)))
        return int(kernels.pair_key(min(a, b), max(a, b), n))

    def slot_of(self, a, b, wall=False):
        """Index of the contact slot between sphere a and sphere (or wall) b; a pair of
        spheres that has never come near gets an empty one."""
        key = self.key_of(a, b, wall)
        slot = int(kernels.slot_of_key(key, self._key, self._table))
        if slot < 0:
            if self._used[0] == len(self._slot_a):
                self.grow()
            _, _, _, slots, _, _, workspace = self.kernel_inputs
            slot = int(kernels.new_slot(key, min(a, b), max(a, b), 0, slots,
                                        self.kernel_inputs[2], workspace.search))
            kernels.sort_order(slots)
        return slot

    def overlap(self, a, b, wall=False):
        """Current geometric overlap [m] between sphere a and sphere or wall b."""
        if wall:
            disp = np.zeros((len(self.w_kind), 3))
            kernels.wall_displacements(self.time[0], self.w_kind, self.w_normal, self.w_amp,
                                       self.w_freq, self.w_phase, self.w_tab_t, self.w_tab_v,
                                       self.w_tab_n, self.w_s, disp)
            h = (self.pos[a] - self.w_point[b] - disp[b]) @ self.w_normal[b]
            return float(self.radius[a] - h)
        return float(self.radius[a] + self.radius[b] - np.linalg.norm(self.pos[a] - self.pos[b]))

    def total_energy(self):
        """Kinetic + elastic + gravitational energy after the last call [J]."""
        e = self.energy
        return float(e[kernels.E_KINETIC] + e[kernels.E_ELASTIC] + e[kernels.E_POTENTIAL])

    def ledger(self):
        """The energy ledger since its start (docs/dem.md, "Energy ledger") [J]:
        work_in_J (loads, loaded platens, prescribed walls), dissipated_J (the dashpots,
        Coulomb sliding, the no-tension clipping, speculative contacts), scheme_J (the
        integrator's own dissipation), change_J (of kinetic + elastic + potential),
        created_J = change - (work_in - dissipated) (the guard's figure) and balance_rel =
        (work_in - dissipated - scheme - change) / max(|work_in|, scale), which closes to
        round-off."""
        e = self.energy
        if not e[kernels.E_STARTED]:
            return {"work_in_J": 0.0, "dissipated_J": 0.0, "scheme_J": 0.0, "change_J": 0.0,
                    "created_J": 0.0, "balance_rel": 0.0}
        work, dissipated, scheme = (float(e[kernels.E_WORK]), float(e[kernels.E_DISSIPATED]),
                                    float(e[kernels.E_SCHEME]))
        start = float(e[kernels.E_START])
        total = self.total_energy()
        change = total - start
        scale = max(abs(work), self.energy_scale, abs(start), abs(total))
        return {"work_in_J": work, "dissipated_J": dissipated, "scheme_J": scheme,
                "change_J": change, "created_J": change - (work - dissipated),
                "balance_rel": (work - dissipated - scheme - change) / scale}


def _tangential_laws(laws, law_index, mat_s, mat_w):
    """Whether any contact the scene can have, sphere–sphere or sphere–wall, has a
    tangential spring or dashpot."""
    materials, counts = np.unique(mat_s, return_counts=True)
    rows = [law_index[a, b] for a in materials for b in materials
            if a != b or counts[materials == a][0] > 1]
    rows += [law_index[a, w] for a in materials for w in np.unique(mat_w)]
    rows = np.asarray(rows, np.int64)
    return bool(rows.size and np.any((laws[rows, kernels.KS] != 0) | (laws[rows, kernels.CS] != 0)))


def _pair_of_key(keys, n):
    """The spheres (a, b) of pair keys (kernels.layout)."""
    keys = np.asarray(keys, np.int64)
    starts = np.arange(n) * n - np.arange(n) * (np.arange(n) + 1) // 2  # the key of (a, a+1)
    a = np.searchsorted(starts, keys, side="right") - 1
    return a, keys - starts[a] + a + 1


def _law_table(materials):
    """The law table of every pair of materials, row a n + b for materials a and b (n of
    them), columns in LAW_FIELDS order, and the (n, n) index of the rows: each
    coefficient the two materials' in series (contact.series: a zero one is rigid), mu
    the smaller (contact.combine), for all pairs at once."""
    n = len(materials)
    values = np.array([[getattr(m, name) for name in LAW_FIELDS] for m in materials], float)
    a, b = values[:, None, :], values[None, :, :]
    with np.errstate(divide="ignore", invalid="ignore"):
        table = np.where(a == 0, b, np.where(b == 0, a, a * b / (a + b)))
    mu = LAW_FIELDS.index("mu")
    table[:, :, mu] = np.minimum(a[:, :, mu], b[:, :, mu])
    return table.reshape(n * n, len(LAW_FIELDS)), np.arange(n * n, dtype=np.int64).reshape(n, n)
