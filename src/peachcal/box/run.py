"""``simulate-box``: the paper's box of peaches on a vibrating table, for hours.

A scene file (data/scenes/pinto2018.yaml) says the box, the layout, the fruit
diameters, the excitation and the run; params.yaml gives the calibrated contact
inputs (``dem``) and the fruit density. The run settles the fruits under gravity,
then vibrates the box and takes snapshots of the deformation at three contact points
per column: PCT1 (lower fruit on the box bottom), PCT2 (upper side of the lower
fruit) and PCT3 (lower side of the upper fruit). It checkpoints and resumes.

:func:`simulate` returns the run as a :class:`box.result.BoxResult` in memory (with a
folder, it checkpoints there as it goes); :func:`box.result.write_run` writes it into a
run folder (docs/formats.md): deformations.csv, fruits.csv, summary.json, the damage
tables, the excitation's record, the figures a ``render`` hook gives it and, when
asked, the VTK series. :func:`run_box` does both. run.json (the inputs, what a resume
reads) and checkpoint.npz are the run's own: written as it starts and as it goes.
"""

import hashlib
import json
import time as wallclock
from pathlib import Path

import numpy as np
import pandas as pd

from peachcal import __version__
from peachcal.box.build import build_box
from peachcal.box.damage import compliance_share, damage_tables
from peachcal.box.excitation import excitation_of
from peachcal.box.frames import body_frame, stack_height
from peachcal.box.result import BodyFrame, BoxResult, write_run
from peachcal.box.scene import BruiseModel, load_scene, scene_config
from peachcal.dem.run import Simulation
from peachcal.dem.scene import PackedScene
from peachcal.errors import InputError
from peachcal.files import default_scene, dump_json, finite_or_null, open_atomic, write_atomic
from peachcal.params import as_params, load_params, validate_params

__all__ = ["RUN_RECORD", "box_step", "check_box_step", "check_stream_step", "deformations",
           "fingerprint", "new_run", "read_json_record", "read_run_json", "read_run_record",
           "run_box", "run_record", "simulate"]


def _share(k_self, k_other):
    """box.damage.compliance_share of two numbers, as a number."""
    return float(compliance_share(k_self, k_other))


def deformations(packed, table, config, snapshot):
    """Rows of deformations.csv for the current state."""
    rows = []
    wall_kn = config.wall_kn
    above = {int(b): i for i, b in enumerate(table.below) if b >= 0}
    for i in range(len(table.layer)):
        base = {"snapshot_s": snapshot, "fruit_id": i + 1, "layer": int(table.layer[i]),
                "row": int(table.row[i]), "col": int(table.col[i])}
        contacts = []
        kn, c_flow = table.kn, table.c_flow
        if table.below[i] < 0:
            slot = packed.slot_of(i, 0, wall=True)
            # the wood has no flow dashpot: the fruit takes all of the bottom's flow
            contacts.append(("PCT1", slot, _share(kn[i], wall_kn), 1.0))
            if i in above:
                j = above[i]
                contacts.append(("PCT2", packed.slot_of(i, j), _share(kn[i], kn[j]),
                                 _share(c_flow[i], c_flow[j])))
        else:
            j = int(table.below[i])
            contacts.append(("PCT3", packed.slot_of(i, j), _share(kn[i], kn[j]),
                             _share(c_flow[i], c_flow[j])))
        for pct, slot, share, flow_share in contacts:
            a, b, wall = int(packed.slot_a[slot]), int(packed.slot_b[slot]), \
                bool(packed.slot_wall[slot])
            overlap = max(packed.overlap(a, b, wall), 0.0)
            flow = min(float(packed.dflow[slot]), overlap)
            # the elastic part splits by compliance, the flow by flow viscosity
            deformation = (overlap - flow) * share + flow * flow_share
            rows.append({**base, "pct": pct, "deformation_mm": deformation * 1e3,
                         "permanent_mm": flow * flow_share * 1e3})
    return rows


def _damage_summary(damage, episodes, model):
    """summary.json's ``damage``: the box's totals and the means per layer."""
    by_layer = {}
    for layer, group in damage.groupby("layer"):
        by_layer[str(int(layer))] = {
            "peak_force_max_N": float(group.peak_force_N.max()),
            **_pressure(group.max_pressure_Pa.max()),
            "dissipated_mean_J": float(group.dissipated_J.mean()),
            "impacts_mean": float(group.impacts.mean()),
            "damage_index_mean": float(group.damage_index.mean())}
        if model is not None:
            by_layer[str(int(layer))]["bruised"] = int(group.bruised.sum())
    out = {"episodes": len(episodes), "impacts": int(episodes.impact.sum()),
           "dissipated_J": float(damage.dissipated_J.sum()),
           "peak_force_max_N": float(damage.peak_force_N.max()),
           **_pressure(damage.max_pressure_Pa.max()),
           "by_layer": by_layer, "bruise_model": None}
    if model is not None:
        out["bruise_model"] = model.model_dump()
        out["bruised"] = int(damage.bruised.sum())
    return out


def check_stream_step(scene, dt):
    """The step, given (``dt``) or automatic (None), must be a streamed excitation's
    sample period: one step per sample. A longer one would skip samples; a shorter one
    would see the wall's velocity jump at every sample, since the signal is linear
    between its samples (on the truck scene at a quarter of its step that artefact
    doubles the bottom fruits' impacts: docs/damage.md). InputError else, with the step
    or the sample rate that fits."""
    for wall in scene.walls:
        if wall.kind != "stream":
            continue
        step = scene.auto_dt() if dt is None else dt
        period = f"1/{wall.frequency:g} s"
        ratio = 1.0 / (wall.frequency * step)
        if abs(ratio - round(ratio)) > 1e-9 * ratio or round(ratio) < 1:
            # (the automatic step is always a whole fraction of the period)
            raise InputError(f"dt = {step:g} s is not the excitation's sample period {period}: "
                             f"use that step, or synthesize the signal at the step's rate "
                             f"(excitation.sample_rate_Hz: {1.0 / step:g}, if that is a rate "
                             f"the signal may have)", key="run.dt_s")
        if round(ratio) > 1:
            what = (f"the automatic step ({step:g} s, what the contacts' periods ask for)"
                    if dt is None else f"dt = {step:g} s")
            fix = (f"give run.dt_s: {1.0 / wall.frequency:.12g} (one step per sample, as the "
                   f"shipped truck scene does; the scheme is stable there) or synthesize"
                   if dt is None else "synthesize")
            raise InputError(f"{what} is shorter than the excitation's sample period {period}: "
                             f"the signal is linear between its samples, so the wall's "
                             f"velocity would jump at every sample (an artefact, not "
                             f"vibration); {fix} the signal at the step's rate "
                             f"(excitation.sample_rate_Hz: {1.0 / step:g}; a new realization "
                             f"of the same profile)", key="run.dt_s")
        return


def box_step(config, dt=None):
    """The step of a box run [s]: ``dt`` when given (checked: positive), else the
    scene's run.dt_s (None: automatic)."""
    if dt is not None and not dt > 0:
        raise InputError(f"`dt` must be positive, got {dt!r}", argument="dt")
    return dt if dt is not None else config.dt


def check_box_step(params, config, *, seed=0, dt=None):
    """:func:`box_step` and check_stream_step for the box of ``config``, before any box
    runs: a command that runs many boxes (ensemble, sensitivity) refuses a step the
    signal cannot take once, instead of every run failing on the cluster."""
    step = box_step(config, dt)
    if excitation_of(config).streamed:
        check_stream_step(build_box(config, params, seed, vibrating=True)[0], step)


def _pressure(x):
    """``max_pressure_max_Pa`` of summary.json: null with the reason without the creep
    test (damage_tables leaves the pressures NaN)."""
    return finite_or_null("max_pressure_max_Pa", float(x),
                          "no creep test in params: the Hertz pressure needs the flesh's "
                          "modulus and the specimen's geometry (docs/damage.md)")


def _energy_summary(ledger):
    """summary.json's ``energy``: the vibration's ledger (docs/dem.md, "Energy ledger")."""
    return {key: float(ledger[key]) for key in ("work_in_J", "dissipated_J", "scheme_J",
                                                  "change_J", "balance_rel")}


def _summary_stats(frame):
    stats = {}
    for (snap, pct), group in frame.groupby(["snapshot_s", "pct"]):
        stats.setdefault(f"{snap:g}", {})[pct] = {
            "min_mm": float(group.deformation_mm.min()),
            "mean_mm": float(group.deformation_mm.mean()),
            "max_mm": float(group.deformation_mm.max()),
            "permanent_max_mm": float(group.permanent_mm.max())}
    return stats


def fingerprint(params, config, seed, dt):
    """sha256 of everything a run's result depends on: the params, the scene as read,
    the seed and the step (a checkpoint or a run folder of other inputs differs)."""
    doc = {"params": params, "scene": config.as_dict(), "seed": seed, "dt": dt}
    text = json.dumps(doc, sort_keys=True, default=str, allow_nan=True)
    return hashlib.sha256(text.encode()).hexdigest()


def _save_checkpoint(run_dir, phase, sim, rows, wall_time, key, settle_wall=None,
                     frames=None):
    """State arrays, phase and the snapshots so far (with ``frames``, the bodies' frames
    too), in one file replaced atomically."""
    meta = {"phase": phase, "time_s": sim.time, "dt": sim.dt, "rows": rows,
            "steps": sim.steps, "wall_time_s": wall_time, "fingerprint": key,
            "settle_wall_time_s": settle_wall}
    if frames is not None:
        meta["frames"] = [frame.to_dict() for frame in frames]
    with open_atomic(run_dir / "checkpoint.npz", "wb") as fh:
        np.savez(fh, meta=np.array(json.dumps(meta)), episodes_ended=sim.episodes(),
                 **sim.packed.state_arrays())


def _load_checkpoint(run_dir, key):
    """The checkpoint's metadata and state arrays; InputError when there is none, when it
    cannot be read, or when it belongs to other inputs."""
    path = run_dir / "checkpoint.npz"
    if not path.exists():
        raise InputError("no checkpoint to resume from", file=run_dir)
    try:
        with np.load(path) as data:
            arrays = {name: data[name] for name in data.files if name != "meta"}
            meta = json.loads(str(data["meta"]))
    except (OSError, ValueError, KeyError, EOFError) as exc:
        raise InputError(f"unreadable checkpoint ({type(exc).__name__}): delete the run "
                         "folder and start again", file=path) from None
    if not isinstance(meta, dict) or meta.get("fingerprint") != key:
        raise InputError("this checkpoint belongs to another run (other params, scene, seed "
                         "or dt): resume the folder it came from, or start a new run",
                         file=path)
    missing = [name for name in PackedScene.STATE_FIELDS if name not in arrays]
    if missing:
        raise InputError(f"the checkpoint lacks {', '.join(missing)} (written by another "
                         "version of peachcal): start the run again", file=path)
    return meta, arrays


#: the inputs of a run, kept in its folder so that a resume needs nothing else
RUN_RECORD = "run.json"
RECORD_KEYS = ("params", "scene_file", "scene_sha256", "seed", "dt", "snapshots_s",
               "settle_s", "peachcal_version")


def run_record(params, scene_file, config, *, seed, dt):
    """The run.json of a new run: its inputs, and the scene file's content hash."""
    scene_file = Path(scene_file).resolve()
    return {"params": params, "scene_file": str(scene_file),
            "scene_sha256": hashlib.sha256(scene_file.read_bytes()).hexdigest(),
            "seed": seed, "dt": dt, "snapshots_s": list(config.snapshots),
            "settle_s": config.settle, "peachcal_version": __version__}


def new_run(params_file, scene_file=None, *, snapshots=None, settle=None, seed=0, dt=None):
    """(params, config, record) of a new box run: the params file read, the scene file
    (None: the shipped one) with ``snapshots`` and ``settle`` [s]
    (:func:`box.scene.scene_config`), ``dt`` [s] checked, and the run.json to write
    (:func:`run_record`). What :func:`run_box` takes."""
    params = load_params(params_file)
    scene_file = default_scene() if scene_file is None else scene_file
    config = scene_config(scene_file, snapshots=snapshots, settle=settle)
    box_step(config, dt)
    return params, config, run_record(params, scene_file, config, seed=seed, dt=dt)


def read_json_record(path):
    """The JSON document of the record file ``path`` (run.json, ensemble_inputs.json) as
    written: the one place that reads one. ValueError when it is not UTF-8 JSON text
    (json.JSONDecodeError, with its ``msg`` and ``lineno``, or UnicodeDecodeError);
    OSError when it cannot be read."""
    return json.loads(Path(path).read_text(encoding="utf-8"))


def read_run_json(run_dir):
    """(path, record) of the run.json in ``run_dir``: the record as written (None when
    the folder has none), read by :func:`read_json_record`. For a reader that needs no
    more of it than its params (validate); a resume checks it whole
    (:func:`read_run_record`)."""
    path = Path(run_dir) / RUN_RECORD
    return path, (read_json_record(path) if path.is_file() else None)


def read_record(folder, name, keys, *, kind, folder_label, owner):
    """The JSON record ``name`` in ``folder`` (what a resume reads), checked: a missing
    folder, a file instead, a missing, corrupt or foreign record (not an object, or
    without ``keys``) is an InputError. ``kind`` names the folder's product ("run",
    "ensemble"), ``folder_label`` the folder ("a simulate-box run folder"), ``owner``
    the record's writer ("a simulate-box"). Returns (path, record)."""
    folder = Path(folder)
    path = folder / name
    if not folder.exists():
        raise InputError(f"no such {kind} folder", file=folder)
    if not folder.is_dir():
        raise InputError(f"names a file, expected {folder_label}", file=folder)
    if not path.is_file():
        raise InputError(f"no {name}: not {folder_label}", file=folder)
    try:
        record = read_json_record(path)
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise InputError(f"corrupt {name} ({getattr(exc, 'msg', exc)}): the {kind} cannot be "
                         "resumed; start a new one", file=path,
                         row=getattr(exc, "lineno", None)) from None
    if not isinstance(record, dict):
        raise InputError(f"not {owner} {name} (expected a JSON object)", file=path)
    missing = [key for key in keys if key not in record]
    if missing:
        raise InputError(f"not {owner} {name}: missing {', '.join(missing)}", file=path,
                         key=missing[0])
    return path, record


def recorded_scene(record, path, kind):
    """The scene config of the scene file a record names, checked: gone, or changed since
    (its ``scene_sha256``, when recorded), is an InputError naming the record ``path``."""
    scene_file = Path(record["scene_file"])
    if not scene_file.is_file():
        raise InputError(f"the {kind}'s scene file {scene_file} is gone: restore it to resume",
                         file=path, key="scene_file")
    if ("scene_sha256" in record
            and hashlib.sha256(scene_file.read_bytes()).hexdigest() != record["scene_sha256"]):
        raise InputError(f"the scene file {scene_file} changed since the {kind} started: "
                         f"restore it, or start a new {kind}", file=path, key="scene_sha256")
    return load_scene(scene_file)


def read_run_record(run_dir):
    """(params, config, seed, dt) of the run in ``run_dir`` from its run.json, checked:
    a missing, corrupt or foreign run.json, a params document that no longer
    validates, or a scene file changed or gone since the run started is an InputError."""
    path, record = read_record(run_dir, RUN_RECORD, RECORD_KEYS, kind="run",
                               folder_label="a simulate-box run folder",
                               owner="a simulate-box")
    params = validate_params(record["params"], f"{path} (params)")
    config = recorded_scene(record, path, "run")
    config.snapshots, config.settle = record["snapshots_s"], record["settle_s"]
    return params, config, record["seed"], record["dt"]


def _summary(params, config, seed, settle, vib, table, frame, damage, episodes, model,
             excitation, wall_times):
    """summary.json's document of a finished run: ``settle`` and ``vib`` its two
    Simulations, ``frame`` the deformation rows, ``damage``/``episodes`` its damage
    tables, ``excitation`` its block, ``wall_times`` {wall_time_s, settle_wall_time_s,
    run_wall_time_s} [s]."""
    steps = vib.steps  # the step counter travels with the state: settling included
    return {
        "scene": config.name,
        "peachcal_version": __version__,
        "seed": seed,
        "steps": int(steps),
        "dt_s": vib.dt,
        "settle_dt_s": settle.dt,
        "settle_s": config.settle,
        "sim_time_s": config.settle + config.duration,
        **wall_times,
        "excitation": excitation,
        "energy": _energy_summary(vib.ledger()),
        "fruit": {"diameters": config.diameters, "material": config.material,
                  "n": len(table.layer)},
        "permanent_note": ("zero: a Kelvin-Voigt contact recovers fully when unloaded"
                           if not _has_flow(params) else
                           "the flow dashpot's irrecoverable overlap, split between the "
                           "two bodies by their flow viscosities (the wood does not flow)"),
        "snapshots": _summary_stats(frame),
        "damage": _damage_summary(damage, episodes, model),
        "assumptions": config.assumptions,
    }


def simulate(params, config, *, seed=0, dt=None, folder=None, resume=False, record=None,
             progress=None, frames=False, keep_excitation=True):
    """Settle, vibrate, snapshot: the box run, in memory.

    The scenes are built and checked before ``folder`` is made, so bad inputs leave
    nothing behind.

    Parameters
    ----------
    params : dict or Params
        The params document (its ``dem`` section and the fruit density).
    config : BoxConfig
        The scene (box.scene), with its snapshots [s] and settling time [s].
    seed : int
        Seeds sampled diameters, per-fruit materials and a psd excitation whose scene
        has no seed.
    dt : float, optional
        The step [s] (default: the scene's run.dt_s, else automatic).
    folder : path, optional
        The run folder the checkpoints go into as the run goes (checkpoint.npz); None:
        none (an ensemble's replicate, a sensitivity sample).
    resume : bool
        Continue from ``folder``/checkpoint.npz (same inputs, same result).
    record : dict, optional
        The run.json to write into ``folder`` once the inputs are checked
        (:func:`run_record`).
    progress : callable, optional
        ``progress(sim_time, total_time)`` [s], called as the run advances.
    frames : bool
        Keep the bodies at the settled start and at every snapshot
        (:class:`box.result.BodyFrame`, the VTK series); the checkpoints carry them, so
        that a resume keeps them (a run checkpointed with them keeps them anyway).
    keep_excitation : bool
        Keep a psd run's acceleration record (excitation.parquet, 4 bytes per sample and
        shaking axis); summary.json's check of it is made either way.

    Returns
    -------
    BoxResult
        The tables, summary.json's document and, when kept, the excitation's record and
        the frames.
    """
    start = wallclock.perf_counter()
    total = config.settle + config.duration
    dt = box_step(config, dt)
    settle_scene, table = build_box(config, params, seed, vibrating=False)
    scene, _ = build_box(config, params, seed, vibrating=True)
    check_stream_step(scene, dt)
    settle = Simulation(settle_scene, dt=dt)
    vib = Simulation(scene, dt=dt)
    key = fingerprint(params, config, seed, dt)
    rows, phase, wall_before = [], "settle", 0.0
    checkpoint = settle_wall = None
    kept = [] if frames else None
    if resume:
        if folder is None:
            raise ValueError("`resume` needs the `folder` of the checkpoint")
        checkpoint, saved = _load_checkpoint(Path(folder), key)
        phase, rows, wall_before = checkpoint["phase"], checkpoint["rows"], \
            checkpoint["wall_time_s"]
        settle_wall = checkpoint.get("settle_wall_time_s")
        if "frames" in checkpoint:
            kept = [BodyFrame.from_dict(frame) for frame in checkpoint["frames"]]
        elif frames:
            raise InputError("this run was started without `frames`: the bodies at its "
                             "snapshots before the interruption were not kept; resume it "
                             "without `frames`, or start a new run",
                             file=Path(folder) / "checkpoint.npz", argument="frames")
    if folder is not None:
        folder = Path(folder)
        if folder.exists() and not folder.is_dir():
            raise InputError("names a file, expected a run folder", file=folder)
        folder.mkdir(parents=True, exist_ok=True)
        if record is not None:
            write_atomic(folder / RUN_RECORD, dump_json(record))

    def save(sim, wall, settle_wall=None):
        if folder is not None:
            _save_checkpoint(folder, phase, sim, rows, wall, key, settle_wall, kept)

    def report(offset):
        return None if progress is None else (lambda t: progress(offset + t, total))

    height = stack_height(settle_scene)
    if phase == "settle":
        if checkpoint is not None:
            settle.packed.restore(saved)
        grid = sorted({*np.arange(config.checkpoint_every, config.settle,
                                  config.checkpoint_every), config.settle})
        for t in grid:
            if t <= settle.time + 1e-9:
                continue
            settle.run_until(t, progress=report(0.0))
            save(settle, wall_before + settle.wall_time)
        # hand the settled state to the vibrating scene; its clock starts at 0
        state = settle.packed.state_arrays()
        state["time"] = np.array([0.0, state["time"][1]])
        vib.packed.restore(state)
        vib.packed.restart_ledger()  # the ledger and the damage record cover the vibration
        vib.packed.reset_damage()
        wall_before += settle.wall_time
        settle_wall = wall_before
        phase = "vibrate"
        if kept is not None:
            kept.append(body_frame(vib, table, config, params, 0.0,
                                   deformations(vib.packed, table, config, 0.0), height))
        save(vib, wall_before, settle_wall)
    else:
        vib.packed.restore(saved)
        if "episodes_ended" in saved:
            vib.ended = [saved["episodes_ended"]]
    snapshots = list(config.snapshots)
    grid = sorted({*snapshots, *np.arange(config.checkpoint_every, config.duration,
                                          config.checkpoint_every)})
    for t in grid:
        if t <= vib.time + 1e-9:
            continue
        vib.run_until(t, progress=report(config.settle))
        if any(abs(t - s) < 1e-9 for s in snapshots):
            now = deformations(vib.packed, table, config, t)
            rows += now
            if kept is not None:
                kept.append(body_frame(vib, table, config, params, t, now, height))
        save(vib, wall_before + vib.wall_time, settle_wall)
    frame = pd.DataFrame(rows, columns=["snapshot_s", "fruit_id", "layer", "row", "col", "pct",
                                        "deformation_mm", "permanent_mm"])
    model = BruiseModel(**config.bruise_model) if config.bruise_model is not None else None
    episodes, contacts, damage = damage_tables(vib.packed, vib.episodes(open_too=True), table,
                                               config, as_params(params), model)
    excitation, excitation_record = excitation_of(config).summary(config, seed,
                                                                  keep_excitation)
    summary = _summary(params, config, seed, settle, vib, table, frame, damage, episodes,
                       model, excitation,
                       {"wall_time_s": wall_before + vib.wall_time,
                        "settle_wall_time_s": settle_wall,
                        "run_wall_time_s": wallclock.perf_counter() - start})
    return BoxResult(config=config, deformations=frame, fruits=table.frame(), damage=damage,
                     summary=summary, contacts=contacts, episodes=episodes,
                     excitation=excitation_record,
                     frames=() if kept is None else tuple(kept))


def run_box(params, config, run_dir, *, seed=0, dt=None, resume=False, progress=None,
            render=None, record=None, vtk=False):
    """Settle, vibrate, snapshot; write the run folder. Returns summary.json's content.

    :func:`simulate` with its checkpoints in ``run_dir`` (``resume``, ``progress``,
    ``record`` as there), then :func:`box.result.write_run`: ``render(frame, config,
    damage=damage)`` gives {file name: bytes} of figures to write into the run folder
    (report.files.box_run_figures gives the standard ones; none by default); ``vtk``
    writes the VTK series too (box.vtk). The scenes are built and checked before the
    folder is made, so bad inputs leave nothing behind.

    Parameters
    ----------
    params : dict or Params
        The params document (its ``dem`` section and the fruit density).
    config : BoxConfig
        The scene (box.scene), with its snapshots [s] and settling time [s].
    run_dir : path
        The run folder: checkpoint.npz as the run goes, then the run's files
        (:func:`box.result.write_run`).
    seed : int
        Seeds sampled diameters, per-fruit materials and a psd excitation whose scene
        has no seed.
    dt : float, optional
        The step [s] (default: the scene's run.dt_s, else automatic).
    resume : bool
        Continue from ``run_dir``/checkpoint.npz (same inputs, same result).
    progress : callable, optional
        ``progress(sim_time, total_time)`` [s], called as the run advances.
    render : callable, optional
        ``render(frame, config, damage=damage)`` -> {file name: bytes}, the figures.
    record : dict, optional
        The run.json to write into ``run_dir`` once the inputs are checked
        (:func:`run_record`).
    vtk : bool
        Write the VTK series of the fruits and walls (RUN/vtk/).

    Returns
    -------
    dict
        summary.json's document: the inputs, the step [s], the deformation statistics
        per snapshot and PCT [mm], the energy ledger [J], the damage summary (forces
        [N], pressures [Pa], energies [J]) and the wall times [s].

    Raises
    ------
    InputError
        A step that is not positive or that a streamed excitation cannot take, a
        ``run_dir`` that is a file, a checkpoint of other inputs, or bad params.
    SimulationError
        The integration fails (a step above the stability limit, a non-finite
        state).
    """
    result = simulate(params, config, seed=seed, dt=dt, folder=run_dir, resume=resume,
                      record=record, progress=progress, frames=vtk)
    write_run(result, run_dir, render=render, vtk=vtk)
    return result.summary


def _has_flow(params):
    dem = as_params(params).dem
    return dem is not None and dem.value("c_flow") > 0
