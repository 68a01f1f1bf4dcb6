"""The ``peachcal`` command line (docs/commands.md). Commands stay thin: they read,
call the library, and write through :mod:`peachcal.files`. Each command imports what it
runs when it runs, so ``peachcal --help`` loads no numerical library. Bad input is one line on
stderr and exit status 2; nothing is written unless the whole command succeeds."""

import contextlib
import functools
import logging
import shutil
import sys
import warnings
from pathlib import Path

import click

from peachcal import __version__
from peachcal.errors import InputError, PeachcalError

log = logging.getLogger("peachcal")

FIGURE_SUFFIXES = (".png", ".pdf", ".svg")


class BadInput(click.ClickException):
    exit_code = 2

    def show(self, file=None):
        click.echo(f"peachcal: error: {self.message}", err=True)


def _guarded(command):
    """Turn peachcal errors into exit 2 and print warnings as one line each on stderr."""

    @functools.wraps(command)
    def wrapper(*args, **kwargs):
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            try:
                return command(*args, **kwargs)
            except PeachcalError as exc:
                raise BadInput(str(exc)) from None
            finally:
                _report_warnings(caught)

    return wrapper


def _report_warnings(caught):
    """Each warning that matters once, on one line: peachcal's own (implausible input,
    an assumption made) and the numerical libraries' runtime warnings (an overflow in a
    fit), with the library named; deprecations and the like are for developers."""
    seen = set()
    for w in caught:
        if not issubclass(w.category, UserWarning | RuntimeWarning) or issubclass(
                w.category, DeprecationWarning | PendingDeprecationWarning | FutureWarning):
            continue
        text = " ".join(str(w.message).split())
        origin = Path(w.filename).parts
        library = next((lib for lib in ("numpy", "scipy", "lmfit", "statsmodels", "pandas",
                                        "numba") if lib in origin), None)
        if library and "peachcal" not in origin:
            text = f"({library}) {text}"
        if text not in seen:
            seen.add(text)
            click.echo(f"peachcal: warning: {text}", err=True)


def _check_output(path, *, figure=False, option="--out"):
    if path is None:
        return None
    path = Path(path)
    if path.is_dir():
        raise InputError(f"{option} names a directory, expected a file", file=path)
    if not path.parent.is_dir():
        raise InputError(f"{option}: folder {str(path.parent)!r} does not exist", file=path)
    if figure and path.suffix.lower() not in FIGURE_SUFFIXES:
        raise InputError(f"{option}: figure format {path.suffix or '(none)'!r} not supported; "
                         f"use {', '.join(FIGURE_SUFFIXES)}", file=path)
    return path


def _figures():
    from peachcal.report import figures

    return figures


def _progress(items, label):
    from tqdm import tqdm

    return tqdm(items, desc=label, unit="file", leave=False, file=sys.stderr,
                disable=len(items) < 5 or not sys.stderr.isatty())


@click.group()
@click.version_option(__version__, prog_name="peachcal")
@click.option("-v", "--verbose", is_flag=True, help="Log progress on stderr.")
def main(verbose):
    """Calibrate and simulate post-harvest fruit mechanics (Pinto & Ferraz 2018)."""
    logging.basicConfig(level=logging.INFO if verbose else logging.WARNING,
                        format="peachcal: %(message)s", stream=sys.stderr)


def _fit_creep_files(files, model):
    """Read, fit and diagnose; ``auto`` keeps the diagnosed model of each specimen."""
    from peachcal.lab.diagnose import diagnose_creep
    from peachcal.lab.fit import fit_creep
    from peachcal.lab.load import read_creep_csv

    tests = [read_creep_csv(f) for f in files]
    fits = []
    for test in _progress(tests, "fit-creep"):
        base = fit_creep(test, "kv")
        diagnosis, best = diagnose_creep(test, base)
        fit = {"auto": best, "kv": base}.get(model) or fit_creep(test, model)
        fit.diagnosis = diagnosis
        fits.append(fit)
    return tests, fits


def _fit_friction_files(files, model):
    """Read, fit and diagnose; ``auto`` keeps the diagnosed model."""
    from peachcal.lab.diagnose import diagnose_friction
    from peachcal.lab.fit import fit_friction
    from peachcal.lab.load import read_friction_csv

    tests = [read_friction_csv(f) for f in files]
    base = fit_friction(tests, "coulomb")
    diagnosis, best = diagnose_friction(tests, base)
    fit = {"auto": best, "coulomb": base}.get(model) or fit_friction(tests, model)
    fit.diagnosis = diagnosis
    return fit


def _write_outputs(out, document, plot, figure):
    """Render the YAML document and the figure, then write both atomically: a failure
    while rendering (a malformed params file to merge into, say) leaves no file.

    ``document()`` and ``figure()`` are called only for the outputs asked for.
    """
    from peachcal.files import dump_yaml, write_atomic

    payload = dump_yaml(document()) if out is not None else None
    image = None
    if plot is not None:
        from peachcal.report.figures import figure_bytes

        image = figure_bytes(figure(), plot)
    if payload is not None:
        write_atomic(out, payload)
        log.info("wrote %s", out)
    if image is not None:
        write_atomic(plot, image)
        log.info("wrote %s", plot)


def _merged(out, sections):
    """The params document at ``out`` with ``sections`` merged in (for --out)."""
    from peachcal.params import merge_params

    return lambda: merge_params(out, sections)


#: the creep models (lab.creep.CREEP_MODELS, pinned by a test; listed here so that the
#: command line starts without importing the lab layer)
CREEP_MODEL_NAMES = ("kv", "kv-instant", "burgers", "kv2", "burgers4", "kv2-instant",
                     "kv2-flow", "kv2-burgers4")
_MODEL_HELP = ("kv (the paper's), kv-instant, burgers, kv2, burgers4 (Mohsenin's four-element "
               "body), kv2-instant, kv2-flow, kv2-burgers4, or auto: the model the diagnosis "
               "of the residual chooses")


@main.command("fit-creep")
@click.argument("files", nargs=-1, required=True, type=click.Path(path_type=Path))
@click.option("--model", default="kv", show_default=True,
              type=click.Choice([*CREEP_MODEL_NAMES, "auto"]),
              help=_MODEL_HELP)
@click.option("--out", type=click.Path(path_type=Path),
              help="params.yaml to write or merge the 'creep' section into.")
@click.option("--json", "as_json", is_flag=True, help="Print the document as JSON on stdout.")
@click.option("--plot", type=click.Path(path_type=Path), help="Figure file (.png, .pdf, .svg).")
@_guarded
def fit_creep_cmd(files, model, out, as_json, plot):
    """Fit a creep model to one or several creep-test CSV files."""
    from peachcal.files import emit
    from peachcal.lab.documents import creep_document, fruit_section

    out, plot = _check_output(out), _check_output(plot, figure=True, option="--plot")
    tests, fits = _fit_creep_files(files, model)
    doc = creep_document(fits)
    sections = {"creep": doc, "fruit": fruit_section(tests)}
    _write_outputs(out, _merged(out, sections), plot, lambda: _figures().creep_figure(fits))
    emit(doc, as_json=as_json, stream=sys.stdout)
    if not as_json:
        _echo_creep(doc)


def _fmt(p, digits=4):
    err = "n/a" if p["stderr"] is None else f"{p['stderr']:.{digits}g}"
    unit = "" if p["unit"] == "1" else f" {p['unit']}"
    return f"{p['value']:.{digits}g} ± {err}{unit}"


def _echo_creep(doc):
    from peachcal.report.diagnosis import findings_line, population_findings

    entries = doc.get("specimens", [doc])
    for entry in entries:
        params = ", ".join(f"{k} = {_fmt(v)}" for k, v in entry["parameters"].items())
        click.echo(f"{entry['sample_id']}: {params}; rmse {entry['statistics']['rmse']:.3g} m",
                   err=True)
        if entry["diagnosis"]["structured"]:
            click.echo(f"  {findings_line(entry['diagnosis'])}", err=True)
    if "population" in doc:
        params = ", ".join(f"{k} = {_fmt(v)}" for k, v in doc["parameters"].items())
        click.echo(f"population ({doc['population']['n_specimens']} specimens): {params}",
                   err=True)
        across = population_findings(doc["diagnosis"])
        if across:
            click.echo(f"  {across}", err=True)


@main.command("fit-friction")
@click.argument("files", nargs=-1, required=True, type=click.Path(path_type=Path))
@click.option("--model", default="coulomb", show_default=True,
              type=click.Choice(["coulomb", "offset", "load-dependent", "auto"]),
              help="coulomb: F = mu N through the origin; offset: F = c + mu N; "
                   "load-dependent: F = (mu + beta N) N; auto: the diagnosed one.")
@click.option("--out", type=click.Path(path_type=Path),
              help="params.yaml to write or merge the 'friction' section into.")
@click.option("--json", "as_json", is_flag=True, help="Print the document as JSON on stdout.")
@click.option("--plot", type=click.Path(path_type=Path), help="Figure file (.png, .pdf, .svg).")
@_guarded
def fit_friction_cmd(files, model, out, as_json, plot):
    """Fit the Coulomb friction coefficient to shear-box CSV files (trials pooled)."""
    from peachcal.files import emit
    from peachcal.lab.documents import friction_document

    out, plot = _check_output(out), _check_output(plot, figure=True, option="--plot")
    fit = _fit_friction_files(files, model)
    doc = friction_document(fit)
    _write_outputs(out, _merged(out, {"friction": doc}), plot,
                   lambda: _figures().friction_figure(fit))
    emit(doc, as_json=as_json, stream=sys.stdout)
    if not as_json:
        mu = doc["parameters"]["mu"]
        lo, hi = mu["ci95"]
        click.echo(f"mu = {_fmt(mu)} (95 % CI {lo:.4f}-{hi:.4f}), n = "
                   f"{doc['statistics']['n']}", err=True)


@main.command("calibrate-dem")
@click.argument("params_file", metavar="PARAMS", type=click.Path(path_type=Path))
@click.option("--out", type=click.Path(path_type=Path),
              help="params.yaml to write the 'dem' and 'calibration' sections into.")
@click.option("--json", "as_json", is_flag=True, help="Print the document as JSON on stdout.")
@click.option("--plot", type=click.Path(path_type=Path), help="Overlay figure (.png, .pdf, .svg).")
@click.option("--dt", type=float, default=None,
              help="DEM step [s] of the calibration runs (default: the test / 30000).")
@_guarded
def calibrate_dem_cmd(params_file, out, as_json, plot, dt):
    """Calibrate the DEM contact inputs until the DEM creep test overlays the fit."""
    from peachcal.calibrate import calibrate_dem, dem_sections
    from peachcal.files import emit
    from peachcal.params import load_params, merge_params

    out, plot = _check_output(out), _check_output(plot, figure=True, option="--plot")
    params = load_params(params_file)
    if "creep" not in params:
        raise InputError("no creep section: run fit-creep --out first", file=params_file,
                         key="creep")
    if dt is not None and not dt > 0:
        raise InputError(f"--dt must be positive, got {dt!r}", key="--dt")
    result = calibrate_dem(params, dt=dt)
    sections = dem_sections(result, params)
    # --out gets the whole params document with the dem sections added (the usual
    # call names the same file as PARAMS)
    _write_outputs(out, lambda: merge_params(None, {**params, **sections}), plot,
                   lambda: _figures().calibration_figure(result))
    emit(sections, as_json=as_json, stream=sys.stdout)
    if not as_json:
        inputs = ", ".join(f"{k} = {v:.5g}" for k, v in result.inputs.items())
        click.echo(f"calibrate-dem ({result.model}): rmse_rel {result.rmse_rel_initial:.3g} "
                   f"(fitted values used naively) -> {result.rmse_rel:.2g} in "
                   f"{result.iterations} iterations, {result.dem_runs} DEM runs, "
                   f"{result.wall_time:.1f} s; {inputs}; "
                   f"{'converged' if result.converged else 'NOT converged'}", err=True)


def _seconds_list(text, option="--snapshots"):
    try:
        values = [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise InputError(f"{option} {text!r}: expected seconds separated by commas",
                         key=option) from None
    if not values or any(not v > 0 for v in values) or sorted(values) != values:
        raise InputError(f"{option} {text!r}: positive, increasing times", key=option)
    return values


def _run_options(config, snapshots=None, settle=None, dt=None):
    """Apply --snapshots (text, or a list from a record) and --settle to the scene
    ``config``; check --dt."""
    if snapshots:
        config.snapshots = (_seconds_list(snapshots) if isinstance(snapshots, str)
                            else list(snapshots))
    if settle is not None:
        if settle < 0:
            raise InputError(f"--settle must be >= 0, got {settle!r}", key="--settle")
        config.settle = settle
    if dt is not None and not dt > 0:
        raise InputError(f"--dt must be positive, got {dt!r}", key="--dt")


def _workers(workers, scheduler):
    """--workers checked; by default all cores (none with a --scheduler)."""
    import os

    if workers is not None and workers < 1:
        raise InputError(f"--workers must be 1 or more, got {workers}", key="--workers")
    return workers or (None if scheduler else os.cpu_count() or 1)


@contextlib.contextmanager
def _output_folder(folder):
    """A folder the command writes: one it made is removed again when the command fails
    on bad input, so that nothing is left behind."""
    created = not Path(folder).exists()
    try:
        yield
    except PeachcalError:
        if created:
            shutil.rmtree(folder, ignore_errors=True)
        raise


def _counter(show, unit, total=None):
    """(bar, progress(done, total)) of a tqdm bar on stderr counting ``unit``; the bar
    is None when not shown."""
    bar = None
    if show:
        from tqdm import tqdm

        bar = tqdm(total=total, unit=unit, file=sys.stderr, dynamic_ncols=True)

    def progress(done, total):
        if bar is not None:
            bar.total = total
            bar.update(done - bar.n)

    return bar, progress


@main.command("simulate-box")
@click.argument("params_file", metavar="PARAMS", required=False,
                type=click.Path(path_type=Path))
@click.option("--scene", "scene_file", type=click.Path(path_type=Path),
              help="Scene YAML (default: the shipped data/scenes/pinto2018.yaml).")
@click.option("--out", "run_dir", type=click.Path(path_type=Path),
              help="Run folder to write (required unless --resume).")
@click.option("--snapshots", help="Snapshot times [s] of vibration, e.g. 3600,5400,7200.")
@click.option("--settle", type=float, help="Settling time before the vibration [s].")
@click.option("--seed", type=int, default=0, show_default=True,
              help="Seed of sampled diameters and per-fruit materials.")
@click.option("--dt", type=float, default=None, help="DEM step [s] (default: automatic).")
@click.option("--resume", "resume_dir", type=click.Path(path_type=Path),
              help="Continue an interrupted run in this folder.")
@click.option("--json", "as_json", is_flag=True, help="Print summary.json on stdout.")
@click.option("--quiet", is_flag=True, help="No progress bar.")
@_guarded
def simulate_box_cmd(params_file, scene_file, run_dir, snapshots, settle, seed, dt, resume_dir,
                     as_json, quiet):
    """Run the box of fruit on the vibrating table; write the run folder."""
    from peachcal.box.run import read_run_record, run_box, run_record
    from peachcal.box.scene import load_scene
    from peachcal.files import default_scene, emit
    from peachcal.params import load_params

    record = None
    if resume_dir is not None:
        run_dir = resume_dir
        params, config, seed, dt = read_run_record(run_dir)
    else:
        if params_file is None or run_dir is None:
            raise InputError("give PARAMS and --out RUN_DIR (or --resume RUN_DIR)")
        params = load_params(params_file)
        scene_file = scene_file or default_scene()
        config = load_scene(scene_file)
        _run_options(config, snapshots, settle, dt)
        if Path(run_dir).exists() and not Path(run_dir).is_dir():
            raise InputError("--out names a file, expected a folder", file=run_dir)
        record = run_record(params, scene_file, config, seed=seed, dt=dt)
    show = not (quiet or as_json) and sys.stderr.isatty()
    bar = None
    if show:
        from tqdm import tqdm

        total = config.settle + config.duration
        bar = tqdm(total=total, unit="sim-s", file=sys.stderr, dynamic_ncols=True,
                   bar_format="{l_bar}{bar}| {n:.0f}/{total:.0f} sim-s [{elapsed}<{remaining},"
                              " {rate_fmt}]")

    def progress(t, total):
        if bar is not None:
            bar.update(t - bar.n)

    from peachcal.report.files import box_run_figures

    try:
        with _output_folder(run_dir):
            summary = run_box(params, config, run_dir, seed=seed, dt=dt,
                              resume=resume_dir is not None, progress=progress,
                              render=box_run_figures, record=record)
    finally:
        if bar is not None:
            bar.close()
    emit(summary, as_json=as_json, stream=sys.stdout)
    if not as_json:
        for snap, per in summary["snapshots"].items():
            text = ", ".join(f"{pct} {v['min_mm']:.3f}-{v['max_mm']:.3f} mm"
                             for pct, v in per.items())
            click.echo(f"t = {snap} s: {text}", err=True)
        click.echo(f"simulate-box: {summary['steps']} steps of {summary['dt_s']:.3g} s, "
                   f"{summary['sim_time_s']:g} sim-s in {summary['wall_time_s']:.1f} s wall; "
                   f"wrote {run_dir}", err=True)


def _given_options(names):
    """The command-line spellings of the options among ``names`` (parameter names)
    that the user gave, in that order."""
    ctx = click.get_current_context()
    spelled = {p.name: p.opts[0] for p in ctx.command.params}
    return [spelled[n] for n in names
            if ctx.get_parameter_source(n) == click.core.ParameterSource.COMMANDLINE]


@main.command("ensemble")
@click.argument("params_file", metavar="PARAMS", required=False,
                type=click.Path(path_type=Path))
@click.option("--replicates", type=int, default=20, show_default=True,
              help="Number of box replicates.")
@click.option("--out", "out_dir", type=click.Path(path_type=Path),
              help="Ensemble folder to write (required unless --resume).")
@click.option("--vary", default="population", show_default=True,
              help="What each replicate draws, comma-separated: population (per-fruit "
                   "materials from the creep population), diameters, uncertainty (kn, cn, "
                   "c_flow from their standard errors).")
@click.option("--scene", "scene_file", type=click.Path(path_type=Path),
              help="Scene YAML (default: the shipped data/scenes/pinto2018.yaml).")
@click.option("--snapshots", help="Snapshot times [s] of vibration, e.g. 3600,5400,7200.")
@click.option("--settle", type=float, help="Settling time before the vibration [s].")
@click.option("--seed", type=int, default=0, show_default=True,
              help="Root seed: replicate i is the same whatever the number of workers.")
@click.option("--workers", type=int, help="Local worker processes (default: all cores).")
@click.option("--scheduler", help="Address of an existing Dask scheduler, e.g. "
                                  "tcp://host:8786 (instead of local workers).")
@click.option("--resume", "resume_dir", type=click.Path(path_type=Path),
              help="Complete the ensemble in this folder: only the missing replicates run, "
                   "with the params and options recorded there (PARAMS, if given, must "
                   "be the same; --replicates may grow it).")
@click.option("--dt", type=float, default=None, help="DEM step [s] (default: automatic).")
@click.option("--json", "as_json", is_flag=True, help="Print ensemble.json on stdout.")
@click.option("--quiet", is_flag=True, help="No progress bar.")
@_guarded
def ensemble_cmd(params_file, replicates, out_dir, vary, scene_file, snapshots, settle, seed,
                 workers, scheduler, resume_dir, dt, as_json, quiet):
    """Run many box replicates on Dask; write the bands of fruit deformation."""
    from peachcal.box.ensemble import ensemble_record, read_ensemble_record, run_ensemble
    from peachcal.box.scene import load_scene
    from peachcal.files import default_scene, emit
    from peachcal.params import load_params

    record = None
    if resume_dir is not None:
        given = _given_options(("out_dir", "vary", "scene_file", "snapshots", "settle",
                                "seed", "dt"))
        if given:
            raise InputError(f"{given[0]} with --resume: a resumed ensemble keeps the "
                             "options it was started with (only --replicates may grow it)",
                             key=given[0])
        out_dir = resume_dir
        inputs, params, config = read_ensemble_record(out_dir, params_file)
        names, seed, dt = tuple(inputs["vary"]), inputs["seed"], inputs["dt"]
        if _given_options(("replicates",)):
            if replicates < inputs["replicates"]:
                raise InputError(f"--replicates {replicates} with --resume: the ensemble "
                                 f"has {inputs['replicates']}; it may grow, not shrink",
                                 key="--replicates")
            # replicate i is seeded by child i whatever their number: the new ones
            # extend the ensemble as if it had been started with them
            record = {**inputs, "replicates": replicates}
        else:
            replicates = inputs["replicates"]
    elif params_file is None or out_dir is None:
        raise InputError("give PARAMS and --out DIR (or --resume DIR)")
    if replicates < 1:
        raise InputError(f"--replicates must be 1 or more, got {replicates}", key="--replicates")
    workers = _workers(workers, scheduler)
    if resume_dir is None:
        params = load_params(params_file)
        scene_file = Path(scene_file or default_scene())
        config = load_scene(scene_file)
        _run_options(config, snapshots, settle, dt)
        names = tuple(v.strip() for v in vary.split(",") if v.strip())
        record = ensemble_record(params, params_file, scene_file, config,
                                 replicates=replicates, vary=names, seed=seed, dt=dt)
    out_dir = Path(out_dir)
    bar, progress = _counter(not (quiet or as_json) and sys.stderr.isatty(), "replicate",
                             replicates)

    from peachcal.report.files import ensemble_figures

    try:
        with _output_folder(out_dir):
            doc = run_ensemble(params, config, out_dir, replicates=replicates, seed=seed,
                               vary=names, workers=workers, scheduler=scheduler,
                               resume=resume_dir is not None, dt=dt, progress=progress,
                               render=ensemble_figures, record=record)
    finally:
        if bar is not None:
            bar.close()
    emit(doc, as_json=as_json, stream=sys.stdout)
    if not as_json:
        last = max(config.snapshots)
        for pct, bands in doc["quantiles"].items():
            b = bands.get(f"{last:g}")
            if b:
                click.echo(f"{pct} at {last:g} s: 90 % band {b['q05']:.3f}-{b['q95']:.3f} mm, "
                           f"median {b['q50']:.3f} mm ({b['n']} fruits)", err=True)
        click.echo(f"ensemble: {doc['completed']} of {replicates} replicates in "
                   f"{doc['wall_time_s']:.1f} s wall; wrote {out_dir}", err=True)
    if doc["failed"]:
        for f in doc["failed"]:
            click.echo(f"peachcal: error: replicate {f['replicate']} failed twice: "
                       f"{f['error']}", err=True)
        raise SystemExit(1)


@main.command("sensitivity")
@click.argument("params_file", metavar="PARAMS", type=click.Path(path_type=Path))
@click.option("--samples", type=int, default=16, show_default=True,
              help="Sobol samples N (a power of 2): N (D + 2) box runs for D inputs.")
@click.option("--out", "out_dir", required=True, type=click.Path(path_type=Path),
              help="Folder to write sensitivity.json and sensitivity.png into.")
@click.option("--range", "ranges", multiple=True, metavar="INPUT=S",
              help="Half-width of an input's range relative to its value (default 0.2), "
                   "e.g. --range kn=0.1; inputs: kn, cn, c_flow, density, diameter, mu, "
                   "amplitude, frequency.")
@click.option("--scene", "scene_file", type=click.Path(path_type=Path),
              help="Scene YAML (default: the shipped data/scenes/pinto2018.yaml).")
@click.option("--snapshots", help="Snapshot times [s]; the last is the output's.")
@click.option("--settle", type=float, help="Settling time before the vibration [s].")
@click.option("--seed", type=int, default=0, show_default=True, help="Seed of the sampling.")
@click.option("--workers", type=int, help="Local worker processes (default: all cores).")
@click.option("--scheduler", help="Address of an existing Dask scheduler.")
@click.option("--dt", type=float, default=None, help="DEM step [s] (default: automatic).")
@click.option("--json", "as_json", is_flag=True, help="Print sensitivity.json on stdout.")
@click.option("--quiet", is_flag=True, help="No progress bar.")
@_guarded
def sensitivity_cmd(params_file, samples, out_dir, ranges, scene_file, snapshots, settle, seed,
                    workers, scheduler, dt, as_json, quiet):
    """Global (Sobol) sensitivity of each PCT's deformation to the contact and scene
    inputs."""

    from peachcal.box.scene import load_scene
    from peachcal.box.sensitivity import run_sensitivity
    from peachcal.files import default_scene, emit
    from peachcal.params import load_params
    from peachcal.report.files import sensitivity_figures

    parsed = {}
    for item in ranges:
        name, _, value = item.partition("=")
        try:
            parsed[name.strip()] = float(value)
        except ValueError:
            raise InputError(f"--range {item!r}: expected INPUT=S, e.g. kn=0.1",
                             key="--range") from None
    workers = _workers(workers, scheduler)
    params = load_params(params_file)
    config = load_scene(scene_file or default_scene())
    _run_options(config, snapshots, settle, dt)
    out_dir = Path(out_dir)
    bar, progress = _counter(not (quiet or as_json) and sys.stderr.isatty(), "run")
    try:
        with _output_folder(out_dir):
            doc = run_sensitivity(params, config, out_dir, samples=samples, seed=seed,
                                  ranges=parsed, workers=workers, scheduler=scheduler,
                                  dt=dt, progress=progress, render=sensitivity_figures)
    finally:
        if bar is not None:
            bar.close()
    emit(doc, as_json=as_json, stream=sys.stdout)
    if not as_json:
        for pct, per in doc["indices"].items():
            ranked = sorted(per.items(), key=lambda kv: -kv[1]["ST"])[:3]
            click.echo(f"{pct}: " + ", ".join(
                f"{name} ST {v['ST']:.2f} ± {v['ST_conf']:.2f} (S1 {v['S1']:.2f})"
                for name, v in ranked), err=True)
        click.echo(f"sensitivity: {doc['runs']} box runs in {doc['wall_time_s']:.1f} s wall; "
                   f"wrote {out_dir}", err=True)


@main.command("validate")
@click.argument("run_dir", metavar="RUN", type=click.Path(path_type=Path))
@click.option("--measured", required=True, type=click.Path(path_type=Path),
              help="Measured deformations: per fruit, or the paper's range summary.")
@click.option("--out", type=click.Path(path_type=Path), help="YAML file for the metrics.")
@click.option("--json", "as_json", is_flag=True, help="Print the document as JSON on stdout.")
@click.option("--plot", type=click.Path(path_type=Path), help="Figure file (.png, .pdf, .svg).")
@_guarded
def validate_cmd(run_dir, measured, out, as_json, plot):
    """Compare a box run with measured deformations (the paper's metrics)."""
    from peachcal.box.validate import validate
    from peachcal.files import emit

    out, plot = _check_output(out), _check_output(plot, figure=True, option="--plot")
    doc, _ = validate(run_dir, measured)
    _write_outputs(out, lambda: doc, plot, lambda: _figures().validation_figure(doc))
    emit(doc, as_json=as_json, stream=sys.stdout)
    if not as_json:
        def text(m):
            if doc["kind"] == "per-fruit":
                r2 = "–" if m["r2"] is None else f"{m['r2']:.3f}"
                return (f"R2 {r2}, RMSE {m['rmse_mm']:.3f} mm, within 0.2 mm "
                        f"{m['share_within_0.2mm']:.0%}, under {m['share_under_0.2mm']:.0%}"
                        f", over {m['share_over_0.2mm']:.0%}")
            return (f"simulated {m['sim_min_mm']:.2f}-{m['sim_max_mm']:.2f} mm, "
                    f"measured {m['exp_min_mm']:.2f}-{m['exp_max_mm']:.2f} mm, "
                    f"{'inside' if m['inside_measured_range'] else 'NOT inside'}, "
                    f"covers {m['measured_range_covered']:.0%} of the measured range")

        under = doc.get("under_load_metrics")
        differs = under is not None and under != doc["metrics"]
        click.echo(f"observable: {doc['observable']}", err=True)
        for pct, per in doc["metrics"].items():
            for duration, m in per.items():
                click.echo(f"{pct} {duration} s: {text(m)}", err=True)
                if differs and duration in under.get(pct, {}):
                    click.echo(f"{pct} {duration} s under load (the paper's comparison): "
                               f"{text(under[pct][duration])}", err=True)
        if "ensemble" in doc:
            ens = doc["ensemble"]
            click.echo(f"ensemble of {ens['replicates']} replicates, {ens['band']} band: mean "
                       f"coverage {ens['coverage_mean']:.0%}", err=True)
            for pct, per in ens["per_pct"].items():
                for duration, e in per.items():
                    extra = (f", CRPS {e['crps_mm']:.3f} mm" if "crps_mm" in e else
                             f", measured ends: CRPS {e['min']['crps_mm']:.3f} / "
                             f"{e['max']['crps_mm']:.3f} mm")
                    click.echo(f"  {pct} {duration} s: coverage {e['coverage']:.0%}{extra}",
                               err=True)


@main.command("close-loop")
@click.argument("params_file", metavar="PARAMS", type=click.Path(path_type=Path))
@click.option("--measured", required=True, type=click.Path(path_type=Path),
              help="Measured box deformations: per fruit, or the paper's range summary.")
@click.option("--scene", "scene_file", type=click.Path(path_type=Path),
              help="Scene file (default: the shipped data/scenes/pinto2018.yaml).")
@click.option("--out", "out_dir", type=click.Path(path_type=Path), default="close-loop",
              show_default=True, help="Folder for the report, the figure and the runs.")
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
@click.option("--seed", type=int, default=0, show_default=True,
              help="Seed of sampled diameters and per-fruit materials (with --replicates: "
                   "the ensembles' root seed).")
@click.option("--replicates", type=int, default=None,
              help="Run every model as an ensemble of N >= 2 boxes with per-fruit materials "
                   "from the creep population: c_flow with its fruit-to-fruit spread, the "
                   "held-out durations against the 90 % band.")
@click.option("--workers", type=int,
              help="With --replicates: local worker processes (default: all cores).")
@click.option("--scheduler", help="With --replicates: address of an existing Dask "
                                  "scheduler, e.g. tcp://host:8786 (instead of local workers).")
@click.option("--json", "as_json", is_flag=True, help="Print close_loop.json on stdout.")
@click.option("--plot", type=click.Path(path_type=Path),
              help="Also write the figure here (.png, .pdf, .svg).")
@click.option("--quiet", is_flag=True, help="No progress bar.")
@_guarded
def close_loop_cmd(params_file, measured, scene_file, out_dir, calibrate_on, material,
                   diameters, before_run, seed, replicates, workers, scheduler, as_json, plot,
                   quiet):
    """Residual of the box model against measurements -> the effect it lacks -> add it,
    rerun, report the error before and after."""
    from peachcal.box.close_loop import close_loop
    from peachcal.box.measured import read_measured
    from peachcal.box.scene import load_scene
    from peachcal.files import default_scene, emit, write_atomic
    from peachcal.params import load_params
    from peachcal.report.files import box_run_figures, close_loop_files, ensemble_figures

    plot = _check_output(plot, figure=True, option="--plot")
    for option, value in (("--workers", workers), ("--scheduler", scheduler)):
        if replicates is None and value is not None:
            raise InputError(f"{option} runs the replicates of --replicates: give "
                             "--replicates N too", key=option)
    if replicates is not None:
        if replicates < 2:
            raise InputError(f"--replicates must be 2 or more (the spread of c_flow over the "
                             f"replicates needs two), got {replicates}", key="--replicates")
        workers = _workers(workers, scheduler)
    params = load_params(params_file)
    config = load_scene(scene_file or default_scene())
    if material:
        config.material = material
    if diameters:
        config.diameters = diameters
    durations = None
    if calibrate_on:
        durations = _seconds_list(calibrate_on, "--calibrate-on")
    read_measured(measured)  # bad input fails here, before any run
    bar = None
    if not (quiet or as_json) and sys.stderr.isatty():
        from tqdm import tqdm

        unit = "sim-s" if replicates is None else "replicates"
        bar = tqdm(unit=unit, file=sys.stderr, dynamic_ncols=True, leave=False,
                   bar_format="{desc} {l_bar}{bar}| {n:.0f}/{total:.0f} " + unit
                              + " [{elapsed}<{remaining}]")

    def progress(label, t, total):
        if bar is not None:
            if bar.desc != label:
                bar.reset(total=total)
                bar.set_description_str(label)
            bar.update(t - bar.n)

    try:
        doc = close_loop(params, measured, config, out_dir, seed=seed, calibrate_on=durations,
                         before_run=before_run, progress=progress, render=close_loop_files,
                         render_run=box_run_figures, replicates=replicates, workers=workers,
                         scheduler=scheduler, render_ensemble=ensemble_figures)
    finally:
        if bar is not None:
            bar.close()
    if plot is not None:
        figures = _figures()
        write_atomic(plot, figures.figure_bytes(figures.close_loop_figure(doc), plot))
    emit(doc, as_json=as_json, stream=sys.stdout)
    if not as_json:
        effect = doc["effect"]
        click.echo(f"close-loop: effect {', '.join(effect['effects']) or 'none'}"
                   + (f" (ambiguous with {', '.join(effect['ambiguous_with'])})"
                      if effect["ambiguous_with"] else ""), err=True)
        for label, entry in (("before", doc["before"]), ("after", doc["after"])):
            if entry:
                parts = [f"{part} mean |error| {entry[part]['mean_abs_error_mm']:.3f} mm"
                         for part in ("calibration", "held_out") if entry.get(part)]
                click.echo(f"  {label}: {', '.join(parts)}", err=True)
        added = (effect.get("added") or {}).get("c_flow") or {}
        if added.get("uncertainty"):
            u = added["uncertainty"]
            lo, hi = u["combined_interval"]
            click.echo(f"  c_flow {added['value']:.4g} N s/m: fit se {u['fit_stderr'] or 0:.2g},"
                       f" sd over {u['replicates']} replicates {u['replicate_sd']:.2g}, "
                       f"combined se {u['combined_stderr']:.2g}, {u['level']:.0%} interval "
                       f"{lo:.4g}-{'inf' if hi is None else format(hi, '.4g')} N s/m", err=True)
        check = doc.get("held_out_check")
        for label in ("after", "before"):
            if check and check.get(label):
                click.echo(f"  held out ({', '.join(f'{d:g}' for d in check['durations_s'])}"
                           f" s), {label} ensemble's {check[label]['band']} band: coverage "
                           f"{check[label]['coverage']:.0%}, interval score "
                           f"{check[label]['interval_score_mm']:.3f} mm", err=True)
        click.echo(f"close-loop: wrote {out_dir}/close_loop.md, close_loop.json, "
                   "close_loop.png, params_closed.yaml, runs/", err=True)


@main.command("demo")
@click.option("--out", "out_dir", type=click.Path(path_type=Path), default="peachcal-demo",
              show_default=True, help="Folder for params.yaml, figures and report.md.")
@click.option("--json", "as_json", is_flag=True, help="Print the summary as JSON on stdout.")
@_guarded
def demo_cmd(out_dir, as_json):
    """Run the pipeline on the shipped data into one folder with a report."""
    from peachcal.demo import run_demo
    from peachcal.files import emit

    summary = run_demo(out_dir)
    emit(summary, as_json=as_json, stream=sys.stdout)
    if not as_json:
        folders = ", ".join(f"{name}/" for name in summary["folders"])
        click.echo(f"peachcal demo: wrote {', '.join(summary['files'])} and {folders} to "
                   f"{out_dir}", err=True)


if __name__ == "__main__":  # pragma: no cover
    main()
