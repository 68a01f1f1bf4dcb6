"""The box as a DEM scene: fruits stacked in columns in a wooden box fixed to the
table, their diameters (fixed or sampled) and materials (one, or one per fruit drawn
from the creep population), and the fruit table that says where each fruit is."""

import math
from dataclasses import asdict, dataclass

import numpy as np
import pandas as pd

from peachcal.box.excitation import excitation_of
from peachcal.dem.builders import box_walls
from peachcal.dem.contact import Material
from peachcal.dem.run import Simulation
from peachcal.dem.scene import Scene
from peachcal.errors import InputError
from peachcal.params import as_params
from peachcal.units import G0

__all__ = ["CLEARANCE", "PCTS", "FruitTable", "build_box", "settled_box"]

PCTS = ("PCT1", "PCT2", "PCT3")
#: clearance around each fruit in its cell, as a share of the largest diameter
CLEARANCE = 5e-3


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
        """The table as fruits.csv holds it: the units in the column names."""
        return pd.DataFrame({FRUIT_COLUMNS.get(k, k): v for k, v in asdict(self).items()})


#: fruits.csv's names of the FruitTable's fields that carry a unit
FRUIT_COLUMNS = {"diameter": "diameter_m", "kn": "kn_N_m", "cn": "cn_N_s_m",
                 "c_flow": "c_flow_N_s_m"}


def _dem_inputs(params):
    """(contact inputs, density [kg/m^3]) of the fruit from a :class:`Params`."""
    if params.dem is None:
        raise InputError("no dem section: run calibrate-dem first", key="dem")
    density = params.density
    if density is None:
        raise InputError("no fruit density: dem.density or fruit.density (calibrate-dem "
                         "writes dem.density)", key="dem.density")
    return params.dem.contact_inputs(), density


def _per_fruit_scales(params, n, rng):
    """Stiffness, damping and flow-viscosity factors per fruit, drawn from the creep
    population: log-normal with its means, sds and correlations of k, b and b_flow
    (b_flow when the specimens' fits hold it; else the flow factor is 1)."""
    pop = params.creep.population if params.creep is not None else None
    if pop is None or pop.n_specimens < 3:
        raise InputError("per-fruit material needs a creep population of 3 or more "
                         "specimens (fit-creep with several files)", key="creep.population")
    names = [name for name in ("k", "b", "b_flow") if name in pop.parameters]
    s = np.array([math.sqrt(math.log(1 + pop.parameters[name].cv ** 2)) for name in names])
    corr = np.eye(len(names))
    for i, a in enumerate(names):
        for j, b in enumerate(names):
            if i != j:
                corr[i, j] = (pop.correlation.get(a) or {}).get(b) or 0.0
    # the log-normal's correlation of the logs taken as the specimens' correlation (cv <
    # 0.3: the two differ by under 2 %)
    cov = corr * np.outer(s, s)
    z = rng.multivariate_normal(-s**2 / 2, cov, size=n)
    factors = {name: np.exp(z[:, i]) for i, name in enumerate(names)}
    return factors["k"], factors["b"], factors.get("b_flow", np.ones(n))


def build_box(config, params, seed=0, vibrating=True):
    """The DEM scene of the box and its fruit table (``params``: a params document or
    :class:`Params`).

    Parameters
    ----------
    config : BoxConfig
        The scene (box.scene): layout, packing, the box wall's kn [N/m], cn [N s/m],
        mu [1] and density [kg/m^3], the fruit diameters [m], the excitation.
    params : dict or Params
        The params (its ``dem`` contact inputs in SI: kn [N/m], cn [N s/m], c_flow
        [N s/m], ...; the fruit density [kg/m^3]; the creep population for per-fruit
        materials).
    seed : int
        Seeds sampled diameters, per-fruit materials and a psd excitation whose scene
        has no seed.
    vibrating : bool
        Give the walls the excitation's motion (False: at rest, for settling).

    Returns
    -------
    scene : dem.scene.Scene
        The spheres stacked in their cells and the box's walls, gravity -G0 along z
        [m/s^2] (SI).
    table : FruitTable
        Per fruit: layer, row, col, position, diameter [m], kn [N/m], cn [N s/m],
        c_flow [N s/m], the fruit below.
    """
    params = as_params(params)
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
        fk, fb, fflow = _per_fruit_scales(params, n, rng)
    else:
        fk, fb, fflow = np.ones(n), np.ones(n), np.ones(n)
    layer = np.repeat(np.arange(1, nl + 1), nx * ny)
    position = np.tile(np.arange(1, nx * ny + 1), nl)
    row = (position - 1) // nx + 1
    col = (position - 1) % nx + 1
    below = np.where(layer > 1, np.arange(n) - nx * ny, -1)
    # columns stacked: each fruit sits on the one below, centred in its cell; the
    # cells are as wide as the largest fruit plus a small clearance, so that fruits
    # touch the ones above and below but not their neighbours (scene assumptions)
    # packed: the cells are as wide as the largest fruit, which then touches its
    # neighbours and the side walls
    pitch = float(np.max(diameters)) * (1.0 + CLEARANCE if config.packing == "columns"
                                        else 1.0 - config.packed_overlap_share)
    z = np.zeros(n)
    for i in range(n):
        r = diameters[i] / 2
        z[i] = r if below[i] < 0 else z[below[i]] + diameters[below[i]] / 2 + r
    positions = np.column_stack([(col - 0.5) * pitch, (row - 0.5) * pitch, z])
    ks_ratio, cs_ratio = config.ks_over_kn, config.cs_over_cn
    wood = {}
    if ks_ratio is not None:
        wood["ks"] = ks_ratio * config.wall_kn
    if cs_ratio is not None:
        wood["cs"] = cs_ratio * config.wall_cn
    wood = Material(kn=config.wall_kn, cn=config.wall_cn, mu=config.wall_mu,
                    density=config.wall_density, **wood)
    scaled = {"kn": fk, "cn": fb, "c_flow": fflow}
    fruits = []
    for i in range(n):
        values = {**inputs, **{name: inputs[name] * factor[i]
                               for name, factor in scaled.items() if name in inputs}}
        # the scene's tangential assumption: ks and cs in proportion to kn and cn
        if ks_ratio is not None:
            values["ks"] = ks_ratio * values["kn"]
        if cs_ratio is not None:
            values["cs"] = cs_ratio * values["cn"]
        fruits.append(Material(density=density, **values))
    motion = excitation_of(config).wall_motion(config, seed) if vibrating else {}
    walls = box_walls((nx * pitch, ny * pitch), material=0, **motion)
    # fruits of one material share it: the contact laws are one per pair of materials
    materials = list(dict.fromkeys(fruits))
    index = {material: k + 1 for k, material in enumerate(materials)}
    scene = Scene(materials=[wood, *materials], positions=positions, radii=diameters / 2,
                  sphere_material=[index[f] for f in fruits], walls=walls,
                  gravity=(0.0, 0.0, -G0))
    table = FruitTable(layer=layer, row=row, col=col, position=position, diameter=diameters,
                       kn=np.array([f.kn for f in fruits]), cn=np.array([f.cn for f in fruits]),
                       c_flow=np.array([f.c_flow for f in fruits]), below=below)
    return scene, table


def settled_box(config, params, seed=0, dt=None, settle=None):
    """The vibrating scene with its fruits where ``settle`` [s] of settling under gravity
    left them (default: the scene's settling time; ``dt`` the step, default the
    automatic one), and the fruit table: a common start for comparing engines, steps
    and solvers over a window of vibration. Only the positions are handed over (a box
    run, box.run.run_box, hands over the whole state).

    Parameters
    ----------
    config : BoxConfig
        The scene.
    params : dict or Params
        The params (as :func:`build_box`).
    seed : int
        As :func:`build_box`.
    dt : float, optional
        The settling step [s]; the settling scene's automatic step by default.
    settle : float, optional
        The settling time [s]; the scene's run.settle_s by default.

    Returns
    -------
    scene : dem.scene.Scene
        The vibrating scene, its spheres at the settled positions [m].
    table : FruitTable
        The fruit table (as :func:`build_box`).

    Raises
    ------
    SimulationError
        ``dt`` is not positive or above the stability limit, or the settling fails.
    """
    settle_scene, table = build_box(config, params, seed, vibrating=False)
    settling = Simulation(settle_scene, dt=dt)
    settling.run_until(config.settle if settle is None else settle)
    scene, _ = build_box(config, params, seed, vibrating=True)
    scene.positions = settling.packed.pos.copy()
    return scene, table
