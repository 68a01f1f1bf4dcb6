"""Random-vibration excitation: the shipped truck profiles, the streamed
synthesis (Grms, Welch PSD, kurtosis, frames joined without a seam), the DEM's stream
walls, and a box run on a truck profile."""

import itertools
import math
from dataclasses import replace

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest

from peachcal.box.run import run_box
from peachcal.box.scene import load_scene
from peachcal.dem import scene as dem_scene
from peachcal.dem.contact import Material
from peachcal.dem.run import Simulation
from peachcal.dem.scene import Scene, Wall
from peachcal.errors import InputError
from peachcal.transport.profiles import PROFILES, named_profile, read_psd_file
from peachcal.transport.synthesis import ExcitationStream, default_sample_rate, survey
from peachcal.units import G0
from tests.population import calibrated_population


@pytest.mark.parametrize("name", sorted(PROFILES))
def test_truck_profiles_integrate_to_their_published_grms(name):
    profile = named_profile(name)
    # the exact log-log integral against a fine numerical one
    f = np.geomspace(*profile.band, 200001)
    numeric = math.sqrt(np.trapezoid(profile.at(f), f)) / G0
    assert profile.grms_g() == pytest.approx(numeric, rel=1e-6)
    # the published levels are given to two digits
    assert profile.grms_g() == pytest.approx(profile.published_grms_g, abs=0.006)
    assert profile.scaled_to(0.4).grms_g() == pytest.approx(0.4, rel=1e-12)


@pytest.mark.parametrize(("rows", "row", "fragment"), [
    ("1, 0.01\n1, 0.02\n", 3, "increase"),
    ("1, 0.01\n2, -0.02\n", 3, "positive"),
    ("0, 0.01\n2, 0.02\n", 2, "not positive"),
])
def test_bad_psd_files_name_the_row(write, rows, row, fragment):
    path = write("psd.csv", "frequency_Hz, psd_g2_Hz\n" + rows)
    with pytest.raises(InputError) as info:
        read_psd_file(path)
    assert info.value.row == row and fragment in info.value.reason


@pytest.mark.parametrize("header", ["frequency_Hz, psd_Hz", "frequency_s, psd_g2_Hz",
                                    "frequency_Hz, psd_g"])
def test_psd_file_takes_only_psd_and_frequency_units(write, header):
    with pytest.raises(InputError) as info:
        read_psd_file(write("psd.csv", header + "\n1, 0.01\n2, 0.02\n"))
    assert info.value.key in header and "expected" in info.value.reason


def test_psd_file_reads_g2_per_hz_into_si(write):
    profile = read_psd_file(write("psd.csv", "frequency_Hz, psd_g2_Hz\n2, 0.01\n50, 0.01\n"))
    assert profile.psd[0] == pytest.approx(0.01 * G0**2)
    assert profile.grms_g() == pytest.approx(math.sqrt(0.01 * 48), rel=1e-12)


@pytest.fixture(scope="module")
def level_2():
    return named_profile("astm-d4169-truck-2")


def test_level_2_trip_meets_its_profile(level_2):
    """The profile as the standard states it: Grms within 5 % of 0.52 g, PSD within 3 dB
    over the band, for a 2 h trip synthesized in frames; the stream holds a few frames, not
    the trip."""
    stream = ExcitationStream(level_2, sample_rate=default_sample_rate(level_2), seed=7)
    check = survey(stream, 7200.0)
    z = check["axes"]["z"]
    assert z["grms_g"] == pytest.approx(0.52, rel=0.05)
    assert z["grms_g"] == pytest.approx(level_2.grms_g(), rel=0.01)
    assert z["psd_max_deviation_dB"] < 1.0
    assert check["checked_band_Hz"][0] <= 1.5 and check["checked_band_Hz"][1] >= 199.5
    assert z["kurtosis"] == pytest.approx(3.0, abs=0.05)
    assert len(stream._cache) <= 4


def test_kurtosis_is_controlled(level_2):
    stream = ExcitationStream(level_2, sample_rate=1024.0, seed=3, kurtosis=5.0)
    z = survey(stream, 1800.0)["axes"]["z"]
    assert z["kurtosis"] == pytest.approx(5.0, abs=0.4)
    assert z["grms_g"] == pytest.approx(level_2.grms_g(), rel=0.03)


def test_stream_is_the_same_whatever_the_windows(level_2):
    stream = ExcitationStream(level_2, sample_rate=512.0, seed=11, frame=8.0, overlap=1.0)
    whole = stream.displacement(0, 40 * 512)
    fresh = ExcitationStream(level_2, sample_rate=512.0, seed=11, frame=8.0, overlap=1.0)
    cuts = [0, 1, 700, 3584, 3585, 9000, 40 * 512]
    pieces = [fresh.displacement(a, b - a) for a, b in itertools.pairwise(cuts)]
    np.testing.assert_allclose(np.concatenate(pieces), whole, rtol=0, atol=1e-15)
    # from rest, and no seam where frames join: the second difference stays bounded
    assert np.all(whole[0] == 0.0)
    accel = stream.acceleration(1, len(whole) - 2)[:, 2]
    seams = [j * stream.hop + i for j in range(1, 5) for i in range(stream.m)]
    assert np.max(np.abs(accel[seams])) < 6 * np.std(accel)
    other = ExcitationStream(level_2, sample_rate=512.0, seed=12, frame=8.0, overlap=1.0)
    assert not np.allclose(other.displacement(0, 2048), whole[:2048])


def test_axes_are_independent_and_scaled(level_2):
    stream = ExcitationStream(level_2, sample_rate=1024.0, seed=5, scales=(0.5, 0.0, 1.0))
    axes = survey(stream, 600.0)["axes"]
    assert set(axes) == {"x", "z"}
    assert axes["x"]["grms_g"] == pytest.approx(0.5 * axes["z"]["grms_g"], rel=0.05)
    accel = stream.acceleration(4096, 200000)
    assert abs(np.corrcoef(accel[:, 0], accel[:, 2])[0, 1]) < 0.02


def _plate_scene(motion):
    fruit = Material(kn=1044.0, cn=38750.0, density=1032.0)
    return Scene(materials=[fruit], positions=[[0.0, 0.0, 0.03]], radii=0.03,
                 sphere_material=0, walls=[Wall((0, 0, 0), (0, 0, 1), 0, **motion)])


def test_stream_wall_moves_as_the_trace_of_its_samples(monkeypatch):
    """A stream wall refilled in short windows follows the same piecewise-linear motion
    as a trace wall holding all of its samples."""
    monkeypatch.setattr(dem_scene, "STREAM_WINDOW", 65)
    fs = 256.0
    t = np.arange(0, 6.0 + 1e-9, 1 / fs)
    x = 2e-3 * np.sin(2 * math.pi * 9.0 * t) * np.minimum(t, 1.0)
    values = np.column_stack([np.zeros_like(x), np.zeros_like(x), x])

    def feed(start, count):
        out = np.zeros((count, 3))
        stop = min(start + count, len(values))
        out[: stop - start] = values[start:stop]
        return out

    runs = {}
    for kind, motion in (("trace", {"kind": "trace", "times": t, "values": values}),
                         ("stream", {"kind": "stream", "frequency": fs, "feed": feed})):
        sim = Simulation(_plate_scene(motion), dt=1 / 1024)
        sim.run_until(5.0, chunk_steps=300)
        runs[kind] = sim.packed
    np.testing.assert_allclose(runs["stream"].pos, runs["trace"].pos, rtol=1e-13)
    np.testing.assert_allclose(runs["stream"].fprev, runs["trace"].fprev, rtol=1e-12,
                               atol=1e-15)


def test_auto_dt_lands_on_the_stream_samples(level_2):
    stream = ExcitationStream(level_2, sample_rate=1024.0, seed=1)
    scene = _plate_scene({"kind": "stream", "frequency": 1024.0, "feed": stream.displacement})
    dt = scene.auto_dt()
    assert (1 / 1024) / dt == pytest.approx(round((1 / 1024) / dt), abs=1e-9)


@pytest.fixture(scope="module")
def params():
    return calibrated_population(3, 0.12)


def test_a_step_that_skips_excitation_samples_is_refused(tmp_path, params, data_dir):
    config = load_scene(data_dir / "scenes" / "truck_d4169.yaml")
    config = replace(config, settle=1.0, snapshots=[2.0], dt=1.5e-3)
    with pytest.raises(InputError) as info:
        run_box(params, config, tmp_path / "run", seed=1)
    assert info.value.key == "run.dt_s" and not (tmp_path / "run").exists()


def test_a_step_shorter_than_the_excitation_samples_is_refused(tmp_path, params, data_dir):
    # the signal is linear between its samples: at a quarter of the sample period the
    # wall's velocity would jump once every four steps, an artefact
    config = load_scene(data_dir / "scenes" / "truck_d4169.yaml")
    config = replace(config, settle=1.0, snapshots=[2.0], dt=config.dt / 4)
    with pytest.raises(InputError) as info:
        run_box(params, config, tmp_path / "run", seed=1)
    assert info.value.key == "run.dt_s" and not (tmp_path / "run").exists()
    assert "sample_rate_Hz: 4096" in str(info.value)
    # at the step's rate the same step runs
    fine = replace(config, sample_rate=4096.0, snapshots=[0.05], settle=0.05)
    summary = run_box(params, fine, tmp_path / "fine", seed=1)
    assert summary["dt_s"] == pytest.approx(1 / 4096)
    # the automatic step (a few samples' fraction for these contacts) is refused too,
    # with the step to give
    with pytest.raises(InputError) as info:
        run_box(params, replace(config, dt=None), tmp_path / "auto", seed=1)
    assert "automatic step" in str(info.value) and "run.dt_s: 0.0009765625 " in str(info.value)
    assert not (tmp_path / "auto").exists()


def test_truck_run_records_its_excitation_and_energy(tmp_path, params, data_dir):
    config = load_scene(data_dir / "scenes" / "truck_d4169.yaml")
    config = replace(config, settle=20.0, snapshots=[30.0], checkpoint_every=10.0)
    summary = run_box(params, config, tmp_path / "run", seed=4)
    excitation = summary["excitation"]
    assert excitation["kind"] == "psd" and excitation["seed"] == 4
    assert excitation["axes"]["z"]["grms_g"] == pytest.approx(0.52, rel=0.05)
    assert excitation["axes"]["z"]["psd_max_deviation_dB"] < 3.0
    record = pq.read_table(tmp_path / "run" / "excitation.parquet").to_pandas()
    assert list(record.columns) == ["time_s", "accel_z_m_s2"]
    assert record.time_s.iloc[0] == pytest.approx(2.0, abs=1e-3)
    assert record.time_s.iloc[-1] == pytest.approx(30.0, abs=1e-3)
    rms = math.sqrt(np.mean(record.accel_z_m_s2.to_numpy(float) ** 2)) / G0
    assert rms == pytest.approx(excitation["axes"]["z"]["grms_g"], rel=1e-5)
    psd = pd.read_csv(tmp_path / "run" / "excitation_psd.csv")
    assert list(psd.columns) == ["frequency_Hz", "target_z_psd_g2_Hz", "z_psd_g2_Hz"]
    energy = summary["energy"]
    # the ledger closes to ~1e-6 of the work here (2.5e-7 to 1.1e-6 across the solver's
    # tolerance, state-pass and clip-band settings: the run is chaotic); the issue asks 1 %
    assert energy["work_in_J"] > 0 and abs(energy["balance_rel"]) < 1e-5
    # the same run again gives the same numbers (the stream is a function of the seed)
    again = run_box(params, config, tmp_path / "again", seed=4)
    assert again["snapshots"] == summary["snapshots"]


@pytest.mark.parametrize(("change", "key"), [
    ("excitation:\n  kind: psd\n", "excitation.profile"),
    ("excitation:\n  kind: psd\n  profile: astm-d4169-truck-9\n", "excitation.profile"),
    ("excitation:\n  kind: psd\n  profile: astm-d4169-truck-2\n  kurtosis: 2\n",
     "excitation.kurtosis"),
    ("excitation:\n  kind: psd\n  profile: astm-d4169-truck-2\n  axes: [z, z]\n",
     "excitation.axes"),
    ("excitation:\n  kind: psd\n  profile: astm-d4169-truck-2\n  axes: [x, z]\n"
     "  axis_scales: [1]\n", "excitation.axis_scales"),
    ("excitation:\n  kind: psd\n  profile: astm-d4169-truck-2\n  sample_rate_Hz: 400\n",
     "excitation.sample_rate_Hz"),
])
def test_psd_scene_errors_name_the_key(write, change, key):
    with pytest.raises(InputError) as info:
        load_scene(write("scene.yaml", change))
    assert info.value.key == key
