"""The ``peachcal`` command line (docs/commands.md): the click group ``main`` and its
commands. A command parses its options, calls one library function (with the render
hooks of report.files and a progress bar where it has them), writes through
cli.outputs and peachcal.files, and prints the summary of report.summaries on stderr.

``lab``, ``relaxation``, ``box`` and ``demo`` hold the commands; ``options`` the
options they share; ``errors`` the guard that turns a peachcal error into one line
and exit status 2; ``outputs`` the checks and atomic writes of --out and --plot;
``progress`` the progress bar. Each command imports what it runs when it runs, so
``peachcal --help`` loads no numerical library. Nothing is written unless the whole
command succeeds."""

import logging
import sys

import click

from peachcal import __version__
from peachcal.cli.box import (
    close_loop_cmd,
    ensemble_cmd,
    sensitivity_cmd,
    simulate_box_cmd,
    validate_cmd,
)
from peachcal.cli.demo import demo_cmd
from peachcal.cli.lab import calibrate_dem_cmd, fit_creep_cmd, fit_friction_cmd
from peachcal.cli.relaxation import fit_relaxation_cmd

__all__ = ["main"]


@click.group()
@click.version_option(__version__, prog_name="peachcal")
@click.option("-v", "--verbose", is_flag=True, help="Log progress on stderr.")
def main(verbose):
    """Calibrate and simulate post-harvest fruit mechanics (Pinto & Ferraz 2018)."""
    logging.basicConfig(level=logging.INFO if verbose else logging.WARNING,
                        format="peachcal: %(message)s", stream=sys.stderr)


for _command in (fit_creep_cmd, fit_friction_cmd, fit_relaxation_cmd, calibrate_dem_cmd,
                 simulate_box_cmd,
                 ensemble_cmd, sensitivity_cmd, validate_cmd, close_loop_cmd, demo_cmd):
    main.add_command(_command)
