"""``simulate-box``: the paper's box of peaches on a vibrating table, for hours.

A scene file (data/scenes/pinto2018.yaml) says the box, the layout, the fruit
diameters, the excitation and the run, with every value the paper does not give
marked as an assumption; params.yaml gives the calibrated contact inputs (``dem``)
and the fruit density. The run settles the fruits under gravity, then vibrates the
box and takes snapshots of the deformation at three contact points per column:
PCT1 (lower fruit on the box bottom), PCT2 (upper side of the lower fruit) and
PCT3 (lower side of the upper fruit). It checkpoints, resumes, and writes a run
folder (DESIGN.md §3): deformations.csv, summary.json, checkpoint.npz, figures.
"""

import json
import math
import os
import time as wallclock
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from peachcal import __version__
from peachcal.dem.builders import box_walls
from peachcal.dem.contact import Material
from peachcal.dem.run import Simulation
from peachcal.dem.scene import Scene
from peachcal.errors import InputError

__all__ = ["BoxConfig", "build_box", "load_scene", "run_box"]

G = 9.80665
PCTS = ("PCT1", "PCT2", "PCT3")
#: clearance around each fruit in its cell, as a share of the largest diameter
CLEARANCE = 5e-3


@dataclass
class BoxConfig:
    """A box scene in SI, read from a scene file."""

    columns: int = 3
    rows: int = 4
    layers: int = 2
    wall_kn: float = 9840.0
    wall_cn: float = 0.0
    wall_mu: float = 0.837
    wall_density: float = 514.18
    diameter_mean: float = 0.05911
    diameter_cv: float = 0.03
    diameters: str = "fixed"
    material: str = "single"
    excitation: str = "sine"
    frequency: float = 12.0
    amplitude: float = 0.001
    trace_csv: str | None = None
    settle: float = 300.0
    snapshots: list = field(default_factory=lambda: [3600.0, 5400.0, 7200.0])
    checkpoint_every: float = 600.0
    name: str = "box"
    assumptions: dict = field(default_factory=dict)
    source: str = ""

    @property
    def duration(self):
        return max(self.snapshots)


def _get(doc, path, key, kind, default=None, *, required=False):
    node = doc
    parts = key.split(".")
    for part in parts:
        if not isinstance(node, dict) or part not in node:
            if required:
                raise InputError("missing", file=path, key=key)
            return default
        node = node[part]
    if node is None:
        return default
    if kind is float:
        if isinstance(node, bool) or not isinstance(node, int | float) or not math.isfinite(node):
            raise InputError(f"expected a number, got {node!r}", file=path, key=key)
        return float(node)
    if kind is int:
        if isinstance(node, bool) or not isinstance(node, int) or node < 1:
            raise InputError(f"expected a positive integer, got {node!r}", file=path, key=key)
        return node
    if kind is str and not isinstance(node, str):
        raise InputError(f"expected text, got {node!r}", file=path, key=key)
    return node


def _choice(value, allowed, path, key):
    if value not in allowed:
        raise InputError(f"{value!r}: expected one of {', '.join(allowed)}", file=path, key=key)
    return value


def load_scene(path):
    """Read and check a scene file; InputError names the key."""
    from peachcal.export import read_yaml

    path = Path(path)
    doc = read_yaml(path, "scene")
    if not isinstance(doc, dict):
        raise InputError("expected a YAML mapping", file=path)
    known = {"scene", "source", "box", "fruit", "excitation", "run", "assumptions"}
    for key in doc:
        if key not in known:
            raise InputError(f"unknown section: expected {', '.join(sorted(known))}",
                             file=path, key=str(key))
    c = BoxConfig(name=str(doc.get("scene", path.stem)), source=str(doc.get("source", "")))
    c.columns = _get(doc, path, "box.layout.columns", int, c.columns)
    c.rows = _get(doc, path, "box.layout.rows", int, c.rows)
    c.layers = _get(doc, path, "box.layout.layers", int, c.layers)
    c.wall_kn = _get(doc, path, "box.wall.kn_N_m", float, c.wall_kn)
    c.wall_cn = _get(doc, path, "box.wall.cn_N_s_m", float, c.wall_cn)
    c.wall_mu = _get(doc, path, "box.wall.mu", float, c.wall_mu)
    c.wall_density = _get(doc, path, "box.wall.density_kg_m3", float, c.wall_density)
    c.diameter_mean = _get(doc, path, "fruit.diameter_mean_m", float, c.diameter_mean)
    c.diameter_cv = _get(doc, path, "fruit.diameter_cv", float, c.diameter_cv)
    c.diameters = _choice(_get(doc, path, "fruit.diameters", str, c.diameters),
                          ("fixed", "sampled"), path, "fruit.diameters")
    c.material = _choice(_get(doc, path, "fruit.material", str, c.material),
                         ("single", "per-fruit"), path, "fruit.material")
    c.excitation = _choice(_get(doc, path, "excitation.kind", str, c.excitation),
                           ("sine", "trace", "none"), path, "excitation.kind")
    c.frequency = _get(doc, path, "excitation.frequency_Hz", float, c.frequency)
    c.amplitude = _get(doc, path, "excitation.amplitude_m", float, c.amplitude)
    c.trace_csv = _get(doc, path, "excitation.trace_csv", str, None)
    c.settle = _get(doc, path, "run.settle_s", float, c.settle)
    c.checkpoint_every = _get(doc, path, "run.checkpoint_every_s", float, c.checkpoint_every)
    snaps = _get(doc, path, "run.snapshots_s", list, c.snapshots)
    if not isinstance(snaps, list) or not snaps:
        raise InputError("expected a non-empty list of times", file=path, key="run.snapshots_s")
    c.snapshots = [_get({"s": s}, path, "s", float) for s in snaps]
    for key, value, low in (("fruit.diameter_mean_m", c.diameter_mean, 0.0),
                            ("box.wall.kn_N_m", c.wall_kn, -1.0),
                            ("excitation.frequency_Hz", c.frequency, -1.0),
                            ("run.settle_s", c.settle, -1.0),
                            ("run.checkpoint_every_s", c.checkpoint_every, 0.0)):
        if not value > low or (low == -1.0 and value < 0):
            raise InputError(f"must be {'positive' if low == 0.0 else '>= 0'}, got {value!r}",
                             file=path, key=key)
    if not 0 <= c.diameter_cv < 0.3:
        raise InputError(f"must be within 0-0.3, got {c.diameter_cv!r}", file=path,
                         key="fruit.diameter_cv")
    if any(s <= 0 for s in c.snapshots) or sorted(c.snapshots) != c.snapshots:
        raise InputError("snapshot times must be positive and increasing", file=path,
                         key="run.snapshots_s")
    if c.excitation == "trace":
        if c.trace_csv is None:
            raise InputError("a trace excitation needs trace_csv", file=path,
                             key="excitation.trace_csv")
        trace = Path(c.trace_csv)
        c.trace_csv = str(trace if trace.is_absolute() else (path.parent / trace))
    c.assumptions = dict(doc.get("assumptions") or {})
    return c


def read_acceleration_trace(path):
    """(times [s], vertical displacement [m]) from a ``time_s, accel_m_s2`` CSV, integrated
    twice; the mean velocity and the line through the ends of the displacement are
    removed, so that the trace repeats without a jump."""
    from scipy.integrate import cumulative_trapezoid

    from peachcal.load import read_table

    table = read_table(path, {"time", "accel"})
    for quantity in ("time", "accel"):
        if quantity not in table.columns:
            raise InputError(f"missing column {quantity!r} (time_s, accel_m_s2)",
                             file=table.path, key=quantity)
    t, a = table.columns["time"], table.columns["accel"]
    if len(t) < 4 or np.any(np.diff(t) <= 0):
        raise InputError("time must increase strictly over at least 4 rows", file=table.path,
                         key="time_s")
    v = cumulative_trapezoid(a, t, initial=0.0)
    v -= np.mean(v)
    x = cumulative_trapezoid(v, t, initial=0.0)
    x -= x[0] + (x[-1] - x[0]) * (t - t[0]) / (t[-1] - t[0])
    return t - t[0], x


@dataclass
class FruitTable:
    """Per fruit: layer (1 bottom), row, col, position (1-12 row by row), diameter [m],
    kn [N/m], cn [N s/m], c_flow [N s/m] (0: no flow), and the index of the fruit below
    (-1 on the bottom)."""

    layer: np.ndarray
    row: np.ndarray
    col: np.ndarray
    position: np.ndarray
    diameter: np.ndarray
    kn: np.ndarray
    cn: np.ndarray
    c_flow: np.ndarray
    below: np.ndarray

    def frame(self):
        return pd.DataFrame({k: v for k, v in asdict(self).items()})


def _dem_inputs(params):
    dem = params.get("dem")
    if not dem:
        raise InputError("no dem section: run calibrate-dem first", key="dem")
    inputs = {name: float(dem[name]["value"]) for name in
              ("kn", "cn", "ks", "cs", "mu", "k_inst", "c_flow", "kn2", "cn2") if name in dem}
    density = dem.get("density", {}).get("value") or \
        params.get("fruit", {}).get("density", {}).get("value") or 1032.0
    return inputs, float(density)


def _per_fruit_scales(params, n, rng):
    """Stiffness and damping factors per fruit, drawn from the creep population
    (log-normal with its means, sds and k-b correlation)."""
    creep = params.get("creep", {})
    pop = creep.get("population")
    if not pop or pop.get("n_specimens", 0) < 3:
        raise InputError("per-fruit material needs a creep population of 3 or more "
                         "specimens (fit-creep with several files)", key="creep.population")
    k, b = pop["parameters"]["k"], pop["parameters"]["b"]
    rho = pop.get("correlation", {}).get("k", {}).get("b", 0.0)
    s_k = math.sqrt(math.log(1 + k["cv"] ** 2))
    s_b = math.sqrt(math.log(1 + b["cv"] ** 2))
    cov = np.array([[s_k**2, rho * s_k * s_b], [rho * s_k * s_b, s_b**2]])
    z = rng.multivariate_normal([-s_k**2 / 2, -s_b**2 / 2], cov, size=n)
    return np.exp(z[:, 0]), np.exp(z[:, 1])


def build_box(config, params, seed=0, vibrating=True):
    """The DEM scene of the box and its fruit table."""
    rng = np.random.default_rng(seed)
    inputs, density = _dem_inputs(params)
    nx, ny, nl = config.columns, config.rows, config.layers
    n = nx * ny * nl
    d_mean = config.diameter_mean
    if config.diameters == "sampled":
        diameters = rng.normal(d_mean, config.diameter_cv * d_mean, n)
    else:
        diameters = np.full(n, d_mean)
    if config.material == "per-fruit":
        fk, fb = _per_fruit_scales(params, n, rng)
    else:
        fk, fb = np.ones(n), np.ones(n)
    layer = np.repeat(np.arange(1, nl + 1), nx * ny)
    position = np.tile(np.arange(1, nx * ny + 1), nl)
    row = (position - 1) // nx + 1
    col = (position - 1) % nx + 1
    below = np.where(layer > 1, np.arange(n) - nx * ny, -1)
    # columns stacked: each fruit sits on the one below, centred in its cell; the
    # cells are as wide as the largest fruit plus a small clearance, so that fruits
    # touch the ones above and below but not their neighbours (scene assumptions)
    pitch = float(np.max(diameters)) * (1.0 + CLEARANCE)
    z = np.zeros(n)
    for i in range(n):
        r = diameters[i] / 2
        z[i] = r if below[i] < 0 else z[below[i]] + diameters[below[i]] / 2 + r
    positions = np.column_stack([(col - 0.5) * pitch, (row - 0.5) * pitch, z])
    wood = Material(kn=config.wall_kn, cn=config.wall_cn, mu=config.wall_mu,
                    density=config.wall_density)
    fruits = [Material(density=density, **{**inputs, "kn": inputs["kn"] * fk[i],
                                           "cn": inputs["cn"] * fb[i]}) for i in range(n)]
    motion = {}
    if vibrating and config.excitation == "sine" and config.amplitude > 0:
        motion = {"kind": "sine", "amplitude": (0.0, 0.0, config.amplitude),
                  "frequency": config.frequency}
    elif vibrating and config.excitation == "trace":
        t, x = read_acceleration_trace(config.trace_csv)
        values = np.column_stack([np.zeros_like(x), np.zeros_like(x), x])
        motion = {"kind": "trace", "times": t, "values": values}
    walls = box_walls((nx * pitch, ny * pitch), material=0, **motion)
    scene = Scene(materials=[wood, *fruits], positions=positions, radii=diameters / 2,
                  sphere_material=np.arange(1, n + 1), walls=walls, gravity=(0.0, 0.0, -G))
    table = FruitTable(layer=layer, row=row, col=col, position=position, diameter=diameters,
                       kn=np.array([f.kn for f in fruits]), cn=np.array([f.cn for f in fruits]),
                       c_flow=np.array([f.c_flow for f in fruits]), below=below)
    return scene, table


def _share(k_self, k_other):
    """Share of a contact's overlap taken by the body of stiffness k_self (series springs;
    a zero stiffness is rigid). The same rule with the flow viscosities splits the
    irrecoverable overlap (a zero c_flow does not flow)."""
    if k_other == 0:
        return 1.0
    if k_self == 0:
        return 0.0
    return (1 / k_self) / (1 / k_self + 1 / k_other)


def deformations(packed, table, config, snapshot):
    """Rows of deformations.csv for the current state."""
    rows = []
    wall_kn = config.wall_kn
    above = {int(b): i for i, b in enumerate(table.below) if b >= 0}
    for i in range(len(table.layer)):
        base = {"snapshot_s": snapshot, "fruit_id": i + 1, "layer": int(table.layer[i]),
                "row": int(table.row[i]), "col": int(table.col[i])}
        contacts = []
        kn, c_flow = table.kn, table.c_flow
        if table.below[i] < 0:
            slot = packed.slot_of(i, 0, wall=True)
            # the wood has no flow dashpot: the fruit takes all of the bottom's flow
            contacts.append(("PCT1", slot, _share(kn[i], wall_kn), 1.0))
            if i in above:
                j = above[i]
                contacts.append(("PCT2", packed.slot_of(i, j), _share(kn[i], kn[j]),
                                 _share(c_flow[i], c_flow[j])))
        else:
            j = int(table.below[i])
            contacts.append(("PCT3", packed.slot_of(i, j), _share(kn[i], kn[j]),
                             _share(c_flow[i], c_flow[j])))
        for pct, slot, share, flow_share in contacts:
            a, b, wall = int(packed.slot_a[slot]), int(packed.slot_b[slot]), \
                bool(packed.slot_wall[slot])
            overlap = max(packed.overlap(a, b, wall), 0.0)
            flow = min(float(packed.dflow[slot]), overlap)
            # the elastic part splits by compliance, the flow by flow viscosity
            deformation = (overlap - flow) * share + flow * flow_share
            rows.append({**base, "pct": pct, "deformation_mm": deformation * 1e3,
                         "permanent_mm": flow * flow_share * 1e3})
    return rows


def _summary_stats(frame):
    stats = {}
    for (snap, pct), group in frame.groupby(["snapshot_s", "pct"]):
        stats.setdefault(f"{snap:g}", {})[pct] = {
            "min_mm": float(group.deformation_mm.min()),
            "mean_mm": float(group.deformation_mm.mean()),
            "max_mm": float(group.deformation_mm.max()),
            "permanent_max_mm": float(group.permanent_mm.max())}
    return stats


def _write_json(path, doc):
    from peachcal.export import write_atomic

    write_atomic(path, json.dumps(doc, indent=2, allow_nan=False) + "\n")


def _save_checkpoint(run_dir, phase, sim, rows, wall_time):
    """State arrays, phase and the snapshots so far, in one file replaced atomically."""
    meta = {"phase": phase, "time_s": sim.time, "dt": sim.dt, "rows": rows,
            "steps": sim.steps, "wall_time_s": wall_time}
    tmp = run_dir / ".checkpoint.tmp.npz"
    np.savez(tmp, meta=np.array(json.dumps(meta)), **sim.packed.state_arrays())
    os.replace(tmp, run_dir / "checkpoint.npz")


def _load_checkpoint(run_dir):
    path = run_dir / "checkpoint.npz"
    if not path.exists():
        raise InputError("no checkpoint to resume from", file=run_dir)
    with np.load(path) as data:
        arrays = {name: data[name] for name in data.files if name != "meta"}
        meta = json.loads(str(data["meta"]))
    return meta, arrays


def run_box(params, config, run_dir, *, seed=0, dt=None, resume=False, progress=None,
            figures=True):
    """Settle, vibrate, snapshot; write the run folder. Returns summary.json's content.

    ``resume``: continue from run_dir/checkpoint.npz (same inputs, same result).
    ``progress(sim_time, total_time)`` is called as the run advances.
    """
    run_dir = Path(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    start = wallclock.perf_counter()
    total = config.settle + config.duration
    settle_scene, table = build_box(config, params, seed, vibrating=False)
    scene, _ = build_box(config, params, seed, vibrating=True)
    rows, phase, wall_before = [], "settle", 0.0
    checkpoint = None
    if resume:
        checkpoint, saved = _load_checkpoint(run_dir)
        phase, rows, wall_before = checkpoint["phase"], checkpoint["rows"], \
            checkpoint["wall_time_s"]

    def report(offset):
        return None if progress is None else (lambda t: progress(offset + t, total))

    settle = Simulation(settle_scene, dt=dt)
    vib = Simulation(scene, dt=dt)
    if phase == "settle":
        if checkpoint is not None:
            settle.packed.restore(saved)
        grid = sorted({*np.arange(config.checkpoint_every, config.settle,
                                  config.checkpoint_every), config.settle})
        for t in grid:
            if t <= settle.time + 1e-9:
                continue
            settle.run_until(t, progress=report(0.0))
            _save_checkpoint(run_dir, "settle", settle, rows, wall_before + settle.wall_time)
        # hand the settled state to the vibrating scene; its clock starts at 0
        state = settle.packed.state_arrays()
        state["time"] = np.array([0.0, state["time"][1]])
        state["energy"] = np.zeros(4)
        vib.packed.restore(state)
        wall_before += settle.wall_time
        phase = "vibrate"
        _save_checkpoint(run_dir, phase, vib, rows, wall_before)
    else:
        vib.packed.restore(saved)
    snapshots = list(config.snapshots)
    grid = sorted({*snapshots, *np.arange(config.checkpoint_every, config.duration,
                                          config.checkpoint_every)})
    for t in grid:
        if t <= vib.time + 1e-9:
            continue
        vib.run_until(t, progress=report(config.settle))
        if any(abs(t - s) < 1e-9 for s in snapshots):
            rows += deformations(vib.packed, table, config, t)
        _save_checkpoint(run_dir, phase, vib, rows, wall_before + vib.wall_time)
    frame = pd.DataFrame(rows, columns=["snapshot_s", "fruit_id", "layer", "row", "col", "pct",
                                        "deformation_mm", "permanent_mm"])
    steps = vib.steps  # the step counter travels with the state: settling included
    summary = {
        "scene": config.name,
        "peachcal_version": __version__,
        "seed": seed,
        "steps": int(steps),
        "dt_s": vib.dt,
        "settle_dt_s": settle.dt,
        "settle_s": config.settle,
        "sim_time_s": config.settle + config.duration,
        "wall_time_s": wall_before + vib.wall_time,
        "run_wall_time_s": wallclock.perf_counter() - start,
        "excitation": {"kind": config.excitation, "frequency_Hz": config.frequency,
                       "amplitude_m": config.amplitude},
        "fruit": {"diameters": config.diameters, "material": config.material,
                  "n": len(table.layer)},
        "permanent_note": ("zero: a Kelvin-Voigt contact recovers fully when unloaded"
                           if not _has_flow(params) else
                           "the flow dashpot's irrecoverable overlap, split between the "
                           "two bodies by their flow viscosities (the wood does not flow)"),
        "snapshots": _summary_stats(frame),
        "assumptions": config.assumptions,
    }
    from peachcal.export import write_atomic

    write_atomic(run_dir / "deformations.csv", frame.to_csv(index=False, float_format="%.6g"))
    table.frame().to_csv(run_dir / "fruits.csv", index=False, float_format="%.6g")
    _write_json(run_dir / "summary.json", summary)
    if figures and len(frame):
        from peachcal import plotting

        final = frame[frame.snapshot_s == frame.snapshot_s.max()]
        write_atomic(run_dir / "deformation_map.png", plotting.figure_bytes(
            plotting.box_map_figure(final, config), "x.png"))
        write_atomic(run_dir / "deformation_ranges.png", plotting.figure_bytes(
            plotting.box_ranges_figure(frame, _paper_ranges()), "x.png"))
    return summary


def _paper_ranges():
    """The paper's measured and simulated ranges (data/box), or None if not shipped."""
    from peachcal.demo import shipped_data_dir
    from peachcal.validate import read_measured

    try:
        return read_measured(shipped_data_dir() / "box" / "pinto2018_ranges.csv")[1]
    except (InputError, OSError):
        return None


def _has_flow(params):
    dem = params.get("dem") or {}
    return bool(dem.get("c_flow", {}).get("value"))
