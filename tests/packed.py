"""The short packed-box scene of the YADE cross-checks (tests/test_55_yade.py) and of
benchmarks/bench_lift_off.py."""

from peachcal.dem.builders import box_walls
from peachcal.dem.contact import Material
from peachcal.dem.scene import Scene

R = 0.05911 / 2  # the paper's mean peach radius [m]


def packed_box(amplitude, ks_share, layers=2):
    """2 x 2 x ``layers`` peaches packed in a box 0.1 % narrower than they are (the
    truck scene's snug fit), on a table shaking at 12 Hz; ks = ks_share kn, no
    tangential dashpot."""
    fruit = Material(kn=1044.0, cn=38750.0, ks=ks_share * 1044.0, mu=0.512, density=1032.0)
    wood = Material(kn=9840.0, ks=ks_share * 9840.0, mu=0.837, density=514.18)
    pitch = 2 * R * (1 - 1e-3)
    positions = [((i + 0.5) * pitch, (j + 0.5) * pitch, R + 2 * R * k)
                 for k in range(layers) for j in range(2) for i in range(2)]
    walls = box_walls((2 * pitch, 2 * pitch), material=1, kind="sine",
                      amplitude=(0, 0, amplitude), frequency=12.0)
    return Scene(materials=[fruit, wood], positions=positions, radii=R, sphere_material=0,
                 walls=walls)
