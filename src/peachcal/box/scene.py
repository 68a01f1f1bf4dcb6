"""Scene files of the box test: the box, the fruit layout, the excitation and the run,
read into a :class:`BoxConfig` in SI; every value the paper does not give is an
assumption in the file, with its reason. Also the measured acceleration trace of a
``trace`` excitation (``time_s, accel_m_s2``)."""

from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Annotated, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from peachcal import paper
from peachcal.box.excitation import EXCITATIONS, excitation_of
from peachcal.errors import InputError
from peachcal.files import default_scene, read_yaml
from peachcal.params import input_error

__all__ = ["BoxConfig", "BruiseModel", "SceneFile", "load_scene", "scene_config"]


Positive = Annotated[float, Field(gt=0, allow_inf_nan=False)]
NonNegative = Annotated[float, Field(ge=0, allow_inf_nan=False)]


class _Section(BaseModel):
    model_config = ConfigDict(strict=True, extra="forbid", frozen=True)


class Layout(_Section):
    columns: Annotated[int, Field(ge=1)] = 3
    rows: Annotated[int, Field(ge=1)] = 4
    layers: Annotated[int, Field(ge=1)] = 2


class BoxWall(_Section):
    """The wooden box's contact (the paper's values)."""

    kn_N_m: NonNegative = paper.BOX_STIFFNESS
    cn_N_s_m: NonNegative = 0.0
    mu: NonNegative = paper.MU_WOOD
    density_kg_m3: Positive = paper.BOX_DENSITY


class BoxSection(_Section):
    layout: Layout = Layout()
    wall: BoxWall = BoxWall()
    #: columns: each fruit in its cell with 0.5 % clearance (touching only the fruits
    #: above and below); packed: cells as wide as the largest fruit, so that fruits
    #: touch their neighbours and the side walls
    packing: Literal["columns", "packed"] = "columns"
    #: packed: the cells are narrower than the largest fruit by this share of its
    #: diameter, so that neighbours press lightly on each other (a snug fit)
    packed_overlap_share: Annotated[float, Field(ge=0, le=0.05, allow_inf_nan=False)] = 1e-3


class FruitSection(_Section):
    diameter_mean_m: Positive = paper.DIAMETER_MEAN
    diameter_cv: Annotated[float, Field(ge=0, lt=0.3)] = paper.DIAMETER_CV
    diameters: Literal["fixed", "sampled"] = "fixed"
    material: Literal["single", "per-fruit"] = "single"
    #: ks/kn and cs/cn of the fruit and wood contacts (null: the params' ks and cs)
    ks_over_kn: Annotated[float, Field(ge=0, le=1, allow_inf_nan=False)] | None = None
    cs_over_cn: Annotated[float, Field(ge=0, le=1, allow_inf_nan=False)] | None = None
    #: for the Hertz pressure of the damage outputs (an assumption: the scene says why)
    poisson_ratio: Annotated[float, Field(ge=0, lt=0.5, allow_inf_nan=False)] = 0.49


class ExcitationSection(_Section):
    kind: Literal[tuple(EXCITATIONS)] = "sine"  # the kinds of box/excitation.py
    frequency_Hz: NonNegative = paper.EXCITATION_FREQUENCY
    amplitude_m: NonNegative = paper.EXCITATION_AMPLITUDE
    trace_csv: str | None = None
    # random vibration (kind psd): a shipped profile or a PSD file, optionally rescaled
    profile: str | None = None
    psd_csv: str | None = None
    grms_g: Positive | None = None
    kurtosis: Annotated[float, Field(ge=3, le=12, allow_inf_nan=False)] = 3.0
    axes: list[Literal["x", "y", "z"]] = Field(default_factory=lambda: ["z"])
    axis_scales: list[NonNegative] | None = None
    seed: Annotated[int, Field(ge=0)] | None = None
    sample_rate_Hz: Positive | None = None

    @field_validator("axes")
    @classmethod
    def _distinct(cls, axes):
        if not axes or len(set(axes)) < len(axes):
            raise ValueError(f"axes must name x, y or z once each, got {axes}")
        return axes


class BruiseModel(_Section):
    """A bruise regression applied after the run to every impact a fruit takes:
    ``energy-linear``, BV = a + b E (E the energy the fruit's share of the impact
    dissipated, above threshold_J; 0 below), or ``force-power``, BV = c F^n (F the
    impact's peak force in N, above threshold_N). No coefficients are built in: give
    them with their ``source``."""

    kind: Literal["energy-linear", "force-power"]
    a_mm3: Annotated[float, Field(allow_inf_nan=False)] = 0.0
    b_mm3_J: NonNegative = 0.0
    threshold_J: NonNegative = 0.0
    c_mm3: NonNegative = 0.0
    n: Positive = 1.0
    threshold_N: NonNegative = 0.0
    #: a fruit with a larger bruise counts as bruised (500 mm^3: "commercially
    #: significant bruising", Van Zeebroeck et al. 2008, Biosystems Engineering)
    significant_bruise_mm3: Positive = 500.0
    source: Annotated[str, Field(min_length=1)]

    @model_validator(mode="after")
    def _coefficients(self):
        if self.kind == "energy-linear" and not (self.b_mm3_J > 0 or self.a_mm3 > 0):
            raise ValueError("energy-linear needs b_mm3_J (or a_mm3) above 0")
        if self.kind == "force-power" and not self.c_mm3 > 0:
            raise ValueError("force-power needs c_mm3 above 0")
        return self


class DamageSection(_Section):
    bruise_model: BruiseModel | None = None


class RunSection(_Section):
    settle_s: NonNegative = 300.0
    snapshots_s: list[Positive] = Field(default_factory=lambda: list(paper.DURATIONS))
    checkpoint_every_s: Positive = 600.0
    dt_s: Positive | None = None

    @field_validator("snapshots_s")
    @classmethod
    def _increasing(cls, snapshots):
        if not snapshots or sorted(snapshots) != snapshots or len(set(snapshots)) < len(
                snapshots):
            raise ValueError(f"snapshot times must be positive and increasing, got {snapshots}")
        return snapshots


class SceneFile(_Section):
    """The schema of a scene file: every key with its unit in the name, its bounds and
    its default (the paper's value where it gives one)."""

    scene: str | None = None
    source: str = ""
    box: BoxSection = BoxSection()
    fruit: FruitSection = FruitSection()
    excitation: ExcitationSection = ExcitationSection()
    damage: DamageSection = DamageSection()
    run: RunSection = RunSection()
    assumptions: dict[str, str] = Field(default_factory=dict)


_KNOWN = {"": tuple(SceneFile.model_fields), "box": tuple(BoxSection.model_fields),
          "box.layout": tuple(Layout.model_fields), "box.wall": tuple(BoxWall.model_fields),
          "fruit": tuple(FruitSection.model_fields),
          "excitation": tuple(ExcitationSection.model_fields),
          "damage": tuple(DamageSection.model_fields),
          "damage.bruise_model": tuple(BruiseModel.model_fields),
          "run": tuple(RunSection.model_fields)}


@dataclass
class BoxConfig:
    """A box scene in SI, read from a scene file (:func:`load_scene`; the defaults are
    those of :class:`SceneFile`). Callers may change the run's fields (snapshots,
    settle, material, diameters) before a run."""

    columns: int
    rows: int
    layers: int
    wall_kn: float
    wall_cn: float
    wall_mu: float
    wall_density: float
    diameter_mean: float
    diameter_cv: float
    diameters: str
    material: str
    excitation: str
    frequency: float
    amplitude: float
    trace_csv: str | None
    settle: float
    snapshots: list
    checkpoint_every: float
    name: str = "box"
    assumptions: dict = field(default_factory=dict)
    source: str = ""
    #: a psd excitation: profile name or PSD file, Grms rescale [g], kurtosis, scales of
    #: the x, y, z accelerations, seed (None: the run's), sample rate [Hz] (None: auto)
    profile: str | None = None
    psd_csv: str | None = None
    grms_g: float | None = None
    kurtosis: float = 3.0
    axis_scales: tuple = (0.0, 0.0, 1.0)
    excitation_seed: int | None = None
    sample_rate: float | None = None
    poisson_ratio: float = 0.49
    packing: str = "columns"
    packed_overlap_share: float = 1e-3
    ks_over_kn: float | None = None
    cs_over_cn: float | None = None
    #: the time step [s] (None: automatic; a run's ``dt`` argument wins)
    dt: float | None = None
    #: the bruise model (BruiseModel's fields) or None
    bruise_model: dict | None = None

    @classmethod
    def from_file(cls, scene, name):
        b, f, e, r = scene.box, scene.fruit, scene.excitation, scene.run
        return cls(columns=b.layout.columns, rows=b.layout.rows, layers=b.layout.layers,
                   wall_kn=b.wall.kn_N_m, wall_cn=b.wall.cn_N_s_m, wall_mu=b.wall.mu,
                   wall_density=b.wall.density_kg_m3, diameter_mean=f.diameter_mean_m,
                   diameter_cv=f.diameter_cv, diameters=f.diameters, material=f.material,
                   excitation=e.kind, frequency=e.frequency_Hz, amplitude=e.amplitude_m,
                   trace_csv=e.trace_csv, settle=r.settle_s,
                   snapshots=[float(t) for t in r.snapshots_s],
                   checkpoint_every=r.checkpoint_every_s, name=scene.scene or name,
                   assumptions=dict(scene.assumptions), source=scene.source,
                   profile=e.profile, psd_csv=e.psd_csv, grms_g=e.grms_g,
                   kurtosis=e.kurtosis, axis_scales=_axis_scales(e),
                   excitation_seed=e.seed, sample_rate=e.sample_rate_Hz,
                   poisson_ratio=f.poisson_ratio, packing=b.packing,
                   packed_overlap_share=b.packed_overlap_share, ks_over_kn=f.ks_over_kn,
                   cs_over_cn=f.cs_over_cn, dt=r.dt_s,
                   bruise_model=(scene.damage.bruise_model.model_dump()
                                 if scene.damage.bruise_model is not None else None))

    @property
    def duration(self):
        return max(self.snapshots)

    def as_dict(self):
        return asdict(self)


def _axis_scales(excitation):
    """(x, y, z) scales of the profile's rms acceleration: 1 on each named axis unless
    axis_scales says otherwise, 0 on the others."""
    scales = excitation.axis_scales or [1.0] * len(excitation.axes)
    out = [0.0, 0.0, 0.0]
    for axis, scale in zip(excitation.axes, scales, strict=False):
        out["xyz".index(axis)] = float(scale)
    return tuple(out)


def load_scene(path):
    """Read and check a scene file; InputError names the file and the key. A trace
    excitation's file is read here (relative paths from the scene file's folder), so
    that a missing or bad trace fails before any run.

    Parameters
    ----------
    path : path
        The scene file (YAML, docs/formats.md; :class:`SceneFile` is its schema, each
        key with its unit in its name: ``kn_N_m``, ``diameter_mean_m``,
        ``frequency_Hz``, ``settle_s``, ...). An empty file is the defaults.

    Returns
    -------
    BoxConfig
        The scene in SI: the layout, the box wall's kn [N/m], cn [N s/m], mu [1] and
        density [kg/m^3], the fruit diameter [m], the excitation's frequency [Hz] and
        amplitude [m], the settling time, snapshots and checkpoint interval [s], the
        step [s] (None: automatic); named after ``scene``, else the file's stem.

    Raises
    ------
    InputError
        The file cannot be read, is not a YAML mapping, breaks the schema (an unknown
        key, a value out of its bounds), or its excitation's files are missing or bad.
    """
    path = Path(path)
    doc = read_yaml(path, "scene")
    if doc is None:
        doc = {}
    if not isinstance(doc, dict):
        raise InputError("expected a YAML mapping", file=path)
    try:
        scene = SceneFile.model_validate(doc)
    except ValidationError as exc:
        raise input_error(exc, path, known=_KNOWN) from None
    config = BoxConfig.from_file(scene, path.stem)
    excitation_of(config).check(config, scene.excitation, path)
    return config


def scene_config(scene_file=None, *, snapshots=None, settle=None, material=None,
                 diameters=None):
    """The :class:`BoxConfig` of ``scene_file`` (None: the shipped
    ``data/scenes/pinto2018.yaml``) with, where given, its ``run.snapshots_s`` replaced
    by ``snapshots`` (a list of times [s]), its ``run.settle_s`` by ``settle`` [s], its
    ``fruit.material`` by ``material`` and its ``fruit.diameters`` by ``diameters``;
    InputError names the argument.

    Parameters
    ----------
    scene_file : path, optional
        The scene file (:func:`load_scene`); the shipped pinto2018.yaml by default.
    snapshots : list of float, optional
        The snapshot times [s] after settling (run.snapshots_s); the last is the
        vibration's duration.
    settle : float, optional
        The settling time under gravity before the vibration [s] (run.settle_s), >= 0.
    material : str, optional
        ``"single"`` or ``"per-fruit"`` (fruit.material).
    diameters : str, optional
        ``"fixed"`` or ``"sampled"`` (fruit.diameters).

    Returns
    -------
    BoxConfig
        The scene in SI with those fields replaced.

    Raises
    ------
    InputError
        The scene file is bad (:func:`load_scene`), or ``settle`` is negative.
    """
    config = load_scene(default_scene() if scene_file is None else scene_file)
    if snapshots:
        config.snapshots = list(snapshots)
    if settle is not None:
        if settle < 0:
            raise InputError(f"`settle` must be >= 0, got {settle!r}", argument="settle")
        config.settle = settle
    if material:
        config.material = material
    if diameters:
        config.diameters = diameters
    return config
