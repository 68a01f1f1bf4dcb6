"""Detection power of the creep diagnosis: how often it names an effect of known size on
seeded synthetic replicates, by effect size, noise and test length (the figures of
benchmarks/bench_detection.py)."""

import warnings

import pandas as pd

from peachcal import paper
from peachcal.lab.diagnose import combined_model, diagnose_creep
from peachcal.lab.synthetic import creep_test

__all__ = ["flow_detection_power"]


def flow_detection_power(flow_shares, durations, noises, *, replicates=20, rate=10.0,
                         k=paper.K, b=paper.B, force=paper.SPECIMEN_FORCE, seed=0):
    """How often the diagnosis names viscous-flow, by effect size, noise and test length.

    The truth is a Burgers specimen (k, b and a flow dashpot b_flow) under a declared
    step load, sampled at ``rate`` Hz with white noise, without baseline or recovery
    (the shipped files' form). Effect size: the flow over 300 s as a share of the KV
    creep F/k (``flow_shares``), so b_flow = 300 k / share whatever the test length;
    ``durations`` [s], ``noises`` [m]. Returns a DataFrame with one row per cell:
    flow_share, duration_s, noise_m, flow_at_end_m, named (share of replicates with
    viscous-flow named), named_or_ambiguous, other (another effect or unexplained
    named), replicates."""
    flow_model, _ = combined_model(["viscous-flow"])
    rows = []
    for share in flow_shares:
        b_flow = 300.0 * k / share if share > 0 else None
        for duration in durations:
            for noise in noises:
                named = ambiguous = other = 0
                for r in range(replicates):
                    truth = {"k": k, "b": b} | ({"b_flow": b_flow} if b_flow else {})
                    test = creep_test(truth, model=flow_model if b_flow else "kv",
                                      duration=duration, rate=rate, noise=noise,
                                      force=force, seed=seed + r)
                    with warnings.catch_warnings():
                        warnings.simplefilter("ignore")
                        diagnosis, _ = diagnose_creep(test)
                    effects = diagnosis["effects"]
                    named += effects == ["viscous-flow"]
                    ambiguous += ("viscous-flow" in effects
                                  or "viscous-flow" in diagnosis.get("ambiguous_with", []))
                    other += bool(effects) and effects != ["viscous-flow"]
                rows.append({"flow_share": share, "duration_s": duration, "noise_m": noise,
                             "flow_at_end_m": 0.0 if not b_flow else force * duration / b_flow,
                             "named": named / replicates,
                             "named_or_ambiguous": ambiguous / replicates,
                             "other": other / replicates, "replicates": replicates})
    return pd.DataFrame(rows)
