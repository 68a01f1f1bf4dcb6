"""report.md of ``peachcal demo``: the lab fits and their diagnosis, the DEM
calibration, the box run against the paper's ranges, and the close-loop. Every
sentence is computed from the documents it is given."""

from pathlib import Path

import numpy as np

from peachcal import __version__
from peachcal.box.excitation import EXCITATIONS
from peachcal.files import shipped_data_dir
from peachcal.lab.catalogue import CHAINS
from peachcal.lab.fit import STRUCTURE_ALPHA
from peachcal.paper import MU_PEACH, B, K
from peachcal.report.close_loop import close_loop_markdown
from peachcal.report.diagnosis import findings, population_findings

__all__ = ["box_section", "close_loop_section", "ensemble_section", "growth", "lab_section",
           "truck_section"]

#: the creep models one element richer than the paper's (kv-instant, burgers, kv2)
RICHER_MODELS = tuple(name for name, chain in CHAINS.items() if len(chain.elements) == 1)
#: a change over the durations below this [mm] is no growth (the close-loop trace's
#: relevance threshold)
GROWTH_MM = 0.05


def _effects(diagnosis):
    effects = ", ".join(diagnosis.get("effects") or []) or "–"
    others = diagnosis.get("ambiguous_with") or []
    return effects + (f" ({', '.join(others)})" if others else "")


def _and(items):
    items = list(items)
    return items[0] if len(items) == 1 else ", ".join(items[:-1]) + " and " + items[-1]


def _span(seconds):
    """24 h, 90 min, 35 s."""
    if seconds >= 3600 and seconds % 3600 == 0:
        return f"{seconds / 3600:g} h"
    if seconds >= 60 and seconds % 60 == 0:
        return f"{seconds / 60:g} min"
    return f"{seconds:g} s"


def _when(after_s):
    return (f"taken {_span(after_s)} after the test" if after_s else
            "taken under load at the end of the test")


def growth(series):
    """{pct: {duration_s: value_mm}} -> {pct: change [mm]}: the least-squares trend over
    the durations times their span (None for a PCT with one duration)."""
    out = {}
    for pct, per in series.items():
        d = np.array(sorted(per), dtype=float)
        if len(d) < 2:
            out[pct] = None
            continue
        v = np.array([per[x] for x in sorted(per)], dtype=float)
        out[pct] = float(np.polyfit(d, v, 1)[0] * (d.max() - d.min()))
    return out


def _growth_phrase(series):
    """'grow with duration (PCT1 +0.17, ... mm from 3600 to 7200 s)' and the like."""
    changes = {p: c for p, c in growth(series).items() if c is not None}
    if not changes:
        durations = sorted({d for per in series.values() for d in per})
        return (f"are at one duration only ({_and([f'{d:g}' for d in durations])} s), so "
                "growth with duration cannot be seen" if durations else "are not there")
    durations = sorted({d for p in changes for d in series[p]})
    grow = [p for p, c in changes.items() if c >= GROWTH_MM]
    shrink = [p for p, c in changes.items() if c <= -GROWTH_MM]
    flat = [p for p in changes if p not in grow and p not in shrink]
    if len(grow) == len(changes):
        verb = "grow with duration"
    elif len(shrink) == len(changes):
        verb = "shrink with duration"
    elif len(flat) == len(changes):
        verb = "do not grow with duration"
    else:
        parts = [f"{what} at {_and(pcts)}" for what, pcts in
                 (("grow", grow), ("shrink", shrink), ("do not change", flat)) if pcts]
        verb = "with duration " + _and(parts)
    detail = ", ".join(f"{p} {c:+.2f}" for p, c in changes.items())
    note = f"; growth counts from {GROWTH_MM:g} mm" if len(grow) < len(changes) else ""
    return f"{verb} ({detail} mm from {durations[0]:g} to {durations[-1]:g} s{note})"


def _series(metrics, kind, which):
    """{pct: {duration: value}} of the validation metrics: the range midpoints (ranges)
    or the mean of the events (per fruit); which: 'exp' or 'sim'."""
    out = {}
    for pct, per in metrics.items():
        for duration, m in per.items():
            if kind == "ranges":
                value = (m[f"{which}_min_mm"] + m[f"{which}_max_mm"]) / 2
            else:
                events = m["events"]["measured_mm" if which == "exp" else "simulated_mm"]
                value = float(np.mean(events))
            out.setdefault(pct, {})[float(duration)] = value
    return out


def _excitation(box):
    ex = box.get("excitation") or {"kind": "sine"}
    vibrated = box["sim_time_s"] - box["settle_s"]
    return f"{vibrated:g} s {EXCITATIONS[ex['kind']].describe(ex)}"


def _range_cells(m):
    return (f"{m['sim_min_mm']:.2f}–{m['sim_max_mm']:.2f} | "
            f"{'yes' if m['inside_measured_range'] else 'no'} | "
            f"{m['measured_range_covered']:.0%}")


def _fruit_cells(m):
    return f"{m['rmse_mm']:.2f} | {m['share_within_0.2mm']:.0%}"


def _table(validation):
    metrics = validation["metrics"]
    under = validation.get("under_load_metrics")
    under = under if under and under != metrics else None
    after = _span(validation.get("measured_after_s") or 0.0)
    ranges = validation["kind"] == "ranges"
    now = f"simulated, {after} after" if under else "simulated"
    if ranges:
        cols = [f"{now} [mm]", "inside", "covers measured range"]
        ucols = ["simulated under load [mm]", "inside", "covers"]
        head = ["PCT", "duration [s]", "measured [mm]"]
    else:
        cols = [f"RMSE, {now} [mm]", "within 0.2 mm"]
        ucols = ["RMSE under load [mm]", "within 0.2 mm"]
        head = ["PCT", "duration [s]", "events"]
    head += cols + (ucols if under else [])
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    cells = _range_cells if ranges else _fruit_cells
    for pct, per in metrics.items():
        for duration, m in per.items():
            first = (f"{m['exp_min_mm']:.2f}–{m['exp_max_mm']:.2f}" if ranges else
                     f"{m['n']}")
            row = f"| {pct} | {duration} | {first} | {cells(m)} |"
            if under and duration in under.get(pct, {}):
                row += f" {cells(under[pct][duration])} |"
            lines.append(row)
    return lines


def box_section(box, validation, *, run_folder="box_run"):
    """The box section of report.md, from the box run's summary.json (``box``) and the
    validate document (``validation``)."""
    fruit = box.get("fruit") or {}
    material = ("per-fruit contacts drawn from the creep population"
                if fruit.get("material") == "per-fruit" else "one contact material for all fruits")
    diameters = ("sampled diameters" if fruit.get("diameters") == "sampled" else
                 "one diameter")
    snapshots = sorted(float(t) for t in box.get("snapshots") or {})
    after_s = validation.get("measured_after_s") or 0.0
    kind = validation["kind"]
    observable = validation.get("observable",
                                "the deformation under load at the end of the test")
    lines = [
        "## The box on the vibrating table",
        "",
        f"The scene `{box['scene']}` ({fruit.get('n', '?')} fruits, {material} and "
        f"{diameters}, seed {box['seed']}): {box['settle_s']:g} s of settling and "
        f"{_excitation(box)}, snapshots at {_and([f'{t:g}' for t in snapshots])} s, "
        f"{box['steps']} steps of {box['dt_s']:.3g} s in {box['wall_time_s']:.0f} s wall "
        f"(run folder `{run_folder}/`). Measured: `{Path(validation['measured']).name}` "
        f"({_when(after_s)}); the simulated observable: {observable}.",
        "",
        *_table(validation),
    ]
    what = "range midpoints" if kind == "ranges" else "mean of the fruits"
    sim = {}
    for t, per in (box.get("snapshots") or {}).items():
        for pct, stats in per.items():
            sim.setdefault(pct, {})[float(t)] = stats["mean_mm"]
    text = (f"`permanent_mm`: {box['permanent_note']}. The measured values ({_when(after_s)}; "
            f"{what}) {_growth_phrase(_series(validation['metrics'], kind, 'exp'))}; the "
            f"simulated ones under load (the run's snapshots, mean per contact point) "
            f"{_growth_phrase(sim)}.")
    if validation.get("under_load_metrics"):
        top = max((m["sim_max_mm"] if kind == "ranges" else max(m["events"]["simulated_mm"]))
                  for per in validation["metrics"].values() for m in per.values())
        text += (f" What the simulation shows {_span(after_s)} after the test, like for like, "
                 f"is at most {top:.2f} mm.")
    lines += [
        "",
        text,
        "",
        f"![box deformation map]({run_folder}/deformation_map.png)",
        "",
        "![validation](validation.png)",
        "",
    ]
    return "\n".join(lines)


def close_loop_section(loop, *, folder="close_loop", box_run="box_run"):
    """The close-loop section of report.md: close_loop/close_loop.md one level down."""
    text = close_loop_markdown(loop).replace("](close_loop.png)", f"]({folder}/close_loop.png)")
    body = text.split("\n", 1)[1]
    before = str(loop["before"]["run"])
    if before == "runs/before":
        which = f"The before run is a fresh box run (`{folder}/runs/before`)"
    elif Path(before).name == box_run:
        which = f"The box run above (`{box_run}/`) is the before run"
    else:
        which = f"The before run is `{before}`"
    after_s = loop.get("measured_after_s") or 0.0
    name = Path(loop["measured"]).name
    measurement = (f"the measurement was taken {_span(after_s)} after the test (`{name}`), so "
                   "what it shows is what did not recover" if after_s else
                   f"the measurement (`{name}`) was taken under load at the end of the test")
    added = bool((loop.get("effect") or {}).get("added"))
    return "\n".join([
        "## Close the loop on the paper's measurement",
        "",
        f"{which}; {measurement}. Details, the runs and `params_closed.yaml` "
        + ("(the model with the added effect)" if added else
           "(the model as it was: nothing was added)")
        + f" are in `{folder}/`.",
        body.replace("\n## ", "\n### ")])


#: the friction law of each fit-friction model, in words
FRICTION_LAWS = {"coulomb": "Coulomb F = mu·N through the origin",
                 "offset": "Coulomb with an offset, F = mu·N + F0,",
                 "load-dependent": "Load-dependent friction"}


def _is_shipped(data_dir):
    try:
        return Path(data_dir).resolve() == Path(shipped_data_dir()).resolve()
    except (OSError, RuntimeError, TypeError):
        return False


def _pm(p, fmt=".4g"):
    err = "–" if p["stderr"] is None else format(p["stderr"], fmt)
    return f"{format(p['value'], fmt)} ± {err}"


def lab_section(creep_doc, friction_doc, calibration, dem, data_dir):
    """The demo's report.md."""
    lines = [
        "# peachcal demo report",
        "",
        f"peachcal {__version__}. Data: `{data_dir}`"
        + (" (the shipped files are **synthetic**, made by `tools/make_data.py`; see the "
           "README in each data folder)." if _is_shipped(data_dir) else "."),
        "",
        "## Creep tests: Kelvin–Voigt fits (the paper's model)",
        "",
        "x(t) = F/k · (1 − exp(−t/t_rel)), t_rel = b/k; ± one standard error.",
        "",
        "| specimen | k [N/m] | b [N s/m] | t_rel [s] | corr(k,b) | RMSE [µm] | R² | "
        "residual structured | diagnosed effect (ambiguous with) | RMSE after [µm] |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for s in creep_doc["specimens"]:
        p = s["parameters"]
        lines.append(
            f"| {s['sample_id']} | {_pm(p['k'])} | {_pm(p['b'])} | {_pm(p['t_rel'])} | "
            f"{s['correlations']['k,b']:.3f} | {s['statistics']['rmse'] * 1e6:.2f} | "
            f"{s['statistics']['r2']:.6f} | {'**yes**' if s['diagnosis']['structured'] else 'no'}"
            f" | {_effects(s['diagnosis'])} | {s['diagnosis']['after']['rmse'] * 1e6:.2f} |")
    pop = creep_doc["population"]["parameters"]
    lines += [
        "",
        f"Population of {creep_doc['population']['n_specimens']} specimens (mean, sd, CV):",
        "",
        "| parameter | mean | sd | CV |",
        "|---|---|---|---|",
    ]
    for name, s in pop.items():
        lines.append(f"| {name} [{s['unit']}] | {s['mean']:.4g} | {s['sd']:.4g} | "
                     f"{100 * s['cv']:.1f} % |")
    structured = creep_doc["diagnosis"]["structured_specimens"]
    lines += [
        "",
        f"The paper's values for comparison: k = {K:g} N/m, b = {B:g} N s/m "
        f"(t_rel ≈ {B / K:.1f} s).",
        "",
        ("Specimens whose KV residual is structured (runs or Ljung–Box test, "
         f"at {STRUCTURE_ALPHA:g} together, Bonferroni): "
         + ", ".join(structured) + ". A plain KV contact misses something in these curves; "
         f"`fit-creep --model {' | '.join(RICHER_MODELS)}` fits the richer models."
         ) if structured else "No KV residual shows structure.",
        "",
        "What the diagnosis says, per specimen:",
        "",
        "| specimen | found | cannot be told from, on this test | to tell them apart, "
        "measure |",
        "|---|---|---|---|",
    ]
    for s in creep_doc["specimens"]:
        f = findings(s["diagnosis"])
        lines.append(f"| {s['sample_id']} | {f['found']} | {f['cannot_tell_from']} | "
                     f"{f['measure_next']} |")
    across = population_findings(creep_doc["diagnosis"])
    if across:
        lines += ["", f"Across the specimens: {across}."]
    lines += [
        "",
        "![creep fits](creep_fit.png)",
        "",
        "## Shear-box friction",
        "",
    ]
    mu = friction_doc["parameters"]["mu"]
    st = friction_doc["statistics"]
    lo, hi = mu["ci95"]
    lines += [
        f"{FRICTION_LAWS.get(friction_doc.get('model'), friction_doc.get('model'))} over "
        f"{st['n']} trials: mu = {_pm(mu)} (95 % CI {lo:.4f}–{hi:.4f}), RMSE "
        f"{st['rmse']:.3g} N. The paper reports {MU_PEACH:g} (peach on peach), "
        + ("inside" if lo <= MU_PEACH <= hi else "outside") + " this interval.",
        "",
        "![friction fit](friction_fit.png)",
        "",
    ]
    lines += [
        "## DEM creep test calibrated to the fit",
        "",
        f"The DEM specimen: {dem['representation']}. Starting from the fitted values "
        f"used naively as DEM inputs (the paper's starting point) the DEM curve misses "
        f"the fit by rmse_rel "
        f"{calibration['rmse_rel_initial']:.1%} of F/k; after {calibration['iterations']} "
        f"iterations ({calibration['dem_runs']} DEM runs, {calibration['wall_time_s']:.1f} s) "
        f"it is {calibration['rmse_rel']:.2g} (target ≤ {calibration['target_rmse_rel']:.1%}"
        f"; {'converged' if calibration['converged'] else 'NOT converged'}).",
        "",
        "| DEM input | fitted value used naively | calibrated |",
        "|---|---|---|",
    ]
    for name, start in calibration["initial"].items():
        lines.append(f"| {name} [{start['unit']}] | {start['value']:.5g} | "
                     f"{dem[name]['value']:.5g} |")
    lines += ["", "![DEM calibration](dem_calibration.png)", ""]
    notes = creep_doc.get("warnings", []) + friction_doc.get("warnings", [])
    if notes:
        lines += ["## Warnings", ""] + [f"- {w}" for w in notes] + [""]
    lines += ["All parameters, statistics and provenance are in `params.yaml`.", ""]
    return "\n".join(lines)


def ensemble_section(doc, validation, *, folder="ensemble"):
    """The ensemble section of report.md: the bands beside the paper's measured ranges,
    from ensemble.json (``doc``) and the validate document of the ensemble folder."""
    scores = validation["ensemble"]
    under = scores.get("under_load", scores)
    after_s = validation.get("measured_after_s") or 0.0
    lines = [
        "## Variability: an ensemble of boxes",
        "",
        f"{doc['completed']} replicates of the box (folder `{folder}/`), each drawing "
        f"{_and(list(doc['vary']))} (seeded by one SeedSequence, root seed {doc['seed']}), "
        f"on a local Dask cluster of {doc['workers']} worker processes in "
        f"{doc['wall_time_s']:.0f} s wall. The 90 % band of fruit deformation under load, "
        "over every fruit of every replicate, beside the paper's measured range:",
        "",
        "| PCT | duration [s] | 90 % band [mm] | measured [mm] | share of the measured "
        "range inside the band | CRPS of its ends [mm] |",
        "|---|---|---|---|---|---|",
    ]
    for pct, per in under["per_pct"].items():
        for duration, e in per.items():
            lines.append(f"| {pct} | {duration} | {e['band_q05_mm']:.2f}–{e['band_q95_mm']:.2f} "
                         f"| {e['min']['measured_mm']:.2f}–{e['max']['measured_mm']:.2f} | "
                         f"{e['coverage']:.0%} | {e['min']['crps_mm']:.3f} / "
                         f"{e['max']['crps_mm']:.3f} |")
    text = (f"Under load the band covers {under['coverage_mean']:.0%} of the measured ranges "
            "on average, where one material for all fruits gives a band of zero width.")
    if after_s:
        text += (f" Like for like ({_when(after_s)}) the coverage is "
                 f"{scores['coverage_mean']:.0%}: what a Kelvin–Voigt contact leaves then.")
    lines += ["", text, "", f"![ensemble bands]({folder}/ensemble_bands.png)", ""]
    return "\n".join(lines) + "\n"


def truck_section(summary, *, folder="truck_run"):
    """The transport section of report.md: the truck run's signal check, energy
    balance and damage by layer, from its summary.json (``summary``)."""
    e, energy, damage = summary["excitation"], summary["energy"], summary["damage"]
    z = e["axes"]["z"]
    trip = summary["sim_time_s"] - summary["settle_s"]
    layers = damage["by_layer"]
    top, bottom = max(layers, key=int), min(layers, key=int)
    most = max(layers, key=lambda k: layers[k]["dissipated_mean_J"])
    lines = [
        "## Transport: the box packed, on a truck",
        "",
        f"{summary['fruit']['n']} fruits of the calibrated material packed (touching their "
        f"neighbours and the "
        f"walls, with friction at the measured mu) on a truck: {e['profile']} "
        f"({e['source']}), a {trip:g} s trip after {summary['settle_s']:g} s of settling, "
        f"in {summary['wall_time_s']:.0f} s "
        f"(folder `{folder}/`). The synthesized signal had {z['grms_g']:.3f} Grms against the "
        f"profile's {z['target_grms_g']:.3f}, its Welch PSD within "
        f"{z['psd_max_deviation_dB']:.2f} dB of the profile over "
        f"{e['checked_band_Hz'][0]:g}–{e['checked_band_Hz'][1]:g} Hz, kurtosis "
        f"{z['kurtosis']:.2f}; the energy ledger closes to {abs(energy['balance_rel']):.1e}.",
        "",
        "| layer | impacts per fruit | largest peak force [N] | largest Hertz pressure "
        "[kPa] | energy dissipated per fruit [mJ] | damage index |",
        "|---|---|---|---|---|---|",
    ]
    for layer, v in sorted(layers.items(), key=lambda kv: int(kv[0])):
        name = "bottom" if layer == bottom else "top" if layer == top else layer
        pressure = v["max_pressure_max_Pa"]
        lines.append(f"| {name} | {v['impacts_mean']:.0f} | {v['peak_force_max_N']:.1f} | "
                     f"{'-' if pressure is None else f'{pressure / 1e3:.0f}'} | "
                     f"{1e3 * v['dissipated_mean_J']:.2f} | {v['damage_index_mean']:.2f} |")
    name = "bottom" if most == bottom else "top" if most == top else f"layer {most}"
    lines += ["", f"{damage['impacts']} impacts in all; the {name} layer absorbs the most "
              "energy. Two cautions (docs/damage.md, from 128 realizations of this "
              "signal at this and smaller steps): the peak force of a landing is about "
              "the fruit's momentum over one step, so it depends on the step; the impacts "
              "and the energies agree with 16 times smaller steps to about 2 %, so compare "
              "those. And at this step the deformation between the two layers (PCT2 and "
              "PCT3 in the run's `deformations.csv`) comes out about a fifth low with "
              "friction on the walls: a run that needs it takes 1/4096 s.", "",
              f"![damage map]({folder}/damage_map.png)", ""]
    return "\n".join(lines) + "\n"
