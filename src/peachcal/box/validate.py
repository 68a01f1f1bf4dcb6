"""``validate``: a box run against measured deformations, with the paper's metrics.

Two kinds of measured file (box.measured):

- per fruit: ``duration_s, pct, layer, position, deformation_mm[, replicate]``
  (replicates are averaged). Simulated and measured values pair by position; the
  events are then sorted by the measured value, as in the paper's Figures 4-12.
  Metrics per PCT and duration: RMSE, R² (1 - SS_res/SS_tot of the simulation as a
  prediction of the measurement), r2_trend (squared correlation of the pairs, the
  R² of a trend line through them: the paper's Table 1 does not say which it
  used), and the shares of events within 0.2 mm, underestimated (simulated below
  measured by more than 0.2 mm) and overestimated by more than 0.2 mm.
- ranges (the paper's published summary, data/box/pinto2018_ranges.csv):
  ``duration_s, pct, exp_min_mm, exp_max_mm, sim_min_mm, sim_max_mm``. Without
  per-fruit values only ranges compare: the overlap of the simulated and measured
  intervals (intersection over union), the share of the measured range the
  simulated one covers, and whether it lies inside; for peachcal and for the
  paper's YADE.

The observable (as in close-loop, box.observable): a measured file's
``# measured_after_s`` (the time from the end of the test to the measurement; the
paper: 24 h) makes ``metrics`` compare what remains of the simulated deformation then
(permanent + recoverable · exp(-t/τ), τ the fruit's slowest retardation time from the
run's fruits.csv and, when the run folder has a run.json, its params), like for like;
the deformation under load at the end of the test, the paper's comparison, is reported
beside it as ``under_load_metrics``. Without it (or 0) ``metrics`` are under load and
there is no ``under_load_metrics``.
"""

import json
import math
from pathlib import Path

import numpy as np

from peachcal.box.measured import read_measured, with_position
from peachcal.box.observable import observable, observed_replicates, retardation_times
from peachcal.box.result import read_deformations
from peachcal.box.run import read_run_json
from peachcal.errors import InputError
from peachcal.files import finite_or_null
from peachcal.paper import TOLERANCE_MM

__all__ = ["BAND_ALPHA", "ensemble_fruit_scores", "ensemble_range_scores", "is_ensemble",
           "observed_ensemble", "per_fruit_metrics", "range_metrics", "read_run",
           "run_params", "validate"]

#: the ensemble's central band: 1 - BAND_ALPHA = 90 % (q05-q95)
BAND_ALPHA = 0.1


def read_run(run_dir):
    """deformations.csv of a run folder (box.result.read_deformations).

    Parameters
    ----------
    run_dir : path
        A simulate-box run folder.

    Returns
    -------
    DataFrame
        One row per fruit, contact point and snapshot: ``snapshot_s`` [s], fruit_id,
        layer, row, col, pct, ``deformation_mm`` and ``permanent_mm`` [mm].

    Raises
    ------
    InputError
        The folder has no deformations.csv.
    """
    return read_deformations(run_dir)


def run_params(run_dir):
    """The params a run was made with, from its run.json (written by simulate-box,
    read by box.run.read_run_json); {} when the folder has none (box.run.run_box called
    without a record): the retardation times then come from fruits.csv alone.

    Parameters
    ----------
    run_dir : path
        A simulate-box run folder.

    Returns
    -------
    dict
        The params document of its run.json, or {}.

    Raises
    ------
    InputError
        run.json is there but cannot be read.
    """
    try:
        _, record = read_run_json(run_dir)
    except (OSError, ValueError) as err:
        raise InputError(f"unreadable run.json: {err}", file=Path(run_dir) / "run.json") \
            from None
    if record is None:
        return {}
    params = record.get("params") if isinstance(record, dict) else None
    return params if isinstance(params, dict) else {}


def is_ensemble(run_dir):
    """True for an ``ensemble`` folder (ensemble.json and its replicates).

    Parameters
    ----------
    run_dir : path
        A run or ensemble folder.

    Returns
    -------
    bool
    """
    return (Path(run_dir) / "ensemble.json").is_file()


def _ensemble_params(run_dir):
    """The params an ensemble was run with (its ensemble_inputs.json), or {}."""
    path = Path(run_dir) / "ensemble_inputs.json"
    try:
        from peachcal.params import load_params

        return load_params(json.loads(path.read_text())["params_file"])
    except (OSError, ValueError, KeyError, InputError):
        return {}


def observed_ensemble(run_dir, after_s, params=None):
    """(every replicate's deformations as the measurement sees them, with ``replicate``;
    the slowest retardation time [s] over the replicates, or None when ``after_s`` is 0).
    ``params``: those the ensemble was run with (default: its ensemble_inputs.json).

    Parameters
    ----------
    run_dir : path
        An ensemble folder (its replicates/NNN run folders; those without a
        summary.json, unfinished, are left out).
    after_s : float
        The time from the end of the test to the measurement [s]; 0: the deformation
        under load.
    params : dict, optional
        The params the ensemble was run with, for the fruits' retardation times.

    Returns
    -------
    members : DataFrame
        Every completed replicate's deformations.csv rows (``deformation_mm`` [mm] as
        the measurement sees it, ``under_load_mm`` [mm] beside it when ``after_s``),
        with a ``replicate`` column.
    tau : float or None
        The slowest retardation time over the replicates [s]; None when ``after_s``
        is 0.

    Raises
    ------
    InputError
        No replicate is complete.
    """
    if params is None:
        params = _ensemble_params(run_dir) if after_s else {}
    folders = sorted((Path(run_dir) / "replicates").glob("[0-9]*"))
    members, tau = observed_replicates([(int(f.name), f) for f in folders
                                        if (f / "summary.json").is_file()], params, after_s)
    if members is None:
        raise InputError("an ensemble folder without a completed replicate", file=run_dir)
    return members, tau


def _observed(run_dir, after_s):
    """(deformations as the measurement sees them, slowest retardation time [s] or None)."""
    run_dir = Path(run_dir)
    if is_ensemble(run_dir):
        return observed_ensemble(run_dir, after_s)
    if not after_s:
        return read_run(run_dir), None
    read_run(run_dir)  # the folder check, with its message
    if not (run_dir / "fruits.csv").is_file():
        raise InputError("no fruits.csv: the measured file's measured_after_s needs the "
                         "fruits' retardation times; rerun simulate-box", file=run_dir)
    params = run_params(run_dir)
    tau = float(np.max(list(retardation_times(run_dir, params).values())))
    return observable(run_dir, params, after_s), tau


def _metrics(kind, sim, measured):
    return (per_fruit_metrics(sim, measured) if kind == "per-fruit"
            else range_metrics(sim, measured))


def _overall(metrics):
    diffs = [np.array(m["events"]["simulated_mm"]) - np.array(m["events"]["measured_mm"])
             for per in metrics.values() for m in per.values()]
    alld = np.concatenate(diffs)
    return {"n": int(alld.size),
            "share_within_0.2mm": float(np.mean(np.abs(alld) <= TOLERANCE_MM)),
            "share_under_0.2mm": float(np.mean(alld < -TOLERANCE_MM)),
            "share_over_0.2mm": float(np.mean(alld > TOLERANCE_MM))}


def per_fruit_metrics(sim, exp):
    """The paper's per-fruit metrics per PCT and duration: simulated and measured
    deformations paired by layer and position (measured replicates averaged), sorted by
    the measured value.

    Parameters
    ----------
    sim : DataFrame
        The run's deformations (:func:`read_run`): ``snapshot_s`` [s], layer, row, col,
        pct, ``deformation_mm`` [mm].
    exp : DataFrame
        The measured per-fruit file (box.measured.read_measured): ``duration_s`` [s],
        pct, layer, position, ``deformation_mm`` [mm].

    Returns
    -------
    dict
        {pct: {duration (``f"{d:g}"``): {n, rmse_mm [mm], r2, r2_trend (null with a
        ``_reason`` when undefined), share_within_0.2mm, share_under_0.2mm,
        share_over_0.2mm, events: {measured_mm, simulated_mm} [mm]}}}; a duration
        that is no snapshot of the run, or with no pair, is left out.
    """
    exp = (exp.groupby(["duration_s", "pct", "layer", "position"], as_index=False)
           .deformation_mm.mean())
    sim = with_position(sim)
    metrics = {}
    for (duration, pct), e in exp.groupby(["duration_s", "pct"]):
        s = sim[(np.isclose(sim.snapshot_s, duration)) & (sim.pct == pct)]
        if s.empty:
            continue
        pairs = e.merge(s[["layer", "position", "deformation_mm"]], on=["layer", "position"],
                        suffixes=("_exp", "_sim")).sort_values("deformation_mm_exp")
        x, y = pairs.deformation_mm_exp.to_numpy(), pairs.deformation_mm_sim.to_numpy()
        if not len(x):
            continue  # no measured position at a fruit of the run: nothing to compare
        diff = y - x
        ss_tot = float(np.sum((x - x.mean()) ** 2))
        r = np.corrcoef(x, y)[0, 1] if len(x) > 2 and np.std(y) > 0 and np.std(x) > 0 else np.nan
        metrics.setdefault(pct, {})[f"{duration:g}"] = {
            "n": len(x),
            "rmse_mm": float(np.sqrt(np.mean(diff**2))),
            **finite_or_null("r2", float(1 - np.sum(diff**2) / ss_tot) if ss_tot > 0
                             else math.nan,
                             "undefined: the measured values are all equal (no variance "
                             "to explain)"),
            **finite_or_null("r2_trend", float(r**2),
                             "undefined: fewer than 3 pairs, or the measured or the "
                             "simulated values are all equal"),
            "share_within_0.2mm": float(np.mean(np.abs(diff) <= TOLERANCE_MM)),
            "share_under_0.2mm": float(np.mean(diff < -TOLERANCE_MM)),
            "share_over_0.2mm": float(np.mean(diff > TOLERANCE_MM)),
            "events": {"measured_mm": x.tolist(), "simulated_mm": y.tolist()},
        }
    return metrics


def _overlap(a0, a1, b0, b1):
    inter = max(0.0, min(a1, b1) - max(a0, b0))
    union = max(a1, b1) - min(a0, b0)
    return inter / union if union > 0 else 1.0


def _covered(a0, a1, b0, b1):
    """Share of the measured range [b0, b1] that the simulated range [a0, a1] covers."""
    inter = max(0.0, min(a1, b1) - max(a0, b0))
    return inter / (b1 - b0) if b1 > b0 else float(a0 <= b0 <= a1)


def range_metrics(sim, ranges):
    """The simulated range of deformations against measured ranges, per PCT and
    duration (the paper's published summary).

    Parameters
    ----------
    sim : DataFrame
        The run's deformations (:func:`read_run`): ``snapshot_s`` [s], pct,
        ``deformation_mm`` [mm].
    ranges : DataFrame
        The measured ranges file (box.measured.read_measured): ``duration_s`` [s], pct,
        ``exp_min_mm``, ``exp_max_mm`` [mm] and, optionally, the paper's YADE range
        ``sim_min_mm``, ``sim_max_mm`` [mm].

    Returns
    -------
    dict
        {pct: {duration (``f"{d:g}"``): {sim_min_mm, sim_max_mm, exp_min_mm,
        exp_max_mm [mm], range_overlap (intersection over union), measured_range_covered
        (share), inside_measured_range, mean_minus_measured_midpoint_mm [mm] and, with
        the paper's range, paper_sim_range_overlap, paper_sim_measured_range_covered}}};
        a duration that is no snapshot of the run is left out.
    """
    metrics = {}
    for _, r in ranges.iterrows():
        s = sim[np.isclose(sim.snapshot_s, r.duration_s) & (sim.pct == r.pct)]
        if s.empty:
            continue
        lo, hi = float(s.deformation_mm.min()), float(s.deformation_mm.max())
        entry = {"sim_min_mm": lo, "sim_max_mm": hi,
                 "exp_min_mm": float(r.exp_min_mm), "exp_max_mm": float(r.exp_max_mm),
                 "range_overlap": _overlap(lo, hi, r.exp_min_mm, r.exp_max_mm),
                 "measured_range_covered": _covered(lo, hi, r.exp_min_mm, r.exp_max_mm),
                 "inside_measured_range": bool(r.exp_min_mm <= lo and hi <= r.exp_max_mm),
                 "mean_minus_measured_midpoint_mm":
                     float(s.deformation_mm.mean() - (r.exp_min_mm + r.exp_max_mm) / 2)}
        if "sim_min_mm" in r and np.isfinite(r.get("sim_min_mm", np.nan)):
            entry["paper_sim_range_overlap"] = _overlap(r.sim_min_mm, r.sim_max_mm,
                                                        r.exp_min_mm, r.exp_max_mm)
            entry["paper_sim_measured_range_covered"] = _covered(
                r.sim_min_mm, r.sim_max_mm, r.exp_min_mm, r.exp_max_mm)
        metrics.setdefault(r.pct, {})[f"{r.duration_s:g}"] = entry
    return metrics


def _interval_score(obs, lower, upper, alpha=BAND_ALPHA):
    import scoringrules

    return float(np.mean(scoringrules.interval_score(np.asarray(obs, float),
                                                     np.asarray(lower, float),
                                                     np.asarray(upper, float), alpha)))


def _crps(obs, ensemble):
    """Mean CRPS [mm] of observations ``obs`` (n,) against ensembles (n, m)."""
    import scoringrules

    return float(np.mean(scoringrules.crps_ensemble(np.asarray(obs, float),
                                                    np.asarray(ensemble, float))))


def ensemble_range_scores(sim, ranges, alpha=BAND_ALPHA):
    """An ensemble (``sim`` with ``replicate``) against measured ranges, per PCT and
    duration: the 90 % band of fruit deformation over every fruit of every replicate and
    the share of the measured range it covers (``coverage``); and the measured range's
    ends against the replicates' simulated ranges: each replicate's smallest and
    largest deformation form an ensemble of minima and of maxima, scored by the interval
    score of their 90 % interval and by CRPS (scoringrules), in mm.

    Parameters
    ----------
    sim : DataFrame
        Every replicate's deformations (:func:`observed_ensemble`): ``snapshot_s`` [s],
        pct, ``deformation_mm`` [mm], replicate.
    ranges : DataFrame
        The measured ranges: ``duration_s`` [s], pct, ``exp_min_mm``, ``exp_max_mm``
        [mm].
    alpha : float
        The band's central share is 1 - ``alpha`` (default :data:`BAND_ALPHA`, 90 %).

    Returns
    -------
    dict
        {pct: {duration: {band_q05_mm, band_q95_mm [mm], coverage (share), replicates,
        min and max: {measured_mm, sim_q05_mm, sim_q95_mm [mm], inside,
        interval_score_mm, crps_mm [mm]}}}}.
    """
    out = {}
    for _, r in ranges.iterrows():
        s = sim[np.isclose(sim.snapshot_s, r.duration_s) & (sim.pct == r.pct)]
        if s.empty:
            continue
        lo, hi = np.quantile(s.deformation_mm, [alpha / 2, 1 - alpha / 2])
        per = s.groupby("replicate").deformation_mm
        ends = {}
        for name, measured, values in (("min", r.exp_min_mm, per.min().to_numpy()),
                                       ("max", r.exp_max_mm, per.max().to_numpy())):
            q_lo, q_hi = np.quantile(values, [alpha / 2, 1 - alpha / 2])
            ends[name] = {"measured_mm": float(measured), "sim_q05_mm": float(q_lo),
                          "sim_q95_mm": float(q_hi),
                          "inside": bool(q_lo <= measured <= q_hi),
                          "interval_score_mm": _interval_score([measured], [q_lo], [q_hi],
                                                               alpha),
                          "crps_mm": _crps([measured], values[None, :])}
        out.setdefault(r.pct, {})[f"{r.duration_s:g}"] = {
            "band_q05_mm": float(lo), "band_q95_mm": float(hi),
            "coverage": _covered(lo, hi, r.exp_min_mm, r.exp_max_mm),
            "replicates": int(per.ngroups), **ends}
    return out


def ensemble_fruit_scores(sim, exp, alpha=BAND_ALPHA):
    """An ensemble against per-fruit measurements, per PCT and duration: each measured
    fruit (position) against its replicates' deformations there: ``coverage`` (share
    of measured values inside their 90 % band), mean ``interval_score_mm`` and mean
    ``crps_mm`` (scoringrules).

    Parameters
    ----------
    sim : DataFrame
        Every replicate's deformations (:func:`observed_ensemble`): ``snapshot_s`` [s],
        layer, row, col, pct, ``deformation_mm`` [mm], replicate.
    exp : DataFrame
        The measured per-fruit file: ``duration_s`` [s], pct, layer, position,
        ``deformation_mm`` [mm] (replicates averaged).
    alpha : float
        The band's central share is 1 - ``alpha`` (default :data:`BAND_ALPHA`, 90 %).

    Returns
    -------
    dict
        {pct: {duration: {n, replicates, coverage (share), interval_score_mm [mm],
        crps_mm [mm]}}}.
    """
    exp = (exp.groupby(["duration_s", "pct", "layer", "position"], as_index=False)
           .deformation_mm.mean())
    sim = with_position(sim)
    out = {}
    for (duration, pct), e in exp.groupby(["duration_s", "pct"]):
        s = sim[np.isclose(sim.snapshot_s, duration) & (sim.pct == pct)]
        if s.empty:
            continue
        wide = s.pivot_table(index=["layer", "position"], columns="replicate",
                             values="deformation_mm")
        pairs = e.set_index(["layer", "position"]).join(wide, how="inner")
        obs = pairs.deformation_mm.to_numpy()
        members = pairs.drop(columns=["duration_s", "pct", "deformation_mm"]).to_numpy()
        lo = np.quantile(members, alpha / 2, axis=1)
        hi = np.quantile(members, 1 - alpha / 2, axis=1)
        out.setdefault(pct, {})[f"{duration:g}"] = {
            "n": int(obs.size), "replicates": int(members.shape[1]),
            "coverage": float(np.mean((obs >= lo) & (obs <= hi))),
            "interval_score_mm": _interval_score(obs, lo, hi, alpha),
            "crps_mm": _crps(obs, members)}
    return out


def _ensemble_scores(kind, sim, measured):
    scores = (ensemble_fruit_scores(sim, measured) if kind == "per-fruit"
              else ensemble_range_scores(sim, measured))
    entries = [e for per in scores.values() for e in per.values()]
    return {"band": f"{1 - BAND_ALPHA:.0%} (q05-q95)", "per_pct": scores,
            "coverage_mean": float(np.mean([e["coverage"] for e in entries]))
            if entries else None}


def _ensemble_median(sim):
    """One value per fruit and snapshot: the median over the replicates (the ensemble's
    central prediction, for the paper's per-fruit metrics)."""
    keys = ["snapshot_s", "fruit_id", "layer", "row", "col", "pct"]
    columns = [c for c in ("deformation_mm", "permanent_mm", "under_load_mm") if c in sim]
    return sim.groupby(keys, as_index=False)[columns].median()


def validate(run_dir, measured_path):
    """The validate document: kind, the observable, metrics per PCT and duration (like
    for like: what the measurement sees), ``under_load_metrics`` when the measurement
    was taken after the test (the paper's comparison), and the inputs.

    Parameters
    ----------
    run_dir : path
        A simulate-box run folder, or an ``ensemble`` folder (its replicates scored as
        an ensemble, their median taken for the per-fruit metrics).
    measured_path : path
        The measured file (box.measured): per fruit (``duration_s``, pct, layer,
        position, ``deformation_mm``) or ranges (``exp_min_mm``, ``exp_max_mm``),
        deformations in mm, with an optional ``# measured_after_s:`` [s].

    Returns
    -------
    doc : dict
        The validate document: kind, run, measured, ``measured_after_s`` [s], the
        observable, ``tolerance_mm`` [mm], ``metrics`` (:func:`per_fruit_metrics` or
        :func:`range_metrics`), ``durations_not_simulated_s`` [s]; with
        ``measured_after_s``, ``retardation_s`` [s] and ``under_load_metrics``; per
        fruit, ``overall``; an ensemble, ``ensemble`` (replicates, band, scores).
    measured : DataFrame
        The measured file as read, deformations in mm.

    Raises
    ------
    InputError
        The measured file or the run folder is bad or incomplete, or no measured
        duration is a snapshot of the run.
    """
    kind, measured = read_measured(measured_path)
    after_s = float(measured.attrs.get("metadata", {}).get("measured_after_s", 0.0) or 0.0)
    sim, tau = _observed(run_dir, after_s)
    ensemble = sim if "replicate" in sim.columns else None
    if ensemble is not None and kind == "per-fruit":
        sim = _ensemble_median(ensemble)
    metrics = _metrics(kind, sim, measured)
    durations = sorted({float(d) for d in measured.duration_s})
    snapshots = sorted({float(t) for t in sim.snapshot_s})
    if not metrics:
        raise InputError(f"no measured duration ({', '.join(f'{d:g}' for d in durations)} s) "
                         f"is a snapshot of the run ({', '.join(f'{t:g}' for t in snapshots)}"
                         " s): run simulate-box with those snapshots", file=measured_path,
                         key="duration_s")
    doc = {"kind": kind, "run": str(run_dir), "measured": str(measured_path),
           "measured_after_s": after_s,
           "observable": (f"what remains {after_s:g} s after the test (permanent + "
                          f"recoverable x exp(-t/τ), τ ≤ {tau:.3g} s)" if after_s else
                          "the deformation under load at the end of the test"),
           "tolerance_mm": TOLERANCE_MM, "metrics": metrics,
           "durations_not_simulated_s": [d for d in durations
                                         if not any(np.isclose(d, t) for t in snapshots)]}
    if after_s:
        doc["retardation_s"] = tau
        doc["under_load_metrics"] = _metrics(
            kind, sim.assign(deformation_mm=sim.under_load_mm), measured)
    if kind == "per-fruit":
        doc["overall"] = _overall(metrics)
        if after_s:
            doc["under_load_overall"] = _overall(doc["under_load_metrics"])
    if ensemble is not None:
        doc["ensemble"] = {"replicates": int(ensemble.replicate.nunique()),
                           **_ensemble_scores(kind, ensemble, measured)}
        if after_s:
            doc["ensemble"]["under_load"] = _ensemble_scores(
                kind, ensemble.assign(deformation_mm=ensemble.under_load_mm), measured)
    return doc, measured
