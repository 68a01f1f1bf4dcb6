"""Run the same scene in YADE 2023.02a (the peer) for the cross-checks and the
benchmark: peachcal scene -> JSON -> ``yade/run_scene.py`` -> per-contact overlaps.

Only what YADE's ViscElMat can express travels: plain Kelvin–Voigt contacts,
constant sphere loads, fixed or sine walls on the coordinate axes.
"""

import json
import shutil
import subprocess
import tempfile
from pathlib import Path

import numpy as np

from peachcal.errors import SimulationError

__all__ = ["RUNNER", "run_yade", "scene_json", "yade_executable"]

RUNNER = Path(__file__).resolve().parents[3] / "yade" / "run_scene.py"


def yade_executable():
    """Path of the ``yade`` program, or None."""
    return shutil.which("yade")


def scene_json(scene, dt, times):
    """The scene as the dict ``yade/run_scene.py`` reads."""
    walls = []
    for w in scene.walls:
        normal = np.asarray(w.normal)
        axis = int(np.argmax(np.abs(normal)))
        if not np.isclose(abs(normal[axis]), 1.0) or w.kind not in ("fixed", "sine"):
            raise ValueError("YADE cross-checks take fixed or sine walls on the axes only")
        walls.append({"axis": axis, "position": float(w.point[axis]),
                      "sense": int(np.sign(normal[axis])), "material": int(w.material),
                      "kind": w.kind, "amplitude": list(map(float, w.amplitude)),
                      "frequency": float(w.frequency), "phase": float(w.phase)})
    materials = []
    for m in scene.materials:
        if m.k_inst or m.kn2 or m.cn2 or m.c_flow:
            raise ValueError("YADE's ViscElMat has no series elements")
        materials.append({"kn": m.kn, "cn": m.cn, "ks": m.ks, "cs": m.cs, "mu": m.mu,
                          "density": m.density})
    spheres = [{"center": list(map(float, c)), "radius": float(r), "material": int(k),
                "force": list(map(float, f)), "velocity": list(map(float, v))}
               for c, r, k, f, v in zip(scene.positions, scene.radii, scene.sphere_material,
                                        scene.loads, scene.velocities, strict=True)]
    return {"materials": materials, "spheres": spheres, "walls": walls,
            "gravity": list(map(float, scene.gravity)), "dt": float(dt),
            "record_times": [float(t) for t in times]}


def run_yade(scene, dt, times, timeout=1800):
    """Run ``scene`` in YADE at ``dt`` and return (overlaps, info).

    overlaps : list over ``times`` of dicts ``(a, b, is_wall) -> overlap [m]`` with the
    same keys as peachcal's contact slots (walls numbered from 0); info : the
    YADE wall-clock seconds of stepping, steps and dt.
    """
    exe = yade_executable()
    if exe is None:
        raise SimulationError("yade is not installed (apt-get install -y yade)")
    n = len(scene.radii)
    with tempfile.TemporaryDirectory() as tmp:
        scene_path, out_path = Path(tmp) / "scene.json", Path(tmp) / "out.json"
        scene_path.write_text(json.dumps(scene_json(scene, dt, times)))
        proc = subprocess.run([exe, "-n", "-j1", "-x", str(RUNNER), str(scene_path),
                               str(out_path)], capture_output=True, text=True,
                              timeout=timeout, cwd=tmp)
        if proc.returncode != 0 or not out_path.exists():
            tail = (proc.stderr or proc.stdout).strip().splitlines()[-5:]
            raise SimulationError("yade failed: " + " | ".join(tail))
        result = json.loads(out_path.read_text())
    overlaps, laws = [], {}
    for record in result["records"]:
        current = {}
        for id1, id2, depth, _fn, *coefficients in record["interactions"]:
            a, b = sorted((id1, id2))
            key = (a, b - n, True) if b >= n else (a, b, False)
            current[key] = depth
            laws[key] = dict(zip(("kn", "cn", "ks", "cs", "mu"), coefficients, strict=True))
        overlaps.append(current)
    info = {"wall_seconds": result["wall_seconds"], "steps": result["steps"], "dt": result["dt"],
            "positions": [np.array(r["positions"]) for r in result["records"]], "laws": laws}
    return overlaps, info
