"""The box commands: ``simulate-box`` (box.run), ``ensemble`` (box.ensemble),
``sensitivity`` (box.sensitivity), ``validate`` (box.validate) and ``close-loop``
(box.close_loop). Each parses, calls the library with report.files' render hooks and a
progress bar, and prints report.summaries' text on stderr."""

from pathlib import Path

import click

from peachcal.cli import options
from peachcal.cli.errors import guarded
from peachcal.cli.outputs import check_output, output_folder, print_result, write_outputs
from peachcal.cli.progress import progress_bar
from peachcal.errors import InputError

__all__ = ["close_loop_cmd", "ensemble_cmd", "sensitivity_cmd", "simulate_box_cmd",
           "validate_cmd"]


@click.command("simulate-box")
@options.params_argument(required=False)
@options.scene()
@options.out("Run folder to write (required unless --resume).", dest="run_dir")
@options.snapshots()
@options.settle()
@options.seed("Seed of sampled diameters and per-fruit materials.")
@options.dt()
@options.resume("Continue an interrupted run in this folder.")
@options.vtk()
@options.as_json("Print summary.json on stdout.")
@options.quiet()
@guarded
def simulate_box_cmd(params_file, scene_file, run_dir, snapshots, settle, seed, dt, resume_dir,
                     frames, as_json, quiet):
    """Run the box of fruit on the vibrating table; write the run folder."""
    from peachcal.box.run import new_run, read_run_record, run_box
    from peachcal.report.files import box_run_figures
    from peachcal.report.summaries import box_run_summary

    record = None
    if resume_dir is not None:
        run_dir = resume_dir
        params, config, seed, dt = read_run_record(run_dir)
    else:
        if params_file is None or run_dir is None:
            raise InputError("give PARAMS and --out RUN_DIR (or --resume RUN_DIR)")
        params, config, record = new_run(params_file, scene_file,
                                         snapshots=options.seconds_list(snapshots),
                                         settle=settle, seed=seed, dt=dt)
    with (progress_bar("sim-s", show=not (quiet or as_json),
                       total=config.settle + config.duration, whole=True) as update,
          output_folder(run_dir)):
        summary = run_box(params, config, run_dir, seed=seed, dt=dt,
                          resume=resume_dir is not None, progress=update,
                          render=box_run_figures, record=record, vtk=frames)
    print_result(summary, as_json=as_json,
                 summary=lambda: box_run_summary(summary, run_dir))


@click.command("ensemble")
@options.params_argument(required=False)
@click.option("--replicates", type=int, default=20, show_default=True,
              help="Number of box replicates.")
@options.out("Ensemble folder to write (required unless --resume).", dest="out_dir")
@click.option("--vary", default="population", show_default=True,
              help="What each replicate draws, comma-separated: population (per-fruit "
                   "materials from the creep population), diameters, uncertainty (kn, cn, "
                   "c_flow from their standard errors).")
@options.scene()
@options.snapshots()
@options.settle()
@options.seed("Root seed: replicate i is the same whatever the number of workers.")
@options.workers(scheduler_help="Address of an existing Dask scheduler, e.g. "
                                "tcp://host:8786 (instead of local workers).")
@options.resume("Complete the ensemble in this folder: only the missing replicates run, "
                "with the params and options recorded there (PARAMS, if given, must "
                "be the same; --replicates may grow it).")
@options.dt()
@options.as_json("Print ensemble.json on stdout.")
@options.quiet()
@guarded
def ensemble_cmd(params_file, replicates, out_dir, vary, scene_file, snapshots, settle, seed,
                 workers, scheduler, resume_dir, dt, as_json, quiet):
    """Run many box replicates on Dask; write the bands of fruit deformation."""
    from peachcal.box.ensemble import local_workers, new_ensemble, resume_ensemble, run_ensemble
    from peachcal.report.files import ensemble_figures
    from peachcal.report.summaries import ensemble_failures, ensemble_summary

    if resume_dir is not None:
        kept = options.given("out_dir", "vary", "scene_file", "snapshots", "settle", "seed",
                             "dt")
        if kept:
            raise InputError(f"{kept[0]} with --resume: a resumed ensemble keeps the "
                             "options it was started with (only --replicates may grow it)",
                             key=kept[0])
        out_dir = resume_dir
        job = resume_ensemble(out_dir, params_file,
                              replicates=replicates if options.given("replicates") else None)
    elif params_file is None or out_dir is None:
        raise InputError("give PARAMS and --out DIR (or --resume DIR)")
    else:
        job = new_ensemble(params_file, scene_file, replicates=replicates,
                           vary=options.names_list(vary),
                           snapshots=options.seconds_list(snapshots), settle=settle,
                           seed=seed, dt=dt)
    workers = local_workers(workers, scheduler)
    with (progress_bar("replicate", show=not (quiet or as_json),
                       total=job["replicates"]) as update,
          output_folder(out_dir)):
        doc = run_ensemble(out_dir=Path(out_dir), workers=workers, scheduler=scheduler,
                           progress=update, render=ensemble_figures, **job)
    print_result(doc, as_json=as_json,
                 summary=lambda: ensemble_summary(doc, max(job["config"].snapshots), out_dir))
    for line in ensemble_failures(doc):
        click.echo(f"peachcal: error: {line}", err=True)
    if doc["failed"]:
        raise SystemExit(1)


@click.command("sensitivity")
@options.params_argument()
@click.option("--samples", type=int, default=16, show_default=True,
              help="Sobol samples N (a power of 2): N (D + 2) box runs for D inputs.")
@options.out("Folder to write sensitivity.json and sensitivity.png into.", dest="out_dir",
             required=True)
@click.option("--range", "ranges", multiple=True, metavar="INPUT=S",
              help="Half-width of an input's range relative to its value (default 0.2), "
                   "e.g. --range kn=0.1; inputs: kn, cn, c_flow, density, diameter, mu, "
                   "amplitude, frequency.")
@options.scene()
@options.snapshots("Snapshot times [s]; the last is the output's.")
@options.settle()
@options.seed("Seed of the sampling.")
@options.workers()
@options.dt()
@options.as_json("Print sensitivity.json on stdout.")
@options.quiet()
@guarded
def sensitivity_cmd(params_file, samples, out_dir, ranges, scene_file, snapshots, settle, seed,
                    workers, scheduler, dt, as_json, quiet):
    """Global (Sobol) sensitivity of each PCT's deformation to the contact and scene
    inputs."""
    from peachcal.box.ensemble import local_workers
    from peachcal.box.scene import scene_config
    from peachcal.box.sensitivity import run_sensitivity
    from peachcal.params import load_params
    from peachcal.report.files import sensitivity_figures
    from peachcal.report.summaries import sensitivity_summary

    parsed = {}
    for item in ranges:
        name, _, value = item.partition("=")
        try:
            parsed[name.strip()] = float(value)
        except ValueError:
            raise InputError(f"--range {item!r}: expected INPUT=S, e.g. kn=0.1",
                             key="--range") from None
    workers = local_workers(workers, scheduler)
    params = load_params(params_file)
    config = scene_config(scene_file, snapshots=options.seconds_list(snapshots),
                          settle=settle)
    out_dir = Path(out_dir)
    with (progress_bar("run", show=not (quiet or as_json)) as update,
          output_folder(out_dir)):
        doc = run_sensitivity(params, config, out_dir, samples=samples, seed=seed,
                              ranges=parsed, workers=workers, scheduler=scheduler, dt=dt,
                              progress=update, render=sensitivity_figures)
    print_result(doc, as_json=as_json,
                 summary=lambda: sensitivity_summary(doc, out_dir))


@click.command("validate")
@click.argument("run_dir", metavar="RUN", type=click.Path(path_type=Path))
@click.option("--measured", required=True, type=click.Path(path_type=Path),
              help="Measured deformations: per fruit, or the paper's range summary.")
@options.out("YAML file for the metrics.")
@options.as_json()
@options.plot()
@guarded
def validate_cmd(run_dir, measured, out, as_json, plot):
    """Compare a box run with measured deformations (the paper's metrics)."""
    from peachcal.box.validate import validate
    from peachcal.report.figures import validation_figure
    from peachcal.report.summaries import validation_summary

    out, plot = check_output(out), check_output(plot, figure=True, option="--plot")
    doc, _ = validate(run_dir, measured)
    write_outputs(out, lambda: doc, plot, lambda: validation_figure(doc))
    print_result(doc, as_json=as_json,
                 summary=lambda: validation_summary(doc))


@click.command("close-loop")
@options.params_argument()
@click.option("--measured", required=True, type=click.Path(path_type=Path),
              help="Measured box deformations: per fruit, or the paper's range summary.")
@options.scene("Scene file (default: the shipped data/scenes/pinto2018.yaml).")
@options.out("Folder for the report, the figure and the runs.", dest="out_dir",
             default="close-loop", show_default=True)
@click.option("--calibrate-on", help="Durations [s] the added effect is fitted on, e.g. "
              "3600,5400 (default: all but the longest; the rest are predicted).")
@click.option("--material", type=click.Choice(["single", "per-fruit"]),
              help="One material for all fruits, or per fruit from the creep population "
                   "(default: the scene file's).")
@click.option("--diameters", type=click.Choice(["fixed", "sampled"]),
              help="Fruit diameters (default: the scene file's).")
@click.option("--before-run", type=click.Path(path_type=Path),
              help="A simulate-box run folder of the same params and scene to reuse as the "
                   "before run.")
@options.seed("Seed of sampled diameters and per-fruit materials (with --replicates: "
              "the ensembles' root seed).")
@click.option("--replicates", type=int, default=None,
              help="Run every model as an ensemble of N >= 2 boxes with per-fruit materials "
                   "from the creep population: c_flow with its fruit-to-fruit spread, the "
                   "held-out durations against the 90 % band.")
@options.workers("With --replicates: local worker processes (default: all cores).",
                 "With --replicates: address of an existing Dask scheduler, e.g. "
                 "tcp://host:8786 (instead of local workers).")
@options.as_json("Print close_loop.json on stdout.")
@options.plot("Also write the figure here (.png, .pdf, .svg).")
@options.quiet()
@guarded
def close_loop_cmd(params_file, measured, scene_file, out_dir, calibrate_on, material,
                   diameters, before_run, seed, replicates, workers, scheduler, as_json, plot,
                   quiet):
    """Residual of the box model against measurements -> the effect it lacks -> add it,
    rerun, report the error before and after."""
    from peachcal.box.close_loop import close_loop
    from peachcal.box.scene import scene_config
    from peachcal.params import load_params
    from peachcal.report.files import box_run_figures, close_loop_files, ensemble_figures
    from peachcal.report.summaries import close_loop_summary

    plot = check_output(plot, figure=True, option="--plot")
    params = load_params(params_file)
    config = scene_config(scene_file, material=material, diameters=diameters)
    durations = options.seconds_list(calibrate_on, "--calibrate-on")
    with progress_bar("sim-s" if replicates is None else "replicates",
                      show=not (quiet or as_json), leave=False, whole=True) as update:
        doc = close_loop(params, measured, config, out_dir, seed=seed, calibrate_on=durations,
                         before_run=before_run, progress=lambda label, done, total:
                         update(done, total, label), render=close_loop_files,
                         render_run=box_run_figures, replicates=replicates, workers=workers,
                         scheduler=scheduler, render_ensemble=ensemble_figures)
    if plot is not None:
        write_outputs(None, None, plot, lambda: _close_loop_figure(doc))
    print_result(doc, as_json=as_json,
                 summary=lambda: close_loop_summary(doc, out_dir))


def _close_loop_figure(doc):
    from peachcal.report.figures import close_loop_figure

    return close_loop_figure(doc)
