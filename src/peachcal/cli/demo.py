"""``peachcal demo``: the whole pipeline on the shipped data (peachcal.demo)."""

import sys
from pathlib import Path

import click

from peachcal.cli import options
from peachcal.cli.errors import guarded

__all__ = ["demo_cmd"]


@click.command("demo")
@options.out("Folder for params.yaml, figures and report.md.", dest="out_dir",
             default="peachcal-demo", show_default=True)
@options.as_json("Print the summary as JSON on stdout.")
@guarded
def demo_cmd(out_dir, as_json):
    """Run the pipeline on the shipped data into one folder with a report."""
    from peachcal.demo import run_demo
    from peachcal.files import emit
    from peachcal.report.summaries import demo_summary

    summary = run_demo(out_dir)
    emit(summary, as_json=as_json, stream=sys.stdout)
    if not as_json:
        click.echo(demo_summary(summary, Path(out_dir)), err=True)
