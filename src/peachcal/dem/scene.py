"""A DEM scene as plain records, and its packing into the kernels' flat arrays.

Spheres carry radius, density-derived mass and inertia 2/5 m r^2, and optional
blocked degrees of freedom; walls are infinite planes (YADE's ``utils.wall``)
that are fixed, move with a prescribed sine or displacement trace, or are
loaded: a platen of given mass pushed along its normal by a load history.
"""

import math
from dataclasses import dataclass, field

import numpy as np

from peachcal.dem import kernels
from peachcal.dem.contact import ContactLaw, Material, auto_dt, combine, stability_dt
from peachcal.errors import InputError

__all__ = ["PackedScene", "Scene", "Wall"]

_KINDS = {"fixed": kernels.FIXED, "sine": kernels.SINE, "trace": kernels.TRACE,
          "loaded": kernels.LOADED, "stream": kernels.STREAM}

#: rows of ended contact episodes the kernel holds between two drains (besides one per
#: slot, the most a step can end)
EVENT_ROWS = 4096

#: samples of a stream wall's window (refilled by dem.run.Simulation as the run goes)
STREAM_WINDOW = 8193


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
        """(law, effective mass) of every sphere–sphere and sphere–wall pair type."""
        masses = self.masses
        out = []
        for i in range(len(self.radii)):
            mi = self.sphere_material[i]
            for w in self.walls:
                out.append((self.law(mi, w.material), masses[i]))
            for j in range(i + 1, len(self.radii)):
                m_eff = masses[i] * masses[j] / (masses[i] + masses[j])
                out.append((self.law(mi, self.sphere_material[j]), m_eff))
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

        n_mat = len(scene.materials)
        laws, index = [], np.zeros((n_mat, n_mat), np.int64)
        for a in range(n_mat):
            for b in range(n_mat):
                index[a, b] = len(laws)
                laws.append(_law_row(combine(scene.materials[a], scene.materials[b])))
        self.laws = np.array(laws, float)
        self.law_index = index
        self.mat_s = scene.sphere_material.copy()
        self.mat_w = np.array([w.material for w in scene.walls], np.int64)

        pairs = [(i, j, 0) for i in range(n) for j in range(i + 1, n)]
        pairs += [(i, j, 1) for i in range(n) for j in range(nw)]
        ns = len(pairs)
        self.slot_a = np.array([p[0] for p in pairs], np.int64)
        self.slot_b = np.array([p[1] for p in pairs], np.int64)
        self.slot_wall = np.array([p[2] for p in pairs], np.int64)
        self.state = np.zeros(ns, np.int64)
        self.shear = np.zeros((ns, 3))
        self.delta2 = np.zeros(ns)
        self.dflow = np.zeros(ns)
        self.fprev = np.zeros(ns)
        self.u_prev = np.concatenate([self.vel.ravel(), np.zeros(nw), self.angvel.ravel()])
        self.time = np.zeros(2)  # time [s], last step [s]
        # energies after the last call and the ledger since its start (kernels.E_*)
        self.energy = np.zeros(kernels.N_ENERGY)
        self.counters = np.zeros(3, np.int64)
        # the damage record per slot (kernels.Damage): every slot starts apart
        self.dissipated = np.zeros(ns)
        self.apart = np.ones(ns)
        self.episode = np.zeros((ns, 5))
        self.events = np.zeros((ns + EVENT_ROWS, 7))
        self.n_events = np.zeros(1, np.int64)
        #: energy scale [J]: the fruits' weight times the largest radius
        self.energy_scale = float(np.sum(self.mass) * 9.80665 * np.max(self.radius))
        #: the step's own arrays, allocated once for the scene (kernels.layout.Workspace)
        self.workspace = kernels.workspace(n, nw, ns, len(self.laws))
        self.kernel_inputs = self._kernel_inputs()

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
            kernels.Slots(self.slot_a, self.slot_b, self.slot_wall, self.state, self.shear,
                          self.delta2, self.dflow, self.fprev),
            kernels.Clock(self.time, self.gravity, self.u_prev, self.energy, self.counters),
            kernels.Damage(self.dissipated, self.apart, self.episode, self.events,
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

    STATE_FIELDS = ("pos", "vel", "angvel", "w_s", "w_sdot", "state", "shear", "delta2",
                    "dflow", "fprev", "u_prev", "time", "energy", "counters", "dissipated",
                    "apart", "episode")
    #: the damage record: a state without it (an older checkpoint) starts it afresh
    DAMAGE_FIELDS = ("dissipated", "apart", "episode")

    def state_arrays(self):
        """Copies of everything that evolves (for checkpoints and restarts)."""
        return {name: getattr(self, name).copy() for name in self.STATE_FIELDS}

    def restore(self, arrays):
        """Set the evolving arrays in place. An ``energy`` of another length (the four
        entries of older checkpoints, or a reset to np.zeros(4)) restarts the energy
        ledger at the next step; a state without the damage record starts it afresh.
        Ended episodes not yet drained are dropped (Simulation keeps the drained).
        ``u_prev`` is only the solve's warm start: one written in an older DOF layout
        (spins interleaved) costs a few CG iterations, not accuracy."""
        for name in self.STATE_FIELDS:
            if name in self.DAMAGE_FIELDS and name not in arrays:
                continue
            value = np.asarray(arrays[name])
            if name == "energy" and value.shape != self.energy.shape:
                value = np.zeros_like(self.energy)
            getattr(self, name)[...] = value
        self.n_events[0] = 0
        if self.has_streams:
            self.fill_streams(self.time[0])  # the windows of the restored time
        if any(name not in arrays for name in self.DAMAGE_FIELDS):
            # touching now is what the forces say
            self.apart[...] = (self.fprev <= 0.0).astype(float)
            self.reset_damage()

    def reset_damage(self):
        """Start the damage record afresh now: the contacts' apart flags are kept, and a
        touching contact's episode starts now, not by an impact."""
        self.dissipated[...] = 0.0
        self.episode[...] = 0.0
        self.episode[:, kernels.EP_START] = self.time[0]
        self.n_events[0] = 0

    def slot_of(self, a, b, wall=False):
        """Index of the contact slot between sphere a and sphere (or wall) b."""
        hits = np.flatnonzero((self.slot_a == min(a, b) if not wall else self.slot_a == a)
                              & (self.slot_b == (max(a, b) if not wall else b))
                              & (self.slot_wall == int(wall)))
        return int(hits[0])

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

    def contact_force(self, a, b, wall=False):
        """Normal force [N] of the contact between a and b after the last step."""
        return float(self.fprev[self.slot_of(a, b, wall)])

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


def _law_row(law: ContactLaw):
    """The law table's row of a contact law, in kernels.LAW_FIELDS order."""
    return [getattr(law, name) for name in kernels.LAW_FIELDS]
