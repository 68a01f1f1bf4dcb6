"""Drive the kernels: validate, step in chunks, check the status and the energy
balance, and raise a clear :class:`SimulationError` instead of writing garbage."""

import math
import time as wallclock

import numpy as np

from peachcal.dem import kernels
from peachcal.errors import SimulationError

__all__ = ["Simulation", "contact_totals"]


def contact_totals(episodes, n_slots):
    """Per slot, its contact episodes' totals.

    Parameters
    ----------
    episodes : ndarray (k, 7)
        Contact episodes, rows of kernels.EV_* columns.
    n_slots : int
        The slots in use.

    Returns
    -------
    peak : ndarray (n_slots,)
        The largest normal force of each slot's episodes [N].
    impacts : ndarray (n_slots,) of int
        The episodes that an impact began.
    """
    slots = episodes[:, kernels.EV_SLOT].astype(np.int64)
    peak, impacts = np.zeros(n_slots), np.zeros(n_slots, dtype=np.int64)
    np.maximum.at(peak, slots, episodes[:, kernels.EV_PEAK])
    np.add.at(impacts, slots, (episodes[:, kernels.EV_IMPACT] > 0).astype(np.int64))
    return peak, impacts

_STATUS = {
    kernels.NONFINITE: "the state became non-finite",
    kernels.EXCESSIVE_OVERLAP: "an overlap exceeded half a radius (a contact far too soft "
                               "for its load, or a sphere through a wall)",
    kernels.SOLVER_FAILED: "the implicit velocity solve did not converge",
    kernels.STEP_TOO_LARGE: "a sphere moved more than a fifth of its radius in one step",
    kernels.STREAM_ENDED: "a streamed wall ran past its window (an internal error)",
    kernels.EVENTS_FULL: "the contact episode record overflowed (an internal error)",
    kernels.SLOTS_FULL: "the contact slot table overflowed (an internal error)",
}

#: energy may grow beyond the work put in less the dissipation by this share of its scale
ENERGY_GROWTH_SHARE = 0.5


class Simulation:
    """A scene being integrated.

    Parameters
    ----------
    scene : dem.scene.Scene
        The spheres, walls and materials (SI).
    dt : float, optional
        The step [s]; the scene's automatic step (Scene.auto_dt) by default. Below the
        stability limit of the explicit springs (Scene.stability_dt), else
        SimulationError.
    """

    def __init__(self, scene, dt=None):
        self.scene = scene
        self.dt = float(dt) if dt is not None else scene.auto_dt()
        if not (self.dt > 0 and math.isfinite(self.dt)):
            raise SimulationError(f"dt must be positive and finite, got {dt!r}")
        limit = scene.stability_dt()
        if self.dt >= limit:
            raise SimulationError(f"dt = {self.dt:.3g} s is above the stability limit "
                                  f"{limit:.3g} s of the explicit contact springs; leave dt "
                                  "automatic or lower it")
        self.packed = scene.pack()
        self.wall_time = 0.0
        #: the contact episodes that ended (kernels.EV_* columns), drained from the kernel
        self.ended = []

    @property
    def time(self):
        return float(self.packed.time[0])

    @property
    def steps(self):
        return int(self.packed.counters[0])

    def step(self, n_steps, dt=None):
        """Advance ``n_steps`` steps of ``dt`` [s] (default: the simulation's); raise
        SimulationError on a failed step (the state is then that of the failed step)."""
        if n_steps <= 0:
            return
        dt = self.dt if dt is None else dt
        start = wallclock.perf_counter()
        n_steps = int(n_steps)
        status = kernels.OK
        while n_steps > 0 and status == kernels.OK:
            k = n_steps
            if self.packed.has_streams:
                # the streamed walls' windows must hold the call's steps: refill ahead
                room = self._room(self.packed.stream_end(), dt)
                if room < min(k, 2):
                    room = self._room(self.packed.fill_streams(self.time), dt)
                k = max(min(k, room), 1)
            before = int(self.packed.counters[0])
            status = kernels.advance(k, dt, *self.packed.kernel_inputs)
            n_steps -= int(self.packed.counters[0]) - before
            if status == kernels.EVENTS_FULL:
                self.drain()
                status = kernels.OK
            elif status == kernels.SLOTS_FULL:
                self.packed.grow()  # the step found more pairs near than the table holds
                status = kernels.OK
        self.wall_time += wallclock.perf_counter() - start
        if status != kernels.OK:
            raise SimulationError(f"step {self.steps + 1} at t = {self.time:.6g} s: "
                                  f"{_STATUS[status]}; dt = {self.dt:.3g} s (lower the step, "
                                  "or check the contact parameters)")
        self._check_energy()

    def drain(self):
        """Move the ended contact episodes from the kernel's buffer to ``ended``."""
        n = int(self.packed.n_events[0])
        if n:
            self.ended.append(self.packed.events[:n].copy())
            self.packed.n_events[0] = 0

    def episodes(self, open_too=False):
        """The ended contact episodes, rows of kernels.EV_* columns; with ``open_too``
        also the ones still going, ended now."""
        self.drain()
        rows = list(self.ended)
        if open_too:
            p = self.packed
            touching = np.flatnonzero(p.apart == 0.0)
            touching = touching[np.argsort(p.slot_key[touching])]  # in the order of keys
            now = np.empty((len(touching), p.events.shape[1]))
            for row, c in zip(now, touching, strict=True):
                kernels.episode_row(c, self.time, p.episode, p.dissipated, row)
            rows.append(now)
        return np.concatenate(rows) if rows else np.zeros((0, self.packed.events.shape[1]))

    def contact_totals(self):
        """Per slot, over the record: (largest normal force [N], impacts), from the
        contact episodes, the one going on included (:func:`contact_totals`)."""
        return contact_totals(self.episodes(open_too=True), self.packed.n_slots)

    def _room(self, end, dt):
        """Whole steps of dt from now that end before ``end`` [s], less one for round-off."""
        return math.floor((end - self.time) / dt) - 1

    def ledger(self):
        """The energy ledger since the start (PackedScene.ledger)."""
        return self.packed.ledger()

    def _check_energy(self):
        """The blow-up guard: energy created beyond the work put in less the physical
        dissipation (the scheme's net creation, docs/dem.md "Energy ledger")."""
        ledger = self.packed.ledger()
        e = self.packed.energy
        scale = max(self.packed.energy_scale, abs(ledger["work_in_J"]),
                    abs(float(e[kernels.E_START])), abs(self.packed.total_energy()))
        created = ledger["created_J"]
        if not created <= ENERGY_GROWTH_SHARE * scale:
            raise SimulationError(
                f"energy grew by {created:.3g} J beyond the work put in less the dissipation "
                f"at t = {self.time:.6g} s (dt = {self.dt:.3g} s): the integration is going "
                "wrong; lower dt")

    def run_until(self, t_end, chunk_steps=2000, progress=None):
        """Advance to exactly ``t_end`` [s]: whole steps, then one shorter step to land
        on it (the scheme is stable for any step, so this costs no accuracy).

        Parameters
        ----------
        t_end : float
            The time to reach [s].
        chunk_steps : int
            Steps per kernel call (the call's contact search and preconditioner schedule
            start anew: the cut changes results at the solver's tolerance only).
        progress : callable, optional
            ``progress(time)`` after each chunk, the time in seconds.
        """
        n = math.floor((t_end - self.time) / self.dt + 1e-9)
        while n > 0:
            k = min(n, chunk_steps)
            self.step(k)
            n -= k
            if progress is not None:
                progress(self.time)
        rest = t_end - self.time
        if rest > 1e-9 * self.dt:
            self.step(1, dt=rest)

    def record(self, times, probe, chunk_steps=2000):
        """Advance through ``times`` [s] (increasing), calling ``probe(packed)`` at each
        with the PackedScene; returns the list of what it returned."""
        out = []
        for t in times:
            self.run_until(t, chunk_steps)
            out.append(probe(self.packed))
        return out
