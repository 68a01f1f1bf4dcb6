"""The diagnosis when nothing whitens the residual (lab/diagnose.py): an explanation that
removes the dominant share of the structure consistently is named, with what it leaves
in ``remaining``; a structure nothing reduces stays ``unexplained``; ``--model auto``
does not keep a fit whose own retardation time contradicts the test. The curves are
synthetic (seeded generators below)."""

from pathlib import Path

import numpy as np
import pytest

from peachcal.errors import PeachcalWarning
from peachcal.lab.diagnose import DOMINANT_SHARE, UNEXPLAINED, diagnose_creep, removed_shares
from peachcal.lab.fit import fit_creep
from peachcal.lab.records import CreepTest

FORCE = 2.5  # N


def broad_melt(seed=0, n=3000, duration=300.0, modes=7, eta=5e5):
    """Synthetic: a broad retardation spectrum (``modes`` KV elements of equal
    compliance, times log-spaced from 0.1 to 32 s: the test sees every rise) in series
    with a dashpot ``eta`` [N s/m], under a declared 2.5 N step, white noise of sd 0.2 um
    (seed ``seed``)."""
    rng = np.random.default_rng(seed)
    t = np.linspace(duration / n, duration, n)
    taus = np.logspace(-1.0, 1.5, modes)
    j = (np.exp(-t[None] / taus[:, None]) * -1 + 1).sum(axis=0) / (modes * 1000.0) + t / eta
    x = FORCE * j + rng.normal(0.0, 2e-7, n)
    return CreepTest(t=t, x=x, force=np.full(n, FORCE), step_load=True,
                     source=Path(f"synthetic-melt-{seed}"), sha256="")


def kv_with_hum(seed=0, n=3000, duration=300.0):
    """Synthetic: the paper's KV element (k = 1044 N/m, b = 38750 N s/m) plus a 0.5 Hz
    hum of 20 um that no creep element makes, white noise of 2 um (seed ``seed``)."""
    rng = np.random.default_rng(seed)
    t = np.linspace(duration / n, duration, n)
    x = FORCE / 1044.0 * (1 - np.exp(-t * 1044.0 / 38750.0)) \
        + 2e-5 * np.sin(2 * np.pi * 0.5 * t) + rng.normal(0.0, 2e-6, n)
    return CreepTest(t=t, x=x, force=np.full(n, FORCE), step_load=True,
                     source=Path(f"synthetic-hum-{seed}"), sha256="")


def test_a_broad_spectrum_with_flow_has_flow_named_and_what_remains_said():
    """No chain whitens a seven-mode spectrum; the Prony series with flow explains far
    more than the best chain (kv2-flow leaves 0.2 % of the KV residual, the series its
    noise): it is named by its parts and kept."""
    test = broad_melt()
    diagnosis, fit = diagnose_creep(test)
    assert diagnosis["structured"] and "viscous-flow" in diagnosis["effects"]
    assert "second-retardation" in diagnosis["effects"]
    remaining = diagnosis["remaining"]
    assert remaining["description"].startswith("a broad retardation spectrum")
    assert remaining["spectrum"]["model"] == fit.model.name == "prony-flow"
    assert fit.model.flow is not None and len(fit.model.kv_pairs) >= 3
    # far more than the rule's half of the KV residual removed
    assert 1 - remaining["share"] > DOMINANT_SHARE + 0.49 and remaining["rms_reduction"] > 100
    # the flow is the truth's within 5 % (measured -3.8 %: seven modes fitted by six)
    assert fit.parameters["b_flow"].value == pytest.approx(5e5, rel=0.05)
    base = fit_creep(test, "kv")
    overall, parts = removed_shares(test, base, fit)
    assert overall == pytest.approx(1 - remaining["share"])
    assert parts and all(share > 0.5 * overall for share in parts.values())


def test_a_structure_that_nothing_reduces_stays_unexplained():
    test = kv_with_hum()
    diagnosis, fit = diagnose_creep(test)
    assert diagnosis["structured"] and diagnosis["effects"] == [UNEXPLAINED]
    # nothing removed even a third of it: far from the rule's half
    assert diagnosis["remaining"]["share"] > 1 - DOMINANT_SHARE + 0.2
    assert diagnosis["remaining"]["description"].startswith("structure that no model")
    assert fit.model.name == "kv" and "kept" not in diagnosis


def test_auto_keeps_no_fit_whose_retardation_time_is_longer_than_the_test():
    """A melt whose flow dominates: the curve ends in a straight line and the plain KV
    fit's t_rel runs past the test (623 s in 300 s); what the diagnosis keeps has every
    time within it."""
    test = broad_melt(seed=1, n=600, eta=3e4)
    _, fit = diagnose_creep(test)
    with pytest.warns(PeachcalWarning, match="not separately identifiable"):
        base = fit_creep(test, "kv")
    assert base.parameters["t_rel"].value > 1.5 * test.load_duration
    times = [p.value for name, p in fit.parameters.items() if name.startswith("t_rel")]
    assert times and max(times) <= test.load_duration
