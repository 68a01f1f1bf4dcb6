"""The ``peachcal`` command line (DESIGN.md §5). Commands stay thin: they read,
call the library, and write through :mod:`export`. Bad input is one line on
stderr and exit status 2; nothing is written unless the whole command succeeds."""

import functools
import logging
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
                seen = set()
                for w in caught:
                    text = str(w.message)
                    if issubclass(w.category, UserWarning) and text not in seen:
                        seen.add(text)
                        click.echo(f"peachcal: warning: {text}", err=True)

    return wrapper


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
    from peachcal.fit import fit_creep
    from peachcal.load import read_creep_csv

    tests = [read_creep_csv(f) for f in files]
    return tests, [fit_creep(t, model) for t in _progress(tests, "fit-creep")]


def _fit_friction_files(files, model):
    from peachcal.fit import fit_friction
    from peachcal.load import read_friction_csv

    return fit_friction([read_friction_csv(f) for f in files], model)


def _write_outputs(out, sections, plot, figure):
    """Merge into params.yaml, then the figure; everything was computed before."""
    from peachcal import export, plotting

    payload = None
    if out is not None:
        payload = export.dump_yaml(export.merge_params(out, sections))
    image = plotting.figure_bytes(figure(), plot) if plot is not None else None
    if payload is not None:
        export.write_atomic(out, payload)
        log.info("wrote %s", out)
    if image is not None:
        export.write_atomic(plot, image)
        log.info("wrote %s", plot)


_MODEL_HELP = "kv (the paper's), kv-instant, burgers or kv2."


@main.command("fit-creep")
@click.argument("files", nargs=-1, required=True, type=click.Path(path_type=Path))
@click.option("--model", default="kv", show_default=True,
              type=click.Choice(["kv", "kv-instant", "burgers", "kv2"]), help=_MODEL_HELP)
@click.option("--out", type=click.Path(path_type=Path),
              help="params.yaml to write or merge the 'creep' section into.")
@click.option("--json", "as_json", is_flag=True, help="Print the document as JSON on stdout.")
@click.option("--plot", type=click.Path(path_type=Path), help="Figure file (.png, .pdf, .svg).")
@_guarded
def fit_creep_cmd(files, model, out, as_json, plot):
    """Fit a creep model to one or several creep-test CSV files."""
    from peachcal import export, plotting

    out, plot = _check_output(out), _check_output(plot, figure=True, option="--plot")
    tests, fits = _fit_creep_files(files, model)
    doc = export.creep_document(fits)
    sections = {"creep": doc, "fruit": export.fruit_section(tests)}
    _write_outputs(out, sections, plot, lambda: plotting.creep_figure(fits))
    export.emit(doc, as_json=as_json, stream=sys.stdout)
    if not as_json:
        _echo_creep(doc)


def _fmt(p, digits=4):
    err = "n/a" if p["stderr"] is None else f"{p['stderr']:.{digits}g}"
    unit = "" if p["unit"] == "1" else f" {p['unit']}"
    return f"{p['value']:.{digits}g} ± {err}{unit}"


def _echo_creep(doc):
    entries = doc.get("specimens", [doc])
    for entry in entries:
        params = ", ".join(f"{k} = {_fmt(v)}" for k, v in entry["parameters"].items())
        flag = " (residual structured)" if entry["diagnosis"]["structured"] else ""
        click.echo(f"{entry['sample_id']}: {params}; rmse {entry['statistics']['rmse']:.3g} m"
                   f"{flag}", err=True)
    if "population" in doc:
        params = ", ".join(f"{k} = {_fmt(v)}" for k, v in doc["parameters"].items())
        click.echo(f"population ({doc['population']['n_specimens']} specimens): {params}",
                   err=True)


@main.command("fit-friction")
@click.argument("files", nargs=-1, required=True, type=click.Path(path_type=Path))
@click.option("--model", default="coulomb", show_default=True,
              type=click.Choice(["coulomb", "offset"]),
              help="coulomb: F = mu N through the origin; offset: F = c + mu N.")
@click.option("--out", type=click.Path(path_type=Path),
              help="params.yaml to write or merge the 'friction' section into.")
@click.option("--json", "as_json", is_flag=True, help="Print the document as JSON on stdout.")
@click.option("--plot", type=click.Path(path_type=Path), help="Figure file (.png, .pdf, .svg).")
@_guarded
def fit_friction_cmd(files, model, out, as_json, plot):
    """Fit the Coulomb friction coefficient to shear-box CSV files (trials pooled)."""
    from peachcal import export, plotting

    out, plot = _check_output(out), _check_output(plot, figure=True, option="--plot")
    fit = _fit_friction_files(files, model)
    doc = export.friction_document(fit)
    _write_outputs(out, {"friction": doc}, plot, lambda: plotting.friction_figure(fit))
    export.emit(doc, as_json=as_json, stream=sys.stdout)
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
    from peachcal import export, plotting
    from peachcal.calibrate import calibrate_dem

    out, plot = _check_output(out), _check_output(plot, figure=True, option="--plot")
    params = export.load_params(params_file)
    if "creep" not in params:
        raise InputError("no creep section: run fit-creep --out first", file=params_file,
                         key="creep")
    if dt is not None and not dt > 0:
        raise InputError(f"--dt must be positive, got {dt!r}", key="--dt")
    result = calibrate_dem(params, dt=dt)
    sections = export.dem_sections(result, params)
    # --out gets the whole params document with the dem sections added (the usual
    # call names the same file as PARAMS)
    payload = (export.dump_yaml(export.merge_params(None, {**params, **sections}))
               if out is not None else None)
    image = (plotting.figure_bytes(plotting.calibration_figure(result), plot)
             if plot is not None else None)
    if payload is not None:
        export.write_atomic(out, payload)
    if image is not None:
        export.write_atomic(plot, image)
    export.emit(sections, as_json=as_json, stream=sys.stdout)
    if not as_json:
        inputs = ", ".join(f"{k} = {v:.5g}" for k, v in result.inputs.items())
        click.echo(f"calibrate-dem ({result.model}): rmse_rel {result.rmse_rel_initial:.3g} "
                   f"(fitted values used naively) -> {result.rmse_rel:.2g} in "
                   f"{result.iterations} iterations, {result.dem_runs} DEM runs, "
                   f"{result.wall_time:.1f} s; {inputs}; "
                   f"{'converged' if result.converged else 'NOT converged'}", err=True)


@main.command("demo")
@click.option("--out", "out_dir", type=click.Path(path_type=Path), default="peachcal-demo",
              show_default=True, help="Folder for params.yaml, figures and report.md.")
@click.option("--json", "as_json", is_flag=True, help="Print the summary as JSON on stdout.")
@_guarded
def demo_cmd(out_dir, as_json):
    """Run the pipeline on the shipped data into one folder with a report."""
    from peachcal import demo, export

    summary = demo.run_demo(out_dir)
    export.emit(summary, as_json=as_json, stream=sys.stdout)
    if not as_json:
        click.echo(f"peachcal demo: wrote {', '.join(summary['files'])} to {out_dir}", err=True)


if __name__ == "__main__":  # pragma: no cover
    main()
