"""The golden trajectories: small scenes that between them use every branch of the
DEM step, run for a few thousand steps in a fixed pattern of calls, and the state they
end in, stored in tests/golden/ and compared bit for bit (tests/test_49_golden.py).

A change to the engine that is meant to leave the results alone (a refactoring, a
faster loop) must leave these arrays identical. A change that is meant to move them
rewrites the files with ``python tools/make_golden.py`` and says why in its commit.

The kernels are compiled for Numba's portable target (``generic``, no CPU features:
x86-64's SSE2 baseline) when the trajectories are made or checked: compiled for the
host, the floating point of the step depends on the CPU (its vector width and fused
multiply-adds), and so would the bits. The portable target gives the same bits on any
x86-64 machine. Set the environment before numba is imported: ``PORTABLE``.

The scenes are built from the DEM's own records (no lab fit, no random signal from a
library), so that only the engine decides the numbers:

- ``paper_box``: the paper's 24 peaches in columns on the 12 Hz, 1 mm sine table
  (plain Kelvin–Voigt contacts, no tangential terms), from the placed start: the
  landings of the first steps, then the vibration.
- ``packed_truck``: the same box packed snug (neighbours and side walls touching),
  ks = 2/7 kn with Coulomb friction, on a streamed table signal sampled at 1024 Hz
  (a sum of sines, 3 g peaks: the fruits lift off and land), one step per sample.
- ``four_element``: eight fruits of different materials and sizes (an instantaneous
  spring, a second Kelvin–Voigt element, viscous flow, a tangential dashpot: the spins
  join the solve) in a box whose bottom follows a displacement trace and whose sides
  shake with a sine.
- ``creep_platen``: the DEM creep test of the calibration, a sphere between a fixed
  base and a loaded platen with a load ramp, through the full series chain.
"""

import math
import os

import llvmlite.binding as llvm
import numba
import numpy as np

from peachcal.dem import kernels
from peachcal.dem.builders import PAPER_FRUIT, box_walls, fruit_box
from peachcal.dem.contact import Material
from peachcal.dem.run import Simulation
from peachcal.dem.scene import PackedScene, Scene, Wall

#: how each scene is run: calls of so many steps (the kernel's per-call state, the warm
#: start and the preconditioner's schedule, makes the pattern part of the trajectory)
CALLS = {"paper_box": (4, 750), "packed_truck": (4, 750), "four_element": (4, 500),
         "creep_platen": (3, 500)}
#: the state compared (the slots' fields laid out by key), besides the ended episodes
FIELDS = tuple(name for name in PackedScene.STATE_FIELDS if name != "slot_key")

def _table_signal(start, count, rate=1024.0):
    """A truck-like table displacement [m] sampled at ``rate`` [Hz]: three sines of
    3.0, 1.2 and 0.5 mm at 4.1, 11.3 and 23.7 Hz (peak acceleration ~2.9 g), vertical."""
    t = (start + np.arange(count)) / rate
    z = (3.0e-3 * np.sin(2 * math.pi * 4.1 * t) + 1.2e-3 * np.sin(2 * math.pi * 11.3 * t)
         + 0.5e-3 * np.sin(2 * math.pi * 23.7 * t + 0.4))
    return np.column_stack([np.zeros(count), np.zeros(count), z])


def paper_box():
    return fruit_box(), None


def packed_truck():
    r = 0.05911 / 2
    fruit = Material(kn=1044.0, cn=38750.0, ks=2 / 7 * 1044.0, mu=0.512, density=1032.0)
    wood = Material(kn=9840.0, ks=2 / 7 * 9840.0, mu=0.837, density=514.18)
    pitch = 2 * r * (1 - 1e-3)
    positions = [((i + 0.5) * pitch, (j + 0.5) * pitch, r + 2 * r * k)
                 for k in range(2) for j in range(4) for i in range(3)]
    walls = box_walls((3 * pitch, 4 * pitch), material=1, kind="stream", frequency=1024.0,
                      feed=_table_signal)
    scene = Scene(materials=[fruit, wood], positions=positions, radii=r, sphere_material=0,
                  walls=walls)
    return scene, 1.0 / 1024.0


def four_element():
    rng = np.random.default_rng(20261224)
    n_x, n_y, layers = 2, 2, 2
    radii = 0.05911 / 2 * (1 + 0.03 * rng.standard_normal(n_x * n_y * layers))
    pitch = 2 * radii.max() * 1.005
    positions, z = [], {}
    for _layer in range(layers):
        for j in range(n_y):
            for i in range(n_x):
                below = z.get((i, j), 0.0)
                r = radii[len(positions)]
                positions.append(((i + 0.5) * pitch, (j + 0.5) * pitch, below + r))
                z[(i, j)] = below + 2 * r
    fruits = [Material(kn=1044.0 * f, cn=38750.0 * f, ks=300.0 * f, cs=40.0 * f, mu=0.5,
                       density=1032.0, k_inst=2.0e4 * f, kn2=3000.0 * f, cn2=2.0e4 * f,
                       c_flow=4.0e6 * f)
              for f in 1 + 0.2 * rng.standard_normal(len(radii))]
    wood = Material(kn=9840.0, ks=2000.0, mu=0.8, density=514.18)
    times = np.linspace(0.0, 0.5, 51)
    bottom_z = 1.5e-3 * np.sin(2 * math.pi * 6.0 * times) ** 2
    bottom = Wall((0, 0, 0), (0, 0, 1), 0, kind="trace", times=times,
                  values=np.column_stack([0.3 * bottom_z, np.zeros_like(times), bottom_z]))
    sides = box_walls((n_x * pitch, n_y * pitch), material=0, kind="sine",
                      amplitude=(4e-4, 2e-4, 0.0), frequency=9.0, phase=0.3)[1:]
    scene = Scene(materials=[wood, *fruits], positions=positions, radii=radii,
                  sphere_material=np.arange(1, len(radii) + 1), walls=[bottom, *sides])
    return scene, None


def creep_platen():
    r = 0.0125
    fruit = Material(kn=PAPER_FRUIT.kn, cn=PAPER_FRUIT.cn, density=1032.0, k_inst=8.0e3,
                     kn2=2.5e3, cn2=4.0e3, c_flow=3.0e5)
    rigid = Material(kn=0.0)
    times = np.array([0.0, 0.05, 0.3, 10.0])
    load = np.array([0.0, 2.5, 2.5, 2.5])
    scene = Scene(materials=[fruit, rigid], positions=[[0.0, 0.0, r]], radii=r,
                  sphere_material=0, gravity=(0.0, 0.0, 0.0),
                  walls=[Wall((0, 0, 0), (0, 0, 1), 1),
                         Wall((0, 0, 2 * r), (0, 0, -1), 1, kind="loaded", mass=1e-3,
                              times=times, values=load)])
    return scene, 1e-3


#: the environment that compiles the kernels for the portable target
PORTABLE = {"NUMBA_CPU_NAME": "generic", "NUMBA_CPU_FEATURES": ""}

SCENES = {"paper_box": paper_box, "packed_truck": packed_truck,
          "four_element": four_element, "creep_platen": creep_platen}


def run(name):
    """The end state of scene ``name`` after its calls (FIELDS, and the ended episodes
    as ``episodes``). The slots' fields are laid out by key, every pair of spheres and
    every sphere and wall, whether the engine made a slot for it or not."""
    scene, dt = SCENES[name]()
    sim = Simulation(scene, dt=dt)
    n_calls, steps = CALLS[name]
    for _ in range(n_calls):
        sim.step(steps)
    packed = sim.packed
    state = {field: packed.by_key(field) if field in packed.EMPTY else
             getattr(packed, field).copy() for field in FIELDS}
    episodes = sim.episodes(open_too=True)
    episodes[:, kernels.EV_SLOT] = packed.slot_key[episodes[:, kernels.EV_SLOT].astype(int)]
    state["episodes"] = episodes
    state["dt"] = np.array([sim.dt])
    return state


def differences(name, folder):
    """The fields of scene ``name`` whose end state differs from the one stored in
    ``folder`` (with the largest difference, relative to the stored array's scale)."""
    stored = np.load(folder / f"{name}.npz")
    state = run(name)
    out = {}
    for field in sorted(set(stored.files) | set(state)):
        if field not in stored.files or field not in state:
            out[field] = "missing"
        elif stored[field].shape != state[field].shape:
            out[field] = f"shape {stored[field].shape} against {state[field].shape}"
        elif not np.array_equal(stored[field], state[field]):
            a, b = stored[field].astype(float), state[field].astype(float)
            out[field] = f"{np.max(np.abs(a - b)) / (np.max(np.abs(a)) or 1.0):.3g}"
    return out


def portable():
    """Whether the kernels are compiled for the portable target in this process."""
    return all(os.environ.get(key) == value for key, value in PORTABLE.items())


def machine():
    """What decides the kernels' floating point here: the CPU and features Numba compiles
    for, and the compiler's versions."""
    cpu = numba.config.CPU_NAME or llvm.get_host_cpu_name()
    features = numba.config.CPU_FEATURES if numba.config.CPU_NAME else \
        llvm.get_host_cpu_features().flatten()
    return {"cpu": cpu, "features": features,
            "numba": numba.__version__, "llvm": ".".join(map(str, llvm.llvm_version_info)),
            "numpy": np.__version__}
