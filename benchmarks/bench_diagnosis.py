"""How often the creep diagnosis names the right effects: a confusion matrix over every
single effect of the catalogue and every pair, at two noise levels (white, and AR(1)
with phi = 0.8 at the same marginal sd), for three protocols (a declared step; an
unloaded baseline then a step, in a force column; creep–recovery: baseline, load,
unload), with seeded replicates per cell.

    python benchmarks/bench_diagnosis.py [--replicates 50] [--workers N] [--json FILE]

Printed per cell: the share of replicates whose `effects` are exactly the truth
(named), the share where the truth is named or reported in `indistinguishable_with`
(named or indistinguishable: the protocol cannot tell), and the share naming anything
else. Then the recall per effect, the precision per effect (of the curves in which an
effect is named, the share whose truth holds it), the false-alarm rate on clean KV
curves (target <= 1 %) and the time per diagnosis. All curves are synthetic (this
file's generator, seeds 0..replicates-1 per cell); their sizes are fruit-like (the
paper's k = 1044 N/m, b = 38750 N s/m, 2.5 N; 300 s under load at 10 Hz; sensor noise
sd 2 um). Rates and times are printed, never asserted (tests/test_36_* assert rates
with margins on fewer replicates).
"""

import argparse
import itertools
import json
import os
import time
import warnings
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from peachcal import paper
from peachcal.lab.creep import CreepModel, ParameterSpec, creep_response
from peachcal.lab.diagnose import diagnose_creep
from peachcal.lab.records import CreepTest
from peachcal.lab.synthetic import load_history

K, B, F = paper.K, paper.B, paper.SPECIMEN_FORCE
RATE, HOLD, BASELINE, RECOVERY = 10.0, 300.0, 30.0, 300.0
NOISE = 2e-6
PHI = 0.8
#: the size of each effect in its truth
SIZES = {"instantaneous-elasticity": {"k_inst": 5 * K},
         "viscous-flow": {"b_flow": HOLD * K / 0.10},  # flow over the hold: 10 % of F/k
         "second-retardation": {"k2": 3 * K, "b2": 3 * K * 150.0},
         "load-ramp": {"ramp": 10.0},
         "baseline-offset": {"offset": 5e-5},
         "sensor-drift": {"drift": 5e-5 / HOLD}}
EFFECTS = tuple(SIZES)
PROTOCOLS = ("declared-step", "baseline-step", "creep-recovery")


def _spec(name):
    return ParameterSpec(name, "", "", "")


def truth_model(effects):
    """The constitutive chain of a truth: KV plus the material effects it holds."""
    fitted = [_spec("k"), _spec("b")]
    pairs = [("k", "b")]
    instant = flow = None
    if "instantaneous-elasticity" in effects:
        fitted.append(_spec("k_inst"))
        instant = "k_inst"
    if "viscous-flow" in effects:
        fitted.append(_spec("b_flow"))
        flow = "b_flow"
    if "second-retardation" in effects:
        fitted += [_spec("k2"), _spec("b2")]
        pairs.append(("k2", "b2"))
    return CreepModel("truth", "", tuple(fitted), kv_pairs=tuple(pairs), instant=instant,
                      flow=flow)


def ar1(n, phi, sd, rng):
    """AR(1) noise of marginal sd ``sd``: e_i = phi e_{i-1} + sqrt(1 - phi^2) sd z_i."""
    z = rng.normal(0.0, sd, n)
    if phi == 0:
        return z
    e = np.empty(n)
    e[0] = z[0]
    c = np.sqrt(1 - phi**2)
    for i in range(1, n):
        e[i] = phi * e[i - 1] + c * z[i]
    return e


def synthetic_test(effects, protocol, phi, seed):
    """A creep test of known truth: KV plus ``effects``, under ``protocol``."""
    rng = np.random.default_rng(seed)
    p = {"k": K, "b": B}
    for effect in effects:
        p.update({k: v for k, v in SIZES[effect].items()
                  if k not in ("ramp", "offset", "drift")})
    start = 0.0 if protocol == "declared-step" else -BASELINE
    end = HOLD + (RECOVERY if protocol == "creep-recovery" else 0.0)
    t = np.round(np.arange(start, end + 0.5 / RATE, 1 / RATE) * RATE) / RATE
    ramp = SIZES["load-ramp"]["ramp"] if "load-ramp" in effects else 0.0
    unload = HOLD if protocol == "creep-recovery" else None
    force = load_history(t, F, ramp=ramp, unload_at=unload)
    x = creep_response(truth_model(effects), p, t, force, False)
    if "baseline-offset" in effects:
        x = x + SIZES["baseline-offset"]["offset"]
    if "sensor-drift" in effects:
        x = x + SIZES["sensor-drift"]["drift"] * (t - t[0])
    x = x + ar1(t.size, phi, NOISE, rng)
    step = protocol == "declared-step"
    recorded = np.full_like(t, F) if step else force
    return CreepTest(t=t, x=x, force=recorded, step_load=step, source=Path("synthetic.csv"),
                     sha256="synthetic", metadata={"source": "synthetic", "seed": seed})


def truths(protocol):
    """Clean KV, every single effect and every pair the protocol can carry."""
    usable = [e for e in EFFECTS if protocol == "declared-step" or e != "load-ramp"]
    return [(), *((e,) for e in usable), *itertools.combinations(usable, 2)]


def run_cell(args):
    effects, protocol, phi, replicates = args
    named = either = other = 0
    counts = {}
    start = time.perf_counter()
    for seed in range(replicates):
        test = synthetic_test(effects, protocol, phi, seed)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            diagnosis, _ = diagnose_creep(test)
        found = set(diagnosis.get("effects") or [])
        twins = [set(t.get("effects") or []) for t in
                 diagnosis.get("indistinguishable_with") or []]
        truth = set(effects)
        named += found == truth
        either += found == truth or truth in twins
        other += bool(found) and found != truth and truth not in twins
        for name in found:
            counts[name] = counts.get(name, 0) + 1
    return {"effects": list(effects), "protocol": protocol, "phi": phi,
            "replicates": replicates, "named": named / replicates,
            "named_or_indistinguishable": either / replicates, "other": other / replicates,
            "named_counts": counts,
            "seconds_per_diagnosis": (time.perf_counter() - start) / replicates}


def summarise(cells):
    recall, precision = {}, {}
    for effect in EFFECTS:
        hits = [c for c in cells if effect in c["effects"]]
        recall[effect] = float(np.mean([c["named_or_indistinguishable"] for c in hits]))
        named = sum(c["named_counts"].get(effect, 0) for c in cells)
        right = sum(c["named_counts"].get(effect, 0) for c in hits)
        precision[effect] = right / named if named else None
    clean = [c for c in cells if not c["effects"]]
    false_alarm = {f"{c['protocol']}, phi {c['phi']:g}": c["other"] for c in clean}
    return {"recall": recall, "precision": precision, "false_alarm": false_alarm,
            "seconds_per_diagnosis": float(np.mean([c["seconds_per_diagnosis"]
                                                    for c in cells]))}


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--replicates", type=int, default=50)
    parser.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    parser.add_argument("--json", type=Path, help="also write the cells and the summary")
    args = parser.parse_args()
    jobs = [(effects, protocol, phi, args.replicates) for protocol in PROTOCOLS
            for phi in (0.0, PHI) for effects in truths(protocol)]
    start = time.perf_counter()
    with ProcessPoolExecutor(args.workers) as pool:
        cells = list(pool.map(run_cell, jobs))
    wall = time.perf_counter() - start
    print(f"{len(jobs)} cells x {args.replicates} replicates, {args.workers} workers, "
          f"{wall:.0f} s wall")
    for protocol in PROTOCOLS:
        print(f"\n## {protocol}\n")
        print("| truth | white: named / named or indistinguishable / other | "
              f"AR(1) phi {PHI}: named / named or indistinguishable / other |")
        print("|---|---|---|")
        for effects in truths(protocol):
            row = [c for c in cells if c["protocol"] == protocol and
                   tuple(c["effects"]) == effects]
            parts = [f"{c['named']:.2f} / {c['named_or_indistinguishable']:.2f} / "
                     f"{c['other']:.2f}" for c in sorted(row, key=lambda c: c["phi"])]
            print(f"| {' + '.join(effects) or 'clean KV'} | {' | '.join(parts)} |")
    summary = summarise(cells)
    print("\n| effect | recall | precision |\n|---|---|---|")
    for effect in EFFECTS:
        prec = summary["precision"][effect]
        print(f"| {effect} | {summary['recall'][effect]:.2f} | "
              f"{'–' if prec is None else f'{prec:.2f}'} |")
    print("\nfalse alarms on clean KV curves (target <= 0.01): "
          + ", ".join(f"{k} {v:.3f}" for k, v in summary["false_alarm"].items()))
    print(f"time per diagnosis: {summary['seconds_per_diagnosis']:.2f} s (one core)")
    if args.json:
        args.json.write_text(json.dumps({"cells": cells, "summary": summary}, indent=1))


if __name__ == "__main__":
    main()
