"""Lab records in SI, validated on construction.

A record is what a reader made of one input file: arrays in SI plus the file's
metadata and checksum for provenance. Fits take records, never raw files.
"""

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from peachcal.errors import InputError

__all__ = ["CreepTest", "FrictionTest"]


@dataclass(frozen=True, slots=True, eq=False)
class CreepTest:
    """One creep test on a specimen.

    t : time [s], strictly increasing; the load of a step test is applied at t = 0
    x : displacement of the platen [m], positive in compression
    force : load acting at each sample [N]
    step_load : True when the load was declared as a step (``# force_N:``),
        False when ``force`` is the measured per-row history

    Protocol segments (docs/formats.md, "Protocols"): ``baseline`` (unloaded samples
    before the first loaded one), ``loaded`` (force > 0) and ``recovery`` (unloaded
    samples after the last loaded one), as boolean masks over the samples.

    A declared step lands at t = 0, so a sample *at* t = 0 is ambiguous: recorded just
    before the load or just after it. ``zero_sample`` is its index (None without one);
    the fit takes it on the side of the jump it lies nearer (the baseline level, 0 or
    the offset, or the loaded response F*J(0+)); every sample at t > 0 is step response.

    In a force history whose first loaded sample follows an unloaded one and carries
    the load as a step (at least half the hold load), the load landed somewhere
    between those two samples: ``onset_window`` is that interval, and the fit locates
    the onset in it (the ``onset`` extra term of lab/fit.py).
    """

    t: np.ndarray
    x: np.ndarray
    force: np.ndarray
    step_load: bool
    source: Path
    sha256: str
    metadata: dict = field(default_factory=dict)
    specimen_height: float | None = None
    specimen_diameter: float | None = None

    def __post_init__(self):
        n = len(self.t)
        if not (len(self.x) == len(self.force) == n):
            raise InputError("time, displacement and force differ in length", file=self.source)
        bad = np.flatnonzero(np.diff(self.t) <= 0)
        if bad.size:
            raise InputError(
                f"time must increase strictly (t = {self.t[bad[0] + 1]:g} s follows "
                f"t = {self.t[bad[0]]:g} s at data row {bad[0] + 2})",
                file=self.source,
                key="time",
            )
        if not np.any(self.force > 0):
            raise InputError("no row carries a positive load", file=self.source, key="force_N")

    @property
    def sample_id(self):
        return str(self.metadata.get("sample_id", self.source.stem))

    @property
    def loaded(self):
        """Mask of the samples under load."""
        return self.force > 0

    @property
    def onset_index(self):
        """Index of the first loaded sample."""
        return int(np.flatnonzero(self.loaded)[0])

    @property
    def baseline(self):
        """Mask of the unloaded samples before the load (none in a step file)."""
        return np.arange(len(self.t)) < self.onset_index

    @property
    def recovery(self):
        """Mask of the unloaded samples after the last loaded one (after unloading)."""
        last = int(np.flatnonzero(self.loaded)[-1])
        return (np.arange(len(self.t)) > last) & ~self.loaded

    @property
    def segments(self):
        """``{"baseline", "loaded", "recovery"}`` -> mask of the samples."""
        return {"baseline": self.baseline, "loaded": self.loaded, "recovery": self.recovery}

    @property
    def zero_sample(self):
        """Index of the sample at t = 0 of a declared step (ambiguous: before or after
        the jump), or None."""
        if self.step_load and self.t[0] == 0.0:
            return 0
        return None

    @property
    def onset_window(self):
        """``(t_before, t_after)`` [s]: the last unloaded and the first loaded sample of
        a force history whose load lands between them as a step (the first loaded sample
        carries at least half the hold load); None otherwise (a step file, a load
        present from the first sample, or a load that ramps up over several samples)."""
        i = self.onset_index
        if self.step_load or i == 0 or self.force[i] < 0.5 * self.nominal_force:
            return None
        return float(self.t[i - 1]), float(self.t[i])

    @property
    def load_duration(self):
        """Time from the first to the last loaded sample [s] (from t = 0 for a step)."""
        t_on = self.t[self.loaded]
        start = 0.0 if self.step_load else t_on[0]
        return float(t_on[-1] - start)

    @property
    def nominal_force(self):
        """The hold load [N]: the step value, or the median of the loaded samples."""
        return float(np.median(self.force[self.loaded]))

    @property
    def area(self):
        """Specimen cross-section [m^2], or None without a diameter."""
        if self.specimen_diameter is None:
            return None
        return float(np.pi * self.specimen_diameter**2 / 4)


@dataclass(frozen=True, slots=True, eq=False)
class FrictionTest:
    """A shear-box friction test: normal force N [N] and shear force F [N] per trial.

    ``shear`` is already net of the tare (the force that moves the empty frame).
    """

    normal: np.ndarray
    shear: np.ndarray
    source: Path
    sha256: str
    from_masses: bool
    tare: float = 0.0
    g: float = 9.80665
    metadata: dict = field(default_factory=dict)

    def __post_init__(self):
        if len(self.normal) != len(self.shear):
            raise InputError("normal and shear columns differ in length", file=self.source)
        if len(self.normal) < 2:
            raise InputError(
                f"{len(self.normal)} trial(s): a friction fit needs at least 2",
                file=self.source,
            )
