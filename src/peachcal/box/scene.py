"""Scene files of the box test: the box, the fruit layout, the excitation and the run,
read into a :class:`BoxConfig` in SI; every value the paper does not give is an
assumption in the file, with its reason. Also the measured acceleration trace of a
``trace`` excitation (``time_s, accel_m_s2``)."""

import math
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from peachcal.errors import InputError
from peachcal.files import read_yaml
from peachcal.lab.load import read_table

__all__ = ["BoxConfig", "load_scene", "read_acceleration_trace"]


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

    def as_dict(self):
        return asdict(self)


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
