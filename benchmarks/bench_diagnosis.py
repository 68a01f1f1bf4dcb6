"""How often the creep diagnosis names the right effects: a confusion matrix over every
single effect of the catalogue and every pair, at two noise levels (white, and AR(1)
with phi = 0.8 at the same marginal sd), for three protocols (a declared step; an
unloaded baseline then a step, in a force column; creep–recovery: baseline, load,
unload), with seeded replicates per cell.

    python benchmarks/bench_diagnosis.py [--replicates 50] [--workers N]
        [--protocols declared-step baseline-step creep-recovery] [--json FILE]

Printed per cell: the share of replicates whose `effects` are exactly the truth
(named), the share where the truth is named, reported in `indistinguishable_with`, or
one unidentifiable model with the answer (named or indistinguishable: the protocol
cannot tell; see run_replicate), and the share naming anything else. Sensor-drift
carries its own offset, so the truth baseline-offset + sensor-drift is named
sensor-drift. Then the recall per effect, the precision per effect (of the curves in which an
effect is named, the share whose truth holds it), the false-alarm rate on clean KV
curves (target <= 1 %) and the time per diagnosis. All curves are synthetic
(peachcal.lab.synthetic.diagnosis_case, seeds 0..replicates-1 per cell); their sizes
are fruit-like (the paper's k = 1044 N/m, b = 38750 N s/m, 2.5 N; 300 s under load at
10 Hz; sensor noise sd 2 um; the effect sizes of DIAGNOSIS_SIZES). Rates and times are
printed, never asserted (tests/test_37_diagnosis_rates.py asserts rates with margins on
fewer replicates).
"""

import argparse
import json
import os
import sys
import time
import warnings
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
from tqdm import tqdm

from peachcal.lab.diagnose import combined_model, diagnose_creep, joint_information
from peachcal.lab.fit import fit_creep
from peachcal.lab.synthetic import (
    DIAGNOSIS_EFFECTS,
    DIAGNOSIS_PROTOCOLS,
    diagnosis_case,
    diagnosis_truths,
)

EFFECTS, PROTOCOLS, PHI = DIAGNOSIS_EFFECTS, DIAGNOSIS_PROTOCOLS, 0.8


def canonical(effects):
    """The effect names a truth is named by: sensor-drift carries its own offset
    (x0 + v_drift t), so baseline-offset + sensor-drift is named sensor-drift."""
    effects = set(effects)
    if "sensor-drift" in effects:
        effects.discard("baseline-offset")
    return effects


def run_replicate(job):
    """One diagnosis: (found effects, the effects of each indistinguishable twin, whether
    the truth and the found explanation are one unidentifiable model, seconds, samples).

    When the answer is neither the truth nor a reported twin, the joint model of both
    (their elements and terms in one chain) is fitted and its Fisher information looked
    at (diagnose.joint_information): singular means that the truth holds a term the
    protocol cannot tell from the found ones (an offset beside an instantaneous spring
    under a declared step), so the answer is as right as the test allows."""
    effects, protocol, phi, seed = job
    test = diagnosis_case(effects, protocol, phi, seed)
    start = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        diagnosis, _ = diagnose_creep(test)
    seconds = time.perf_counter() - start
    found = canonical(diagnosis.get("effects") or [])
    twins = [canonical(t.get("effects") or []) for t in
             diagnosis.get("indistinguishable_with") or []]
    truth = canonical(effects)
    singular = False
    if found and truth and found != truth and truth not in twins and \
            "unexplained" not in found:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            joint = fit_creep(test, *combined_model(found | truth), seeds=False)
        singular = not joint_information(joint, diagnosis.get("noise"))["identifiable"]
    return sorted(found), [sorted(t) for t in twins], singular, seconds, test.t.size


def cell(effects, protocol, phi, outcomes):
    """The rates of one cell from its replicates' outcomes."""
    truth = canonical(effects)
    named = either = other = 0
    counts, wrong = {}, {}
    for found, twins, singular, _, _ in outcomes:
        found = set(found)
        twins = [set(t) for t in twins]
        right = found == truth
        told = right or truth in twins or singular
        named += right
        either += told
        other += bool(found) and not told
        for name in found:
            counts[name] = counts.get(name, 0) + 1
            if not told and name not in truth:
                wrong[name] = wrong.get(name, 0) + 1
    n = len(outcomes)
    return {"effects": list(effects), "protocol": protocol, "phi": phi, "replicates": n,
            "named": named / n, "named_or_indistinguishable": either / n, "other": other / n,
            "named_counts": counts, "wrong_counts": wrong,
            "seconds_per_diagnosis": float(np.mean([o[3] for o in outcomes])),
            "samples": int(outcomes[0][4])}


def summarise(cells):
    recall, precision = {}, {}
    for effect in EFFECTS:
        hits = [c for c in cells if effect in c["effects"]]
        recall[effect] = (float(np.mean([c["named_or_indistinguishable"] for c in hits]))
                          if hits else None)
        # precision: of the times an effect is named, the share that is not wrong (the
        # truth holds it, or the answer is one the protocol cannot tell from the truth)
        named = sum(c["named_counts"].get(effect, 0) for c in cells)
        wrong = sum(c["wrong_counts"].get(effect, 0) for c in cells)
        precision[effect] = 1 - wrong / named if named else None
    clean = [c for c in cells if not c["effects"]]
    false_alarm = {f"{c['protocol']}, phi {c['phi']:g}": c["other"] for c in clean}
    return {"recall": recall, "precision": precision, "false_alarm": false_alarm,
            "seconds_per_diagnosis": float(np.mean([c["seconds_per_diagnosis"]
                                                    for c in cells]))}


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--replicates", type=int, default=50)
    parser.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    parser.add_argument("--clean-replicates", type=int, default=None,
                        help="replicates of the clean KV cells, for the false-alarm rate "
                             "(default: --replicates; clean curves diagnose in ~0.02 s)")
    parser.add_argument("--only-clean", action="store_true",
                        help="run the clean KV cells only (the false-alarm rates)")
    parser.add_argument("--protocols", nargs="+", choices=PROTOCOLS, default=PROTOCOLS)
    parser.add_argument("--json", type=Path, help="also write the cells and the summary")
    args = parser.parse_args()
    cells_wanted = [(effects, protocol, phi) for protocol in args.protocols
                    for phi in (0.0, PHI) for effects in diagnosis_truths(protocol)
                    if not (args.only_clean and effects)]
    clean_n = args.clean_replicates or args.replicates
    counts = [clean_n if not c[0] else args.replicates for c in cells_wanted]
    jobs = [(*c, seed) for c, n in zip(cells_wanted, counts, strict=True) for seed in range(n)]
    start = time.perf_counter()
    with ProcessPoolExecutor(args.workers) as pool:
        outcomes = list(tqdm(pool.map(run_replicate, jobs, chunksize=4), total=len(jobs),
                             desc="diagnoses", file=sys.stderr))
    wall = time.perf_counter() - start
    bounds = np.cumsum([0, *counts])
    cells = [cell(*c, outcomes[bounds[i]:bounds[i + 1]]) for i, c in enumerate(cells_wanted)]
    print(f"{len(cells)} cells x {args.replicates} replicates ({clean_n} for clean KV), "
          f"{args.workers} workers, {wall:.0f} s wall")
    for protocol in args.protocols:
        print(f"\n## {protocol}\n")
        print("| truth | white: named / named or indistinguishable / other | "
              f"AR(1) phi {PHI}: named / named or indistinguishable / other |")
        print("|---|---|---|")
        for effects in diagnosis_truths(protocol):
            row = [c for c in cells if c["protocol"] == protocol and
                   tuple(c["effects"]) == effects]
            parts = [f"{c['named']:.2f} / {c['named_or_indistinguishable']:.2f} / "
                     f"{c['other']:.2f}" for c in sorted(row, key=lambda c: c["phi"])]
            print(f"| {' + '.join(effects) or 'clean KV'} | {' | '.join(parts)} |")
    summary = summarise(cells)
    print("\n| effect | recall | precision |\n|---|---|---|")
    for effect in EFFECTS:
        prec = summary["precision"][effect]
        rec = summary["recall"][effect]
        print(f"| {effect} | {'–' if rec is None else f'{rec:.2f}'} | "
              f"{'–' if prec is None else f'{prec:.2f}'} |")
    print("\nfalse alarms on clean KV curves (target <= 0.01): "
          + ", ".join(f"{k} {v:.3f}" for k, v in summary["false_alarm"].items()))
    slowest = max(cells, key=lambda c: c["seconds_per_diagnosis"])
    print(f"time per diagnosis: {summary['seconds_per_diagnosis']:.2f} s mean over the cells, "
          f"{slowest['seconds_per_diagnosis']:.2f} s in the slowest cell "
          f"({' + '.join(slowest['effects']) or 'clean KV'}, {slowest['protocol']}, "
          f"phi {slowest['phi']:g}, {slowest['samples']} samples); one core per worker")
    if args.json:
        args.json.write_text(json.dumps({"cells": cells, "summary": summary}, indent=1))


if __name__ == "__main__":
    main()
