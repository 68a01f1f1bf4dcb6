"""The DEM's golden trajectories (tests/golden.py): the engine's end state on four
scenes, bit for bit against tests/golden/, compiled for Numba's portable target."""

import subprocess
import sys
from pathlib import Path

import numpy as np

from peachcal.dem import kernels

ROOT = Path(__file__).resolve().parents[1]
GOLDEN = ROOT / "tests" / "golden"


def test_the_engine_follows_its_golden_trajectories():
    check = subprocess.run([sys.executable, str(ROOT / "tools" / "make_golden.py"), "--check"],
                           capture_output=True, text=True, timeout=1200)
    assert check.returncode == 0, check.stdout + check.stderr


def test_the_golden_scenes_use_what_they_are_there_for():
    """The stored ends show the branches each scene is meant to take: landings, sliding
    and impacts, the series elements, the spins, the loaded platen."""
    paper = np.load(GOLDEN / "paper_box.npz")
    truck = np.load(GOLDEN / "packed_truck.npz")
    chain = np.load(GOLDEN / "four_element.npz")
    platen = np.load(GOLDEN / "creep_platen.npz")
    impacts = lambda s: int(np.sum(s["episodes"][:, kernels.EV_IMPACT] > 0))  # noqa: E731
    assert impacts(paper) >= 24 and not paper["angvel"].any()
    assert impacts(truck) > 200 and np.any(truck["shear"] != 0.0)
    assert np.any(truck["state"] == kernels.CLIPPED) or np.any(truck["state"] == kernels.SLIP)
    assert chain["dflow"].max() > 0 and chain["delta2"].max() > 0
    assert np.abs(chain["angvel"]).max() > 0 and impacts(chain) > 0
    assert platen["w_s"][1] > 0 and platen["dflow"].max() > 0 and platen["delta2"].max() > 0
    for state in (paper, truck, chain, platen):
        assert state["counters"][0] >= 1500
