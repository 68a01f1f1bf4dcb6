"""``ensemble``: many replicates of the box, each a pure function of (params, scene,
seed), run on dask.distributed, summarised as bands of fruit deformation.

A replicate draws what ``vary`` names:

- ``population``: one material per fruit from the creep population (the log-normal
  of box/build._per_fruit_scales: the specimens' means, sds and k–b correlation);
- ``diameters``: the fruit diameters from the scene's distribution (mean, cv);
- ``uncertainty``: the calibrated contact inputs kn, cn and c_flow from their standard
  errors (normal, independent, truncated at zero: params.yaml holds no covariance of
  the calibrated values).

Seeds. One ``numpy.random.SeedSequence(seed)`` spawns one child per replicate; child i
seeds replicate i (its scene draws and, from a second child, its parameter draws), so
replicate i is the same whatever the number of workers, their order or a resume.

Execution. With no scheduler, a ``LocalCluster`` of ``workers`` processes with one
thread each (distributed sets OMP/MKL/OpenBLAS threads to 1 in its workers; Numba's
kernels are cached on disk, so each worker compiles nothing after the first run on a
machine); with ``scheduler``, the Dask cluster at that address (docs/commands.md gives
the SLURM recipe with dask-jobqueue). Replicates are submitted with ``pure=False``
(never merged) and ``retries=1`` (a failed replicate is tried once more); one that
fails twice is listed in ``ensemble.json`` under ``failed`` with its error, never
dropped. Each result is written into ``DIR/replicates/NNNN/`` as it arrives (the
worker returns its tables; the driver writes, so a remote worker needs no shared
disk); ``resume`` runs only the replicates without a ``summary.json`` there.

Output (docs/formats.md): ``ensemble.json`` (the inputs, ``quantiles`` per PCT and
snapshot over every fruit of every replicate: q05, q25, q50, q75, q95, min, max, mean,
sd in mm), ``deformations.csv`` (the run folder's columns plus ``replicate``) and the
figures a ``render`` hook gives.
"""

import json
import shutil
import tempfile
import time as wallclock
from dataclasses import replace
from pathlib import Path

import numpy as np
import pandas as pd

from peachcal import __version__
from peachcal.box.run import run_box
from peachcal.errors import InputError
from peachcal.files import write_atomic
from peachcal.params import validate_params

__all__ = ["QUANTILES", "VARY", "box_tables", "ensemble_quantiles", "replicate_inputs",
           "replicate_seeds", "run_ensemble", "run_on_dask", "run_replicate"]

#: what a replicate may draw
VARY = ("population", "diameters", "uncertainty")
#: the quantiles of ensemble.json
QUANTILES = {"q05": 0.05, "q25": 0.25, "q50": 0.5, "q75": 0.75, "q95": 0.95}
#: the contact inputs ``uncertainty`` draws from their standard errors
UNCERTAIN = ("kn", "cn", "c_flow")


def replicate_seeds(seed, n):
    """The seed sequences of replicates 0..n-1: children of SeedSequence(seed)."""
    return np.random.SeedSequence(seed).spawn(n)


def _check_vary(vary):
    unknown = [v for v in vary if v not in VARY]
    if unknown:
        raise InputError(f"unknown --vary {unknown[0]!r}: choose from {', '.join(VARY)}",
                         key="vary")


def replicate_inputs(params, config, vary, sequence):
    """(params document, scene config, scene seed) of one replicate from its seed
    sequence: the scene's own draws (per-fruit materials, diameters) from the first
    child, the calibrated inputs' draws from the second."""
    _check_vary(vary)
    scene_seq, draw_seq = sequence.spawn(2)
    doc = json.loads(json.dumps(params))  # a copy, plain data
    changes = {}
    if "population" in vary:
        changes["material"] = "per-fruit"
    if "diameters" in vary:
        changes["diameters"] = "sampled"
    if "uncertainty" in vary:
        rng = np.random.default_rng(draw_seq)
        dem = doc.get("dem") or {}
        for name in UNCERTAIN:
            quantity = dem.get(name)
            if not isinstance(quantity, dict) or not quantity.get("stderr"):
                continue
            value = rng.normal(quantity["value"], quantity["stderr"])
            quantity["value"] = float(max(value, 0.0))
    scene_seed = int(scene_seq.generate_state(1)[0])
    return doc, replace(config, **changes), scene_seed


def box_tables(params, config, *, seed, dt=None):
    """One box run in a temporary folder, removed after: (summary, deformations.csv
    text, fruits.csv text). A worker returns these; the driver writes what it keeps."""
    folder = Path(tempfile.mkdtemp(prefix="peachcal-run-"))
    try:
        summary = run_box(params, config, folder, seed=seed, dt=dt)
        return (summary, (folder / "deformations.csv").read_text(),
                (folder / "fruits.csv").read_text())
    finally:
        shutil.rmtree(folder, ignore_errors=True)


def run_replicate(params, config, vary, index, sequence, dt=None):
    """Run replicate ``index``; returns {replicate, seed, summary, deformations (CSV
    text), fruits (CSV text)}. Pure: the same inputs give the same numbers anywhere."""
    doc, scene, scene_seed = replicate_inputs(params, config, vary, sequence)
    summary, deformations, fruits = box_tables(doc, scene, seed=scene_seed, dt=dt)
    return {"replicate": index, "seed": scene_seed, "summary": summary,
            "deformations": deformations, "fruits": fruits}


def ensemble_quantiles(frame):
    """{PCT: {snapshot_s: {q05 .. q95, min, max, mean, sd}}} in mm over every fruit of
    every replicate in ``frame`` (deformations.csv with ``replicate``)."""
    out = {}
    for (pct, snap), group in frame.groupby(["pct", "snapshot_s"]):
        v = group.deformation_mm.to_numpy(dtype=float)
        entry = {name: float(np.quantile(v, q)) for name, q in QUANTILES.items()}
        entry.update(min=float(v.min()), max=float(v.max()), mean=float(v.mean()),
                     sd=float(v.std(ddof=1)) if v.size > 1 else 0.0, n=int(v.size))
        out.setdefault(pct, {})[f"{snap:g}"] = entry
    return out


def _replicate_dir(out_dir, index):
    return Path(out_dir) / "replicates" / f"{index:04d}"


def _store(out_dir, result):
    folder = _replicate_dir(out_dir, result["replicate"])
    folder.mkdir(parents=True, exist_ok=True)
    write_atomic(folder / "deformations.csv", result["deformations"])
    write_atomic(folder / "fruits.csv", result["fruits"])
    summary = {**result["summary"], "replicate": result["replicate"],
               "scene_seed": result["seed"]}
    write_atomic(folder / "summary.json", json.dumps(summary, indent=2) + "\n")


def _client(workers, scheduler):
    import logging

    from dask.distributed import Client, LocalCluster

    # distributed logs its start-up at INFO (nanny, workers, the dashboard's hints):
    # the command line shows a progress bar instead, and warnings stay
    logging.getLogger("distributed").setLevel(logging.ERROR)
    if scheduler:
        return Client(scheduler), None
    cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                           dashboard_address=":0", silence_logs=logging.ERROR)
    return Client(cluster), cluster


def run_on_dask(jobs, store, *, client=None, workers=None, scheduler=None, name="job",
                progress=None, done=0, total=None):
    """Run ``jobs`` ({index: (function, args)}) on Dask, each ``pure=False`` (never
    merged) with one retry; ``store(index, result)`` is called as each arrives. Returns
    the jobs that failed twice, ``[{replicate, error}]`` in index order.

    ``client``: used as it is; else one is made from ``scheduler`` or a LocalCluster of
    ``workers`` processes, one thread each, and closed at the end."""
    from dask.distributed import as_completed

    failed = []
    if not jobs:
        return failed
    own = None
    if client is None:
        client, own = _client(workers, scheduler)
    try:
        futures = {client.submit(fn, *args, key=f"peachcal-{name}-{i:05d}", pure=False,
                                 retries=1): i for i, (fn, args) in jobs.items()}
        finished = done
        for future in as_completed(futures):
            index = futures[future]
            if future.status == "error":
                error = future.exception()
                failed.append({"replicate": index, "error": f"{type(error).__name__}: {error}"})
            else:
                store(index, future.result())
            future.release()
            finished += 1
            if progress is not None:
                progress(finished, total if total is not None else len(jobs))
    finally:
        if own is not None:
            client.close()
            own.close()
    return sorted(failed, key=lambda f: f["replicate"])


def run_ensemble(params, config, out_dir, *, replicates, seed=0, vary=("population",),
                 workers=None, scheduler=None, client=None, resume=False, dt=None,
                 progress=None, render=None):
    """Run the replicates not yet in ``out_dir``; write and return ensemble.json.

    ``client``: a dask Client to use as it is (tests pass an in-process one); else one
    is made from ``scheduler`` or a LocalCluster of ``workers`` processes.
    ``progress(done, total)`` is called as replicates arrive. ``render(frame, doc)``:
    {file name: bytes} of figures (report.files.ensemble_figures gives the standard
    one).
    """
    params = validate_params(params, "params")
    if replicates < 1:
        raise InputError("--replicates must be 1 or more", key="replicates")
    vary = tuple(vary)
    _check_vary(vary)
    if "population" in vary:
        pop = (params.get("creep") or {}).get("population")
        if not pop or pop.get("n_specimens", 0) < 3:
            raise InputError("--vary population needs a creep population of 3 or more "
                             "specimens (fit-creep with several files)",
                             key="creep.population")
    out_dir = Path(out_dir)
    if out_dir.exists() and not out_dir.is_dir():
        raise InputError("names a file, expected an ensemble folder", file=out_dir)
    sequences = replicate_seeds(seed, replicates)
    done = {i for i in range(replicates)
            if resume and (_replicate_dir(out_dir, i) / "summary.json").is_file()}
    todo = [i for i in range(replicates) if i not in done]
    start = wallclock.perf_counter()
    if todo:
        out_dir.mkdir(parents=True, exist_ok=True)
    jobs = {i: (run_replicate, (params, config, vary, i, sequences[i], dt)) for i in todo}
    failed = run_on_dask(jobs, lambda i, result: _store(out_dir, result), client=client,
                         workers=workers, scheduler=scheduler, name=f"replicate-{seed}",
                         progress=progress, done=len(done), total=replicates)
    frames = []
    for i in range(replicates):
        path = _replicate_dir(out_dir, i) / "deformations.csv"
        if path.is_file():
            frame = pd.read_csv(path)
            frame.insert(0, "replicate", i)
            frames.append(frame)
    frame = pd.concat(frames, ignore_index=True) if frames else pd.DataFrame()
    doc = {"peachcal_version": __version__, "replicates": replicates,
           "completed": len(frames), "seed": seed, "vary": list(vary),
           "workers": workers if scheduler is None else None, "scheduler": scheduler,
           "wall_time_s": wallclock.perf_counter() - start,
           "scene": config.name, "quantiles": ensemble_quantiles(frame) if len(frame) else {},
           "failed": failed}
    out_dir.mkdir(parents=True, exist_ok=True)
    write_atomic(out_dir / "deformations.csv", frame.to_csv(index=False, float_format="%.6g"))
    write_atomic(out_dir / "ensemble.json", json.dumps(doc, indent=2, allow_nan=False) + "\n")
    if render is not None and len(frame):
        for name, data in render(frame, doc).items():
            write_atomic(out_dir / name, data)
    return doc
