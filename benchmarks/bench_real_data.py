"""peachcal on real measured curves (data/real/, README there): per curve the verdict
of the diagnosis, the kept model, R², the parameters the source publishes against the
source's value, the RMS reduction of the best catalogue model over the plain KV fit,
and the wall time; then a tally against the rules of issue 24.

    python benchmarks/bench_real_data.py [FILE ...]

Creep files are fitted as ``fit-creep --model auto`` does (lab.pipeline: the KV fit,
its diagnosis, the model the diagnosis keeps); every model of the catalogue at run
time (``peachcal.lab.catalogue.MODEL_NAMES``) is also fitted alone, for the best RMS.
Relaxation files (``*_relaxation.csv``) are fitted with ``peachcal.lab.relaxation``
(``auto``) where that module exists, else skipped.

The rules (issue 24, "done when"):

- flow: a curve that expects terminal flow (``# expect: flow``) has viscous flow named
  (an element with a flow dashpot kept), with its viscosity within 5 % of the
  source's published value where one exists;
- solid: a curve that expects no flow (``# expect: no-flow``: a recovery, a solid's
  creep) is fitted to R² >= 0.99 with no flow named;
- short: a curve too short to test (``# expect: too-short``) says so;
- explained: no curve ends ``unexplained`` where a catalogue model reduces the residual
  RMS of the plain KV fit by 5x or more.

Times are wall times on this machine, single run, not asserted anywhere.
"""

import importlib
import math
import re
import sys
import time
import warnings
from pathlib import Path

import numpy as np

from peachcal.errors import PeachcalWarning
from peachcal.lab import catalogue
from peachcal.lab.diagnose import diagnose_creep
from peachcal.lab.fit import fit_creep
from peachcal.lab.load import read_creep_csv

DATA = Path(__file__).resolve().parents[1] / "data" / "real"
#: the flow viscosity's allowed deviation from the source's published value
FLOW_TOLERANCE = 0.05
MIN_R2_SOLID = 0.99
MIN_RMS_REDUCTION = 5.0


def _geometry(test):
    """h/A [1/m] of the specimen: k h/A is a modulus, b h/A a viscosity."""
    area = math.pi * test.specimen_diameter**2 / 4
    return test.specimen_height / area


def _value(fit, name):
    p = fit.parameters.get(name)
    return None if p is None else float(p.value)


def _has_flow(fit):
    return any(name.startswith("b_flow") or name == "eta_flow" for name in fit.parameters)


def _flow_viscosity(fit, test):
    """(eta [Pa s], how) of a fit: its flow dashpot's, else a drift read as flow."""
    b_flow = _value(fit, "b_flow")
    if b_flow is not None:
        return b_flow * _geometry(test), "flow dashpot"
    v_drift = _value(fit, "v_drift")
    if v_drift is not None and v_drift > 0:
        return float(np.max(test.force)) / v_drift * _geometry(test), "drift read as flow"
    return None, None


def _retarded_compliance(fit, test):
    """Sum of the compliances of the springs and KV elements [1/Pa] (no flow)."""
    inverse = sum(1.0 / p.value for name, p in fit.parameters.items()
                  if re.fullmatch(r"k(_inst|\d*)", name) and p.value > 0)  # k, k2, k3, ...
    return inverse / _geometry(test)


def _source(test):
    meta = test.metadata
    quantity, value = meta.get("source_quantity"), meta.get("source_value")
    value = float(value) if value is not None else None
    return quantity, value, meta.get("source_value_from", "")


def _compare(fit, test):
    """(text, ratio or None, what) of the parameter the source publishes."""
    quantity, value, origin = _source(test)
    tag = "pub" if origin == "published fit" else "data"
    eta, how = _flow_viscosity(fit, test)
    if quantity == "eta0_Pa_s":
        if eta is None:
            return f"eta0 none / {value:.3g} ({tag})", None
        ratio = eta / value
        note = "" if how == "flow dashpot" else ", from drift"
        return f"eta0 {eta:.3g}/{value:.3g} = {ratio:.3f} ({tag}{note})", ratio
    if quantity in ("Je0_1_Pa", "J_creep_inf_1_Pa"):
        j = _retarded_compliance(fit, test)
        ratio = j / value
        return f"J {j:.3g}/{value:.3g} = {ratio:.3f} ({tag})", ratio
    if eta is not None:
        slope = _terminal_slope_viscosity(test)
        return f"eta_flow {eta:.3g}/{slope:.3g} = {eta / slope:.3f} (data slope)", None
    return "-", None


def _terminal_slope_viscosity(test):
    """sigma0 over the strain rate of the last decade of time [Pa s]: the terminal
    viscosity the curve itself shows where the source publishes none (a lower bound
    when the curve has not reached steady flow)."""
    tail = test.t >= test.t[-1] / 10
    rate = np.polyfit(test.t[tail], test.x[tail], 1)[0]  # [m/s]
    return float(np.max(test.force)) / rate * _geometry(test)


#: catalogue models fit_creep refused (name -> the error), reported once at the end
_REFUSED = {}


def _best_catalogue(test, base_rmse):
    """(name, RMS reduction) of the catalogue model with the lowest residual RMS."""
    best_name, best_rmse = "kv", base_rmse
    for name in catalogue.MODEL_NAMES:
        if name == "kv":
            continue
        try:
            fit = fit_creep(test, name)
        except Exception as exc:  # a model in progress elsewhere: reported, not fatal
            _REFUSED.setdefault(name, f"{type(exc).__name__}: {exc}")
            continue
        if fit.statistics["rmse"] < best_rmse:
            best_name, best_rmse = name, fit.statistics["rmse"]
    return best_name, base_rmse / best_rmse if best_rmse > 0 else math.inf


def _verdict(diagnosis, base):
    if diagnosis["effects"] and diagnosis["effects"][0].startswith("ERROR"):
        return diagnosis["effects"][0]
    reason = base.residual_tests.get("reason") or base.residual_tests.get("too_short")
    if base.residual_tests.get("structured") is None:
        return f"too short ({reason})" if reason else "too short to test"
    effects = diagnosis["effects"]
    if not effects:
        return "white residual (KV)"
    return "+".join(effects)


def run_creep(path):
    start = time.perf_counter()
    test = read_creep_csv(path)
    base = fit_creep(test, "kv")
    try:
        diagnosis, kept = diagnose_creep(test, base)
    except Exception as exc:  # the catalogue is work in progress elsewhere: reported
        diagnosis = {"effects": [f"ERROR {type(exc).__name__}: {exc}"]}
        kept = base
    best_name, reduction = _best_catalogue(test, base.statistics["rmse"])
    wall = time.perf_counter() - start
    comparison, ratio = _compare(kept, test)
    verdict = _verdict(diagnosis, base)
    return {"file": path.name, "n": len(test.t), "expect": test.metadata.get("expect", ""),
            "verdict": verdict, "model": kept.model.name + "".join(f"+{e}" for e in kept.extras),
            "r2": kept.statistics.get("r2"), "compare": comparison, "ratio": ratio,
            "source_from": _source(test)[2], "flow": _has_flow(kept),
            "drift_flow": "v_drift" in kept.parameters,
            "indistinguishable": [twin["effects"] for twin in
                                  diagnosis.get("indistinguishable_with", [])],
            "best": best_name, "reduction": reduction, "wall": wall,
            "unexplained": diagnosis["effects"] == ["unexplained"],
            "too_short": verdict.startswith("too short")}


def run_relaxation(path):
    try:
        relaxation = importlib.import_module("peachcal.lab.relaxation")
    except ImportError:
        return {"file": path.name, "skipped": "peachcal.lab.relaxation is not there"}
    start = time.perf_counter()
    try:
        test = relaxation.read_relaxation_csv(path)
        fit = relaxation.fit_relaxation(test, "auto")
    except Exception as exc:  # the relaxation fit is work in progress: reported, not fatal
        return {"file": path.name, "skipped": f"{type(exc).__name__}: {exc}"[:160]}
    wall = time.perf_counter() - start
    meta = test.metadata
    comparison = "-"
    if meta.get("source_quantity") == "Ge_Pa":
        area = math.pi * meta["specimen_diameter_m"] ** 2 / 4
        # F = G(t) d0 A / h: the equilibrium stiffness k_e [N/m] = Ge A / h
        ge = fit.value("k_e") * meta["specimen_height_m"] / area
        source = float(meta["source_value"])
        comparison = f"Ge {ge:.3g}/{source:.3g} = {ge / source:.3f} (pub)"
    return {"file": path.name, "n": len(test.t), "model": f"{fit.model}({fit.n_arms})",
            "r2": fit.statistics.get("r2"), "compare": comparison, "wall": wall,
            "structured": fit.residual_tests.get("structured")}


def _tally(rows):
    rules = {"flow": [], "solid": [], "short": [], "explained": []}
    for r in rows:
        if r["expect"] == "flow":
            named = r["flow"]
            within = True
            if r["source_from"] == "published fit":
                within = r["ratio"] is not None and abs(r["ratio"] - 1) <= FLOW_TOLERANCE
            why = []
            if not named:
                why.append("flow not named" + (" (a drift took it)" if r["drift_flow"] else ""))
            if not within:
                why.append(f"eta0 ratio {r['ratio']}" if r["ratio"] is not None
                           else "no eta0")
            rules["flow"].append((r["file"], named and within, "; ".join(why)))
        if r["expect"] == "no-flow":
            ok = (r["r2"] or 0) >= MIN_R2_SOLID and not r["flow"]
            why = [] if ok else [f"R2 {r['r2']:.4f}" + (", flow named" if r["flow"] else "")]
            rules["solid"].append((r["file"], ok, "; ".join(why)))
        if r["expect"] == "too-short":
            rules["short"].append((r["file"], r["too_short"],
                                   "" if r["too_short"] else f"verdict {r['verdict']}"))
        bad = r["unexplained"] and r["reduction"] >= MIN_RMS_REDUCTION
        rules["explained"].append((r["file"], not bad,
                                   f"unexplained, {r['best']} reduces RMS "
                                   f"{r['reduction']:.1f}x" if bad else ""))
    return rules


def main(argv):
    warnings.simplefilter("ignore", PeachcalWarning)
    warnings.simplefilter("ignore", RuntimeWarning)
    files = [Path(a) for a in argv] or sorted(DATA.glob("*.csv"))
    print(f"catalogue models: {', '.join(catalogue.MODEL_NAMES)}")
    rows, relaxations = [], []
    header = (f"{'file':34s} {'n':>6s} {'expect':9s} {'verdict':44s} {'kept model':22s} "
              f"{'R2':>8s} {'best/KV':>8s} {'time':>7s}  source comparison")
    print(header)
    for path in files:
        if path.name.endswith("_relaxation.csv"):
            relaxations.append(run_relaxation(path))
            continue
        r = run_creep(path)
        rows.append(r)
        r2 = f"{r['r2']:.5f}" if r["r2"] is not None else "-"
        print(f"{r['file']:34s} {r['n']:6d} {r['expect']:9s} {r['verdict'][:44]:44s} "
              f"{r['model'][:22]:22s} {r2:>8s} {r['reduction']:7.1f}x {r['wall']:6.1f}s  "
              f"{r['compare']}", flush=True)
        if r["indistinguishable"]:
            print(f"{'':34s}   indistinguishable with: "
                  f"{'; '.join('+'.join(e) for e in r['indistinguishable'])}")
    if relaxations:
        print("\nrelaxation (peachcal.lab.relaxation, model auto)")
        for r in relaxations:
            if "skipped" in r:
                print(f"{r['file']:34s} skipped: {r['skipped']}")
                continue
            r2 = f"{r['r2']:.5f}" if r["r2"] is not None else "-"
            print(f"{r['file']:34s} {r['n']:6d} {r['model']:16s} R2 {r2:>8s} "
                  f"structured {r['structured']!s:5s} {r['wall']:6.1f}s  {r['compare']}")
    for name, error in _REFUSED.items():
        print(f"catalogue model {name} not fitted: {error[:120]}")
    print("\ntally against issue 24's rules")
    for rule, results in _tally(rows).items():
        passed = sum(ok for _, ok, _ in results)
        print(f"  {rule:10s} {passed}/{len(results)} pass")
        for name, ok, why in results:
            if not ok:
                print(f"    FAIL {name}: {why}")


if __name__ == "__main__":
    main(sys.argv[1:])
