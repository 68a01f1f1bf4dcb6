"""The box's excitations, one record per kind, looked up by the scene's
``excitation.kind``: what a scene file must give for it (checked when the scene is
read), how it moves the box's walls, what summary.json says of it, whether the run's
step must follow its samples, its inputs for the sensitivity analysis, and the words a
report uses for it.

The kinds: ``sine`` (the paper's table: a vertical sine), ``trace`` (a recorded table
acceleration, integrated twice and repeated), ``psd`` (random vibration of an
acceleration PSD profile, synthesized in seeded frames and streamed to the walls) and
``none`` (the box at rest). A new kind is a subclass of :class:`Excitation` in
:data:`EXCITATIONS` and its keys in box/scene.py's ``ExcitationSection``.

The records read a scene's ``BoxConfig`` by its fields (they import nothing of
box/scene.py, which calls :meth:`Excitation.check` when it reads a scene file).
"""

from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType

import numpy as np
import pandas as pd

from peachcal.errors import InputError
from peachcal.lab.load import read_table
from peachcal.transport.profiles import named_profile, read_psd_file, sine_grms_g
from peachcal.transport.synthesis import AXES, ExcitationStream, default_sample_rate, survey
from peachcal.units import G0

__all__ = ["EXCITATIONS", "MIN_SAMPLES_PER_PERIOD", "Excitation", "ExcitationRecord",
           "excitation_of", "excitation_stream", "psd_profile", "read_acceleration_trace"]

#: a psd excitation's sample rate against its highest frequency, at least (2.56, the
#: vibration controllers' usual ratio, keeps it clear of the Nyquist frequency)
MIN_SAMPLES_PER_PERIOD = 2.56


@dataclass(frozen=True, slots=True)
class ExcitationRecord:
    """The table acceleration a random-vibration (``psd``) run had, read back from the
    stream that drove it (transport.synthesis.survey), from the end of the ramp to the
    end of the run: ``fs`` the sample rate [Hz], ``axes`` the names of the shaking axes,
    ``blocks`` the record as survey read it, ((first sample, (len(axes), count) float32
    accelerations [m/s^2]), ...), and ``psd`` excitation_psd.csv's table (None when the
    record is too short for a Welch estimate)."""

    fs: float
    axes: tuple
    blocks: tuple
    psd: pd.DataFrame | None


class Excitation:
    """An excitation kind; the base is the box at rest."""

    kind = "none"
    #: its sensitivity inputs: {input: (the BoxConfig field it sets, meaning)}
    inputs = MappingProxyType({})
    #: whether a run's step must be its sample period (box.run.check_stream_step)
    streamed = False

    def check(self, config, section, path):
        """Check (and complete: paths relative to the scene file's folder) the scene's
        ``config`` for this kind; ``section`` the scene file's excitation section, ``path``
        the scene file. InputError names the file and the key."""

    def wall_motion(self, config, seed):
        """The keywords of dem.scene.Wall that move the box's walls (none: fixed)."""
        return {}

    def summary(self, config, seed, keep):
        """summary.json's ``excitation`` block and the record of what the table did
        (None here; ``keep``: whether the record is wanted)."""
        return {"kind": self.kind}, None

    def nominal(self, config):
        """{input: value} of its sensitivity inputs in ``config``."""
        return {name: getattr(config, field) for name, (field, _) in self.inputs.items()}

    def describe(self, block):
        """How a report says what moved the box, from its summary block."""
        return "without excitation"


class Sine(Excitation):
    """The paper's table: displacement amplitude sin(2 pi f t), vertical."""

    kind = "sine"
    inputs = MappingProxyType({"amplitude": ("amplitude", "excitation amplitude [m]"),
                               "frequency": ("frequency", "excitation frequency [Hz]")})

    def check(self, config, section, path):
        if config.amplitude > 0 and not config.frequency > 0:
            raise InputError("a sine excitation needs a positive frequency", file=path,
                             key="excitation.frequency_Hz")

    def wall_motion(self, config, seed):
        if not config.amplitude > 0:
            return {}
        return {"kind": "sine", "amplitude": (0.0, 0.0, config.amplitude),
                "frequency": config.frequency}

    def summary(self, config, seed, keep):
        return {"kind": "sine", "frequency_Hz": config.frequency,
                "amplitude_m": config.amplitude,
                "grms_g": sine_grms_g(config.amplitude, config.frequency)}, None

    def describe(self, block):
        return f"at {block['frequency_Hz']:g} Hz, {block['amplitude_m'] * 1e3:g} mm"


class Trace(Excitation):
    """A recorded vertical table acceleration (``trace_csv``: time_s, accel_m_s2),
    integrated twice and repeated with the period of its span."""

    kind = "trace"

    def check(self, config, section, path):
        if config.trace_csv is None:
            raise InputError("a trace excitation needs trace_csv", file=path,
                             key="excitation.trace_csv")
        trace = Path(config.trace_csv)
        config.trace_csv = str(trace if trace.is_absolute() else (Path(path).parent / trace))
        read_acceleration_trace(config.trace_csv)

    def wall_motion(self, config, seed):
        t, x = read_acceleration_trace(config.trace_csv)
        return {"kind": "trace", "times": t,
                "values": np.column_stack([np.zeros_like(x), np.zeros_like(x), x])}

    def describe(self, block):
        return "driven by the recorded table acceleration"


class RandomVibration(Excitation):
    """Random vibration of an acceleration PSD (a shipped profile or a ``psd_csv``),
    optionally rescaled to ``grms_g``, on the named axes, streamed to the walls at its
    sample rate."""

    kind = "psd"
    inputs = MappingProxyType(
        {"grms": ("grms_g", "excitation level of a random-vibration profile [g rms]")})
    streamed = True

    def check(self, config, section, path):
        if (config.profile is None) == (config.psd_csv is None):
            raise InputError("a psd excitation needs one of profile (a shipped profile) or "
                             "psd_csv (frequency_Hz, psd_g2_Hz)", file=path,
                             key="excitation.profile")
        if section.axis_scales is not None and len(section.axis_scales) != len(section.axes):
            raise InputError(f"axis_scales needs one scale per axis of {section.axes}",
                             file=path, key="excitation.axis_scales")
        if config.psd_csv is not None:
            psd = Path(config.psd_csv)
            config.psd_csv = str(psd if psd.is_absolute() else (Path(path).parent / psd))
        try:
            profile = psd_profile(config)
        except InputError as exc:
            if exc.file is None:
                exc.file = path
            raise
        lowest = MIN_SAMPLES_PER_PERIOD * profile.band[1]
        if config.sample_rate is not None and config.sample_rate < lowest:
            raise InputError(f"sample_rate_Hz {config.sample_rate:g} is too low for the "
                             f"profile's {profile.band[1]:g} Hz: at least "
                             f"{MIN_SAMPLES_PER_PERIOD:g} samples per period ({lowest:g} Hz)",
                             file=path, key="excitation.sample_rate_Hz")

    def wall_motion(self, config, seed):
        stream = excitation_stream(config, seed)
        return {"kind": "stream", "frequency": stream.fs, "feed": stream.displacement}

    def nominal(self, config):
        return {"grms": psd_profile(config).grms_g()}

    def summary(self, config, seed, keep):
        """The block, and the record of the accelerations the table had (time_s and
        accel_<axis>_m_s2 at the sample rate, the blocks of excitation.parquet) with their
        Welch PSD against the profile (excitation_psd.csv), read back from the stream that
        drove the run (transport.synthesis.survey): an :class:`ExcitationRecord`, or None
        when not ``keep``."""
        stream = excitation_stream(config, seed)
        moving = [a for a in range(3) if stream.scales[a] > 0]
        blocks = []

        def write(start, accel):
            blocks.append((int(start), np.ascontiguousarray(accel[:, moving].T,
                                                            dtype=np.float32)))

        check = survey(stream, config.duration, writer=write if keep else None)
        block = {"kind": "psd", **stream.describe(),
                 "target_grms_g": float(np.sqrt(stream.profile.variance()) / G0),
                 "published_grms_g": stream.profile.published_grms_g,
                 "record_s": check["record_s"], "welch_segment_s": check["welch_segment_s"],
                 "checked_band_Hz": check.get("checked_band_Hz"),
                 "welch_segments": check["welch_segments"],
                 "axes": {axis: {k: v for k, v in values.items() if k != "psd_g2_Hz"}
                          for axis, values in check["axes"].items()},
                 "files": ["excitation.parquet"]}
        psd = None
        if "frequency_Hz" in check:
            table = {"frequency_Hz": check["frequency_Hz"]}
            for axis, values in check["axes"].items():
                scale = stream.scales[AXES.index(axis)] ** 2
                table[f"target_{axis}_psd_g2_Hz"] = check["target_g2_Hz"] * scale
                table[f"{axis}_psd_g2_Hz"] = values["psd_g2_Hz"]
            psd = pd.DataFrame(table)
            block["files"].append("excitation_psd.csv")
        record = None if not keep else ExcitationRecord(
            fs=stream.fs, axes=tuple(AXES[a] for a in moving), blocks=tuple(blocks), psd=psd)
        return block, record

    def describe(self, block):
        return (f"of random vibration ({block.get('profile', 'a PSD profile')}, "
                f"{block['target_grms_g']:.2f} Grms)")


#: the kinds, by name
EXCITATIONS = {kind.kind: kind for kind in (Excitation(), Sine(), Trace(), RandomVibration())}


def excitation_of(config):
    """The :class:`Excitation` of a scene's ``config`` (box.scene.BoxConfig)."""
    return EXCITATIONS[config.excitation]


def psd_profile(config):
    """The acceleration PSD of a psd excitation (transport.profiles.Profile), rescaled to
    its grms_g when given; InputError names the key."""
    profile = (named_profile(config.profile) if config.profile is not None
               else read_psd_file(config.psd_csv))
    return profile.scaled_to(config.grms_g) if config.grms_g is not None else profile


def excitation_stream(config, seed):
    """The table's random vibration of a psd scene (transport.synthesis.ExcitationStream),
    seeded by the scene's excitation seed, else by the run's ``seed``."""
    profile = psd_profile(config)
    rate = config.sample_rate or default_sample_rate(profile)
    return ExcitationStream(profile, sample_rate=rate, scales=config.axis_scales,
                            kurtosis=config.kurtosis,
                            seed=config.excitation_seed if config.excitation_seed is not None
                            else seed)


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
