"""The numbers of Pinto & Ferraz (2018), the study peachcal reproduces, in SI.

Every default that comes from the paper lives here, once, with where it comes from;
other modules import these names rather than repeating the literals.
"""

__all__ = [
    "BOX_DENSITY",
    "BOX_STIFFNESS",
    "DENSITY_ASSUMED",
    "DENSITY_STATED",
    "DIAMETER_CV",
    "DIAMETER_MEAN",
    "DT_YADE",
    "DURATIONS",
    "EXCITATION_AMPLITUDE",
    "EXCITATION_FREQUENCY",
    "FRUIT_DENSITY_RANGE",
    "MU_PEACH",
    "MU_WOOD",
    "SPECIMEN_DIAMETER",
    "SPECIMEN_FORCE",
    "SPECIMEN_HEIGHT",
    "TOLERANCE_MM",
    "B",
    "K",
]

#: creep test: a cylinder of peach flesh 12 mm high, 10 mm across, under 2.5 N
SPECIMEN_HEIGHT = 0.012  # [m]
SPECIMEN_DIAMETER = 0.010  # [m]
SPECIMEN_FORCE = 2.5  # [N]
#: the Kelvin–Voigt element the paper fitted to its creep curve
K = 1044.0  # [N/m]
B = 38750.0  # [N s/m] (retardation time b/k = 37.1 s)
#: shear-box friction coefficients: peach on peach, wood on wood
MU_PEACH = 0.512
MU_WOOD = 0.837
#: the wooden box: contact stiffness [N/m] and density [kg/m^3]
BOX_STIFFNESS = 9840.0
BOX_DENSITY = 514.18
#: fruit diameter: mean of 45 peaches [m] and its coefficient of variation
DIAMETER_MEAN = 0.05911
DIAMETER_CV = 0.03
#: the fruit density the paper prints [kg/m^3]: implausible for whole fruit (flagged,
#: never used silently); the DEM's reference scenes assume a whole-peach density
DENSITY_STATED = 132.0
DENSITY_ASSUMED = 1032.0
#: plausible density of whole fruit [kg/m^3]: outside it a value warns
FRUIT_DENSITY_RANGE = (800.0, 1300.0)
#: YADE's time step in the paper [s]
DT_YADE = 8e-6
#: the vibrating table: 12 Hz, 1 mm, for 60, 90 and 120 min
EXCITATION_FREQUENCY = 12.0  # [Hz]
EXCITATION_AMPLITUDE = 0.001  # [m]
DURATIONS = (3600.0, 5400.0, 7200.0)  # [s]
#: the paper's threshold for a deformation to count as well predicted [mm]
TOLERANCE_MM = 0.2
