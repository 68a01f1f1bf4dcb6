"""The lab commands: ``fit-creep``, ``fit-friction`` (lab.pipeline) and
``calibrate-dem`` (calibrate). Each parses, calls the library, writes through
cli.outputs and prints report.summaries' text on stderr."""


import click

from peachcal.cli import options
from peachcal.cli.errors import guarded
from peachcal.cli.outputs import check_output, merged, print_result, write_outputs
from peachcal.cli.progress import progress_bar
from peachcal.errors import InputError

__all__ = ["calibrate_dem_cmd", "fit_creep_cmd", "fit_friction_cmd"]


def _creep_models():
    from peachcal.lab.catalogue import MODEL_NAMES

    return MODEL_NAMES


def _friction_models():
    from peachcal.lab.fit import FRICTION_FIT_MODELS

    return FRICTION_FIT_MODELS


@click.command("fit-creep")
@options.files_argument()
@click.option("--model", default="kv", show_default=True,
              type=options.LibraryChoice(_creep_models, extra=("auto",)),
              help="The creep model (kv: the paper's; burgers4: Mohsenin's four-element "
                   "body), or auto: the model the diagnosis of the residual chooses")
@options.out("params.yaml to write or merge the 'creep' section into.")
@options.as_json()
@options.plot()
@options.columns()
@guarded
def fit_creep_cmd(files, model, out, as_json, plot, columns):
    """Fit a creep model to one or several creep-test CSV files."""
    from peachcal.lab.pipeline import fit_creep_files
    from peachcal.report.figures import creep_figure
    from peachcal.report.summaries import creep_summary

    out, plot = check_output(out), check_output(plot, figure=True, option="--plot")
    with progress_bar("file", show=len(files) >= 5, leave=False) as update:
        fits, sections = fit_creep_files(files, model, progress=update, columns=columns)
    write_outputs(out, merged(out, sections), plot, lambda: creep_figure(fits))
    print_result(sections["creep"], as_json=as_json,
                 summary=lambda: creep_summary(sections["creep"]))


@click.command("fit-friction")
@options.files_argument()
@click.option("--model", default="coulomb", show_default=True,
              type=options.LibraryChoice(_friction_models, extra=("auto",)),
              help="coulomb: F = mu N through the origin; offset: F = c + mu N; "
                   "load-dependent: F = (mu + beta N) N; auto: the diagnosed one.")
@options.out("params.yaml to write or merge the 'friction' section into.")
@options.as_json()
@options.plot()
@options.columns()
@guarded
def fit_friction_cmd(files, model, out, as_json, plot, columns):
    """Fit the Coulomb friction coefficient to shear-box CSV files (trials pooled)."""
    from peachcal.lab.pipeline import fit_friction_files
    from peachcal.report.figures import friction_figure
    from peachcal.report.summaries import friction_summary

    out, plot = check_output(out), check_output(plot, figure=True, option="--plot")
    fit, doc = fit_friction_files(files, model, columns=columns)
    write_outputs(out, merged(out, {"friction": doc}), plot, lambda: friction_figure(fit))
    print_result(doc, as_json=as_json,
                 summary=lambda: friction_summary(doc))


@click.command("calibrate-dem")
@options.params_argument()
@options.out("params.yaml to write the 'dem' and 'calibration' sections into.")
@options.as_json()
@options.plot("Overlay figure (.png, .pdf, .svg).")
@options.dt("DEM step [s] of the calibration runs (default: the test / 30000).")
@guarded
def calibrate_dem_cmd(params_file, out, as_json, plot, dt):
    """Calibrate the DEM contact inputs until the DEM creep test overlays the fit."""
    from peachcal.calibrate import calibrate_dem, dem_sections
    from peachcal.params import load_params, merge_params
    from peachcal.report.figures import calibration_figure
    from peachcal.report.summaries import calibration_summary

    out, plot = check_output(out), check_output(plot, figure=True, option="--plot")
    params = load_params(params_file)
    if "creep" not in params:
        raise InputError("no creep section: run fit-creep --out first", file=params_file,
                         key="creep")
    result = calibrate_dem(params, dt=dt)
    sections = dem_sections(result, params)
    # --out gets the whole params document with the dem sections added (the usual
    # call names the same file as PARAMS)
    write_outputs(out, lambda: merge_params(None, {**params, **sections}), plot,
                  lambda: calibration_figure(result))
    print_result(sections, as_json=as_json,
                 summary=lambda: calibration_summary(result))
