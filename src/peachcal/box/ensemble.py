"""``ensemble``: many replicates of the box, each a pure function of (params, scene,
seed), run on dask.distributed, summarised as bands of fruit deformation.

A replicate draws what ``vary`` names:

- ``population``: one material per fruit from the creep population (the log-normal
  of box/build._per_fruit_scales: the specimens' means, sds and k–b correlation);
- ``diameters``: the fruit diameters from the scene's distribution (mean, cv);
- ``uncertainty``: the calibrated contact inputs kn, cn and c_flow from their standard
  errors and correlations (``dem.correlations``, those of the creep parameters they
  start from: the population's across specimens, or one fit's), jointly normal,
  truncated at zero.

Seeds. One ``numpy.random.SeedSequence(seed)`` spawns one child per replicate; child i
seeds replicate i (its scene draws and, from a second child, its parameter draws), so
replicate i is the same whatever the number of workers, their order or a resume.

Execution. With no scheduler, a ``LocalCluster`` of ``workers`` processes with one
thread each (distributed sets OMP/MKL/OpenBLAS threads to 1 in its workers; Numba's
kernels are cached on disk, so each worker compiles nothing after the first run on a
machine); with ``scheduler``, the Dask cluster at that address (docs/commands.md gives
the SLURM recipe with dask-jobqueue). Replicates are submitted with ``pure=False``
(never merged) and ``retries=1`` (a failed replicate is tried once more), a few more
than the cluster has threads at a time (so the scheduler holds a window of tasks, not
all of them); one that fails twice is listed in ``ensemble.json`` under ``failed``
with its error, never dropped.

Storage. The worker returns its run in memory (a :class:`Replicate`: the box's
:class:`box.result.BoxResult` without the contact tables and the excitation record,
which the replicate's folder does not keep); the driver writes each as it arrives (a
remote worker needs no shared disk) and keeps nothing of it: the run folder's tables
into ``DIR/replicates/NNNN/`` (box.result.write_run) and its per-fruit rows, with
``replicate``, as one Parquet file ``DIR/deformations.parquet/NNNN.parquet`` of a
dataset (one schema: the columns with a unit suffix are float64; the values as the
replicate's deformations.csv holds them, box.result.as_written). A replicate is done when its
``summary.json`` and its Parquet part exist; ``resume`` runs only the others. At the
end the quantiles are read from the dataset on disk (``pct`` and ``snapshot_s`` to
find the bands, then one band's ``deformation_mm`` at a time) and ``deformations.csv``
is written batch by batch from it, so the driver's memory does not grow with the
number of replicates beyond one band's values (8 bytes per fruit and replicate).

Output (docs/formats.md): ``ensemble.json`` (the inputs, ``quantiles`` per PCT and
snapshot over every fruit of every replicate: q05, q25, q50, q75, q95, min, max, mean,
sd in mm), ``ensemble_inputs.json`` (what a resume reads: the params document, the
scene file and its hash, the options), ``deformations.parquet/``, ``deformations.csv``
(the run folder's columns plus ``replicate``) and the figures a ``render`` hook gives.
"""

import contextlib
import gc
import hashlib
import json
import math
import os
import time as wallclock
from collections import Counter, deque
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.dataset as ds
import pyarrow.parquet as pq

from peachcal import __version__
from peachcal.box.result import FLOAT_FORMAT, BoxResult, as_written, write_run
from peachcal.box.run import check_box_step, read_record, recorded_scene, simulate
from peachcal.box.scene import scene_config
from peachcal.errors import InputError
from peachcal.files import default_scene, dump_json, finite_or_null, open_atomic, write_atomic
from peachcal.params import load_params, validate_params
from peachcal.units import SUFFIX_TO_SI

__all__ = ["ENSEMBLE_RECORD", "PARTS", "QUANTILES", "REPLICATE_FILES", "VARY", "Replicate",
           "dask_client", "deformation_parts", "ensemble_quantiles", "ensemble_record",
           "local_workers", "new_ensemble", "read_ensemble_record", "replicate_done",
           "replicate_inputs", "replicate_seeds", "replicate_table", "resume_ensemble",
           "run_ensemble", "run_on_dask", "run_replicate", "store_replicate",
           "write_deformations_csv"]

#: what a replicate may draw
VARY = ("population", "diameters", "uncertainty")
#: the quantiles of ensemble.json
QUANTILES = {"q05": 0.05, "q25": 0.25, "q50": 0.5, "q75": 0.75, "q95": 0.95}
#: the contact inputs ``uncertainty`` draws from their standard errors
UNCERTAIN = ("kn", "cn", "c_flow")
#: the folder of the per-fruit table: one Parquet file per replicate
PARTS = "deformations.parquet"
#: the ensemble folder's record of its inputs (what a resume reads)
ENSEMBLE_RECORD = "ensemble_inputs.json"
RECORD_KEYS = ("params_file", "scene_file", "replicates", "vary", "seed", "snapshots",
               "settle", "dt")
#: jobs a Dask run keeps submitted at least (and twice the cluster's threads)
MIN_IN_FLIGHT = 16
#: the run folder's files a replicate's folder holds (box.result.RUN_FILES)
REPLICATE_FILES = ("deformations.csv", "fruits.csv", "damage.csv", "summary.json")


@dataclass(frozen=True, slots=True)
class Replicate:
    """One replicate's run as a worker returns it: its ``index``, the ``seed`` its scene
    was drawn with (box.run.simulate's seed), and the box's ``result``
    (box.result.BoxResult) without the contact tables and the excitation record."""

    index: int
    seed: int
    result: BoxResult


def replicate_seeds(seed, n):
    """The seed sequences of replicates 0..n-1: children of SeedSequence(seed)."""
    return np.random.SeedSequence(seed).spawn(n)


def _check_vary(vary):
    unknown = [v for v in vary if v not in VARY]
    if unknown:
        raise InputError(f"unknown `vary` {unknown[0]!r}: choose from {', '.join(VARY)}",
                         argument="vary")


def _draw_inputs(dem, rng):
    """Draw the calibrated contact inputs (UNCERTAIN, those with a standard error) of
    the dem section in place, jointly normal with their standard errors and
    ``dem.correlations`` (0 where none is recorded), truncated at zero."""
    names = [n for n in UNCERTAIN
             if isinstance(dem.get(n), dict) and dem[n].get("stderr")]
    if not names:
        return
    mean = np.array([dem[n]["value"] for n in names], dtype=float)
    sd = np.array([dem[n]["stderr"] for n in names], dtype=float)
    recorded = dem.get("correlations") or {}
    corr = np.eye(len(names))
    for i, a in enumerate(names):
        for j, b in enumerate(names):
            r = (recorded.get(a) or {}).get(b)
            if i != j and r is not None:
                corr[i, j] = r
    corr = 0.5 * (corr + corr.T)
    # correlations put together pair by pair need not be jointly valid: the nearest
    # positive semi-definite matrix (eigenvalues clipped at zero) is drawn from
    w, v = np.linalg.eigh(corr)
    cov = (v * np.clip(w, 0.0, None)) @ v.T * np.outer(sd, sd)
    values = rng.multivariate_normal(mean, cov, method="eigh")
    for name, value in zip(names, values, strict=True):
        dem[name]["value"] = float(max(value, 0.0))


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
        _draw_inputs(doc.get("dem") or {}, np.random.default_rng(draw_seq))
    scene_seed = int(scene_seq.generate_state(1)[0])
    return doc, replace(config, **changes), scene_seed


def run_replicate(params, config, vary, index, sequence, dt=None):
    """Run replicate ``index`` in memory: its :class:`Replicate`. Pure: the same inputs
    give the same numbers anywhere."""
    doc, scene, scene_seed = replicate_inputs(params, config, vary, sequence)
    result = simulate(doc, scene, seed=scene_seed, dt=dt, keep_excitation=False)
    return Replicate(index=index, seed=scene_seed,
                     result=replace(result, contacts=None, episodes=None))


# -- the ensemble folder: one replicate at a time in, bands and one CSV out ----------

def _replicate_dir(out_dir, index):
    return Path(out_dir) / "replicates" / f"{index:04d}"


def _part(out_dir, index):
    return Path(out_dir) / PARTS / f"{index:04d}.parquet"


def replicate_done(out_dir, index):
    """True when replicate ``index`` is complete in ``out_dir``: its summary.json and its
    Parquet part of the per-fruit table exist."""
    return ((_replicate_dir(out_dir, index) / "summary.json").is_file()
            and _part(out_dir, index).is_file())


def replicate_table(replicate):
    """The per-fruit rows of one :class:`Replicate` as an Arrow table: its
    deformations.csv's rows as the file holds them (box.result.as_written) with
    ``replicate`` first, every column with a unit suffix (``snapshot_s``,
    ``deformation_mm``, ...) float64, so that every part has one schema."""
    frame = as_written(replicate.result.deformations)
    frame = frame.astype({c: "float64" for c in frame.columns
                          if c.endswith(tuple(SUFFIX_TO_SI))})
    frame.insert(0, "replicate", np.int64(replicate.index))
    return pa.Table.from_pandas(frame, preserve_index=False)


def store_replicate(out_dir, replicate):
    """Write one :class:`Replicate` as it arrives: the run folder's tables
    (:data:`REPLICATE_FILES`) into ``replicates/NNNN/`` and its per-fruit rows as
    ``deformations.parquet/NNNN.parquet`` (the summary last but one, the part last:
    either missing means not done)."""
    index = replicate.index
    folder = _replicate_dir(out_dir, index)
    table = replicate_table(replicate)
    result = replicate.result
    summary = {**result.summary, "replicate": index, "scene_seed": replicate.seed}
    write_run(replace(result, summary=summary), folder, files=REPLICATE_FILES)
    part = _part(out_dir, index)
    part.parent.mkdir(exist_ok=True)
    with open_atomic(part, "wb") as fh:
        pq.write_table(table, fh)
    # what storing a replicate leaves is garbage in reference cycles (the JSON encoder's
    # closures of an indented document, pandas' frames and their Arrow buffers): freed
    # now, the driver's memory stays flat however many replicates arrive (a full
    # collection costs milliseconds; a replicate's box run, seconds)
    gc.collect()


def deformation_parts(out_dir, replicates):
    """The per-fruit table of the done replicates among 0..replicates-1 as a
    ``pyarrow.dataset.Dataset`` of their Parquet parts in replicate order (nothing read
    yet), or None when none is done."""
    parts = [str(_part(out_dir, i)) for i in range(replicates) if replicate_done(out_dir, i)]
    return ds.dataset(parts, format="parquet") if parts else None


def _band(v):
    """q05 .. q95, min, max, mean, sd and n of the values ``v`` [mm]."""
    entry = {name: float(np.quantile(v, q)) for name, q in QUANTILES.items()}
    entry.update(min=float(v.min()), max=float(v.max()), mean=float(v.mean()),
                 **finite_or_null("sd", float(v.std(ddof=1)) if v.size > 1 else math.nan,
                                  "undefined: one value"), n=int(v.size))
    return entry


def _batches(deformations, columns=None):
    """The dataset's record batches part by part, in replicate order, one part read at a
    time (the dataset's own scanner reads ahead of a slow consumer: on 1000 small parts,
    most of the table)."""
    for fragment in deformations.get_fragments():
        yield from fragment.to_batches(columns=columns)


def ensemble_quantiles(deformations):
    """{PCT: {snapshot_s: {q05 .. q95, min, max, mean, sd, n}}} in mm over every fruit of
    every replicate of the dataset ``deformations`` (:func:`deformation_parts`). Reads
    ``pct`` and ``snapshot_s`` to count the bands' values, then each band's
    ``deformation_mm`` alone into one array: memory holds one band's values, not the
    table."""
    counts = Counter()
    for batch in _batches(deformations, ["pct", "snapshot_s"]):
        per_band = pa.Table.from_batches([batch]).group_by(["pct", "snapshot_s"]).aggregate(
            [([], "count_all")])
        for row in per_band.to_pylist():
            counts[row["pct"], row["snapshot_s"]] += row["count_all"]
    out = {}
    for (pct, snap), count in sorted(counts.items()):
        values, at = np.empty(count), 0
        band = (pc.field("pct") == pct) & (pc.field("snapshot_s") == snap)
        # the scanner's batches, in order; filtered, they are small, whatever it reads ahead
        for batch in deformations.to_batches(columns=["deformation_mm"], filter=band):
            values[at:at + batch.num_rows] = batch.column(0).to_numpy()
            at += batch.num_rows
        out.setdefault(pct, {})[f"{snap:g}"] = _band(values)
    return out


def write_deformations_csv(deformations, path):
    """The ensemble's deformations.csv from the dataset ``deformations`` (None: no
    rows), written batch by batch in replicate order: the text one frame's ``to_csv``
    would give, without the frame."""
    with open_atomic(path, "w") as fh:
        if deformations is None:
            fh.write("\n")  # what an empty frame's to_csv writes
            return
        header = True
        for batch in _batches(deformations):
            batch.to_pandas().to_csv(fh, header=header, index=False, float_format=FLOAT_FORMAT)
            header = False


# -- what a resume reads --------------------------------------------------------------

def _canonical(doc):
    return json.dumps(doc, sort_keys=True, default=str)


def ensemble_record(params, params_file, scene_file, config, *, replicates, vary, seed,
                    dt):
    """The ensemble_inputs.json of a new ensemble: the params document (and the file it
    came from), the scene file and its content hash, the options."""
    scene_file = Path(scene_file).resolve()
    return {"params_file": str(Path(params_file).resolve()), "params": params,
            "scene_file": str(scene_file),
            "scene_sha256": hashlib.sha256(scene_file.read_bytes()).hexdigest(),
            "replicates": replicates, "vary": list(vary), "seed": seed,
            "snapshots": list(config.snapshots), "settle": config.settle, "dt": dt,
            "peachcal_version": __version__}


def read_ensemble_record(out_dir, params_file=None):
    """(record, params, config) of the ensemble in ``out_dir`` from its
    ensemble_inputs.json, checked: a missing folder or record, a corrupt or foreign
    record, a scene file changed or gone since, or a ``params_file`` given that differs
    from the recorded params is an InputError.

    The params are the recorded document (an ensemble folder from before peachcal
    recorded it: the file it names, or ``params_file``)."""
    out_dir = Path(out_dir)
    path, record = read_record(out_dir, ENSEMBLE_RECORD, RECORD_KEYS, kind="ensemble",
                               folder_label="an ensemble folder", owner="an ensemble's")
    recorded = record.get("params")
    if recorded is None:  # recorded by name only
        named = Path(record["params_file"])
        if not named.is_file() and params_file is None:
            raise InputError(f"the ensemble's params file {named} is gone: restore it, or "
                             "give it as `params_file`", file=path, key="params_file")
        recorded = load_params(named) if named.is_file() else None
    if params_file is not None:
        given = load_params(params_file)
        recorded = given if recorded is None else recorded
        differ = [key for key in sorted(set(given) | set(recorded), key=str)
                  if _canonical(given.get(key)) != _canonical(recorded.get(key))]
        if differ:
            raise InputError(f"differs from the params the ensemble in {out_dir} was run "
                             f"with ({record['params_file']}): resume without "
                             "`params_file`, or start a new ensemble in another folder",
                             file=params_file,
                             key=differ[0])
    params = validate_params(recorded, f"{path} (params)")
    config = recorded_scene(record, path, "ensemble")
    config.snapshots, config.settle = list(record["snapshots"]), record["settle"]
    return record, params, config



def new_ensemble(params_file, scene_file=None, *, replicates=20, vary=("population",),
                 snapshots=None, settle=None, seed=0, dt=None):
    """The :func:`run_ensemble` arguments of a new ensemble (params, config, replicates,
    vary, seed, dt and the ``record`` to write): the params file read, the scene file
    (None: the shipped one) with ``snapshots`` and ``settle`` [s]
    (:func:`box.scene.scene_config`)."""
    params = load_params(params_file)
    scene_file = Path(default_scene() if scene_file is None else scene_file)
    config = scene_config(scene_file, snapshots=snapshots, settle=settle)
    vary = tuple(vary)
    record = ensemble_record(params, params_file, scene_file, config, replicates=replicates,
                             vary=vary, seed=seed, dt=dt)
    return {"params": params, "config": config, "replicates": replicates, "vary": vary,
            "seed": seed, "dt": dt, "resume": False, "record": record}


def resume_ensemble(out_dir, params_file=None, *, replicates=None):
    """The :func:`run_ensemble` arguments that complete the ensemble in ``out_dir``: the
    params and options of its record (:func:`read_ensemble_record`; ``params_file``, if
    given, must be the recorded params). ``replicates`` (None: the recorded number) may
    grow the ensemble, not shrink it: replicate i is seeded by child i whatever their
    number, so the new ones extend it as if it had been started with them; the grown
    record is written with them."""
    inputs, params, config = read_ensemble_record(out_dir, params_file)
    record = None
    if replicates is None:
        replicates = inputs["replicates"]
    elif replicates < inputs["replicates"]:
        raise InputError(f"`replicates` {replicates} with `resume`: the ensemble has "
                         f"{inputs['replicates']}; it may grow, not shrink",
                         argument="replicates")
    else:
        record = {**inputs, "replicates": replicates}
    return {"params": params, "config": config, "replicates": replicates,
            "vary": tuple(inputs["vary"]), "seed": inputs["seed"], "dt": inputs["dt"],
            "resume": True, "record": record}


def local_workers(workers=None, scheduler=None):
    """The worker processes of a local cluster: ``workers`` (checked: 1 or more), by
    default all cores; None with a ``scheduler`` (its cluster has its own).

    Parameters
    ----------
    workers : int, optional
        The worker processes asked for.
    scheduler : str, optional
        The address of a Dask scheduler.

    Returns
    -------
    int or None

    Raises
    ------
    InputError
        ``workers`` is below 1.
    """
    if workers is not None and not workers >= 1:
        raise InputError(f"`workers` must be 1 or more, got {workers!r}", argument="workers")
    return workers or (None if scheduler else os.cpu_count() or 1)

# -- running ---------------------------------------------------------------------------

@contextlib.contextmanager
def dask_client(workers=None, scheduler=None):
    """A Dask client to ``scheduler``, or to a LocalCluster of ``workers`` processes with
    one thread each; closed (with its cluster) on leaving.

    Parameters
    ----------
    workers : int, optional
        The LocalCluster's worker processes (Dask's default when None).
    scheduler : str, optional
        The address of a running Dask scheduler; no local cluster then.

    Yields
    ------
    dask.distributed.Client
    """
    import logging

    from dask.distributed import Client, LocalCluster

    # distributed logs its start-up at INFO (nanny, workers, the dashboard's hints):
    # the command line shows a progress bar instead, and warnings stay
    logging.getLogger("distributed").setLevel(logging.ERROR)
    if scheduler:
        with Client(scheduler) as client:
            yield client
        return
    with (LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                       dashboard_address=":0", silence_logs=logging.ERROR) as cluster,
          Client(cluster) as client):
        yield client


def run_on_dask(jobs, store, *, client=None, workers=None, scheduler=None, name="job",
                progress=None, done=0, total=None):
    """Run ``jobs`` ({index: (function, args)}) on Dask, each ``pure=False`` (never
    merged) with one retry; ``store(index, result)`` is called as each arrives. Returns
    the jobs that failed twice, ``[{replicate, error}]`` in index order.

    Jobs are submitted as others finish, twice as many as the cluster has threads (at
    least ``MIN_IN_FLIGHT``) at a time: the scheduler and the driver hold that window,
    not every job's arguments.

    ``client``: used as it is; else one is made from ``scheduler`` or a LocalCluster of
    ``workers`` processes, one thread each, and closed at the end."""
    if not jobs:
        return []
    with contextlib.ExitStack() as stack:
        if client is None:
            client = stack.enter_context(dask_client(workers, scheduler))
        return _run_jobs(client, jobs, store, name, progress, done, total)


def _run_jobs(client, jobs, store, name, progress, done, total):
    """run_on_dask's work on a client."""
    from dask.distributed import as_completed

    failed = []
    pending = deque(jobs.items())
    running = {}
    queue = as_completed()

    def top_up():
        if not pending:
            return
        window = max(MIN_IN_FLIGHT, 2 * sum(client.nthreads().values()))
        while pending and len(running) < window:
            i, (fn, args) = pending.popleft()
            future = client.submit(fn, *args, key=f"peachcal-{name}-{i:05d}", pure=False,
                                   retries=1)
            running[future.key] = i
            queue.add(future)

    top_up()
    finished = done
    for future in queue:
        index = running.pop(future.key)
        if future.status == "error":
            error = future.exception()
            failed.append({"replicate": index, "error": f"{type(error).__name__}: {error}"})
        else:
            store(index, future.result())
        future.release()
        finished += 1
        if progress is not None:
            progress(finished, total if total is not None else len(jobs))
        top_up()
    return sorted(failed, key=lambda f: f["replicate"])


def run_ensemble(params, config, out_dir, *, replicates, seed=0, vary=("population",),
                 workers=None, scheduler=None, client=None, resume=False, dt=None,
                 progress=None, render=None, record=None, keep=None):
    """Run the replicates not yet done in ``out_dir``; write and return ensemble.json.

    ``client``: a dask Client to use as it is (tests pass an in-process one); else one
    is made from ``scheduler`` or a LocalCluster of ``workers`` processes.
    ``progress(done, total)`` is called as replicates arrive. ``render(deformations,
    doc)``: {file name: bytes} of figures from the per-fruit dataset
    (:func:`deformation_parts`) and ensemble.json (report.files.ensemble_figures gives
    the standard one). ``record``: the ensemble_inputs.json to write
    (:func:`ensemble_record`), once the inputs are checked. ``keep(replicate)``: called
    with each :class:`Replicate` as it arrives, once stored (close-loop takes what the
    measurement sees from it); none by default, so that the driver keeps nothing.

    Parameters
    ----------
    params : dict
        The params document (its ``dem`` section, the fruit density and, for ``vary``
        population, a creep population of 3 or more specimens).
    config : BoxConfig
        The scene (box.scene), with its snapshots [s] and settling time [s].
    out_dir : path
        The ensemble folder (replicates/NNNN/, deformations.parquet/, ensemble.json).
    replicates : int
        The number of boxes, 1 or more.
    seed : int
        The root seed: replicate i's seeds are spawned from it (:func:`replicate_seeds`).
    vary : iterable of str
        What each replicate draws, among :data:`VARY`: ``"population"`` (per-fruit
        materials), ``"diameters"``, ``"uncertainty"`` (kn [N/m], cn [N s/m], c_flow
        [N s/m] from their standard errors).
    workers : int, optional
        The processes of the LocalCluster made when neither ``client`` nor
        ``scheduler`` is given.
    scheduler : str, optional
        The address of a Dask scheduler.
    client : dask.distributed.Client, optional
        A client used as it is.
    resume : bool
        Run only the replicates not yet done in ``out_dir``.
    dt : float, optional
        The step [s] (default: the scene's run.dt_s, else automatic).
    progress, render, record, keep : optional
        As above.

    Returns
    -------
    dict
        ensemble.json's document: replicates, completed, seed, vary, workers,
        scheduler, the wall time [s], the scene, ``quantiles`` per PCT and snapshot
        (q05 ... q95, min, max, mean, sd [mm]) and the replicates that failed twice,
        with their errors.

    Raises
    ------
    InputError
        Bad params, ``replicates`` below 1, an unknown ``vary`` or a population
        without 3 specimens, an ``out_dir`` that is a file, or a step the scene's
        streamed excitation cannot take.
    """
    params = validate_params(params, "params")
    if replicates < 1:
        raise InputError(f"`replicates` must be 1 or more, got {replicates}",
                         argument="replicates")
    vary = tuple(vary)
    _check_vary(vary)
    if "population" in vary:
        pop = (params.get("creep") or {}).get("population")
        if not pop or pop.get("n_specimens", 0) < 3:
            raise InputError("`vary` population needs a creep population of 3 or more "
                             "specimens (fit-creep with several files)",
                             key="creep.population")
    out_dir = Path(out_dir)
    if out_dir.exists() and not out_dir.is_dir():
        raise InputError("names a file, expected an ensemble folder", file=out_dir)
    check_box_step(params, config, seed=seed, dt=dt)
    sequences = replicate_seeds(seed, replicates)
    done = {i for i in range(replicates) if resume and replicate_done(out_dir, i)}
    todo = [i for i in range(replicates) if i not in done]
    start = wallclock.perf_counter()
    out_dir.mkdir(parents=True, exist_ok=True)
    if record is not None:
        write_atomic(out_dir / ENSEMBLE_RECORD, dump_json(record))
    jobs = {i: (run_replicate, (params, config, vary, i, sequences[i], dt)) for i in todo}
    def store(_, replicate):
        store_replicate(out_dir, replicate)
        if keep is not None:
            keep(replicate)

    failed = run_on_dask(jobs, store,
                         client=client, workers=workers, scheduler=scheduler,
                         name=f"replicate-{seed}", progress=progress, done=len(done),
                         total=replicates)
    deformations = deformation_parts(out_dir, replicates)
    doc = {"peachcal_version": __version__, "replicates": replicates,
           "completed": 0 if deformations is None else len(deformations.files),
           "seed": seed, "vary": list(vary),
           "workers": workers if scheduler is None else None, "scheduler": scheduler,
           "wall_time_s": wallclock.perf_counter() - start, "scene": config.name,
           "quantiles": {} if deformations is None else ensemble_quantiles(deformations),
           "failed": failed}
    write_deformations_csv(deformations, out_dir / "deformations.csv")
    write_atomic(out_dir / "ensemble.json", dump_json(doc))
    if render is not None and doc["quantiles"]:
        for name, data in render(deformations, doc).items():
            write_atomic(out_dir / name, data)
    return doc
