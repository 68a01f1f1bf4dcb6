"""Small standard scenes: the pressed sphere of the creep check and a box of fruit
on a vibrating table (for the benchmarks and the cross-checks; the paper's box with
its assumptions is built from data/scenes by the box simulation)."""

import numpy as np

from peachcal import paper
from peachcal.dem.contact import Material
from peachcal.dem.scene import Scene, Wall

__all__ = ["PAPER_FRUIT", "PAPER_WOOD", "box_walls", "fruit_box", "pressed_sphere"]

#: the paper's values (Pinto & Ferraz 2018), density 1032 kg/m^3 assumed (the printed
#: 132 kg/m^3 is implausible for fruit); no tangential terms, as in the paper
PAPER_FRUIT = Material(kn=paper.K, cn=paper.B, ks=0.0, cs=0.0, mu=paper.MU_PEACH,
                       density=paper.DENSITY_ASSUMED)
PAPER_WOOD = Material(kn=paper.BOX_STIFFNESS, cn=0.0, ks=0.0, cs=0.0, mu=paper.MU_WOOD,
                      density=paper.BOX_DENSITY)
PAPER_DIAMETER = paper.DIAMETER_MEAN


def pressed_sphere(force=paper.SPECIMEN_FORCE, fruit=PAPER_FRUIT, plate=PAPER_WOOD,
                   diameter=PAPER_DIAMETER):
    """One sphere on a fixed plate pressed by a constant force [N], gravity off."""
    r = diameter / 2
    return Scene(materials=[fruit, plate], positions=[[0.0, 0.0, r]], radii=r,
                 sphere_material=0, walls=[Wall((0, 0, 0), (0, 0, 1), 1)],
                 gravity=(0.0, 0.0, 0.0), loads=[[0.0, 0.0, -force]])


def fruit_box(nx=3, ny=4, layers=2, fruit=PAPER_FRUIT, wood=PAPER_WOOD,
              diameter=PAPER_DIAMETER, amplitude=1e-3, frequency=12.0):
    """``layers`` layers of nx x ny touching spheres stacked in columns, in a box with
    a bottom and four sides that fit them exactly, on a table vibrating vertically
    (amplitude [m], frequency [Hz]); every wall moves with the table."""
    r = diameter / 2
    positions = [((i + 0.5) * diameter, (j + 0.5) * diameter, r + 2 * r * k)
                 for k in range(layers) for j in range(ny) for i in range(nx)]
    motion = {"kind": "sine", "amplitude": (0.0, 0.0, amplitude), "frequency": frequency} \
        if amplitude > 0 else {}
    walls = box_walls((nx * diameter, ny * diameter), material=1, **motion)
    return Scene(materials=[fruit, wood], positions=np.array(positions), radii=r,
                 sphere_material=0, walls=walls)


def box_walls(size, material, **motion):
    """An open box of inner size (x, y) [m] from the origin: bottom and four sides, all
    moving with ``motion`` (Wall keywords; none = fixed)."""
    return [Wall((0, 0, 0), (0, 0, 1), material, **motion),
            Wall((0, 0, 0), (1, 0, 0), material, **motion),
            Wall((size[0], 0, 0), (-1, 0, 0), material, **motion),
            Wall((0, 0, 0), (0, 1, 0), material, **motion),
            Wall((0, size[1], 0), (0, -1, 0), material, **motion)]
