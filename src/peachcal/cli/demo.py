"""``peachcal demo``: the whole pipeline on the shipped data (peachcal.demo)."""

from pathlib import Path

import click

from peachcal.cli import options
from peachcal.cli.errors import guarded
from peachcal.cli.outputs import print_result

__all__ = ["demo_cmd"]


@click.command("demo")
@options.out("Folder for params.yaml, figures and report.md.", dest="out_dir",
             default="peachcal-demo", show_default=True)
@options.as_json("Print the summary as JSON on stdout.")
@guarded
def demo_cmd(out_dir, as_json):
    """Run the pipeline on the shipped data into one folder with a report."""
    from peachcal.demo import run_demo
    from peachcal.report.summaries import demo_summary

    summary = run_demo(out_dir)
    print_result(summary, as_json=as_json,
                 summary=lambda: demo_summary(summary, Path(out_dir)))
