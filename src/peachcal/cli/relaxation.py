"""``fit-relaxation``: stress-relaxation CSV files -> the ``relaxation`` section of
params.yaml (lab.relaxation_diagnosis), with the creep equivalent that calibrate-dem
reads where no creep test exists (docs/relaxation.md)."""

import click

from peachcal.cli import options
from peachcal.cli.errors import guarded
from peachcal.cli.outputs import check_output, print_result, write_outputs

__all__ = ["fit_relaxation_cmd"]


def _models():
    from peachcal.lab.relaxation import RELAXATION_MODELS

    return RELAXATION_MODELS


def _sections(out, doc):
    """The sections --out merges: ``relaxation``, and ``creep`` (the creep equivalent,
    ``source: relaxation``) where PARAMS holds no creep section or only one that came
    from a relaxation test."""
    from pathlib import Path

    from peachcal.lab.relaxation_diagnosis import creep_section
    from peachcal.params import load_params, merge_params

    existing = load_params(out) if out is not None and Path(out).exists() else {}
    sections = {"relaxation": doc}
    creep = existing.get("creep")
    if creep is None or creep.get("source") == "relaxation":
        equivalent = creep_section(doc)
        if equivalent is not None:
            sections["creep"] = equivalent
    return merge_params(out, sections)


def _summary(doc):
    lines = []
    for entry in doc.get("specimens") or [doc]:
        params = ", ".join(
            f"{name} = {p['value']:.4g}" + ("" if p["stderr"] is None else
                                            f" ± {p['stderr']:.2g}") + f" {p['unit']}"
            for name, p in entry["parameters"].items())
        lines.append(f"{entry['sample_id']}: {entry['model']}: {params}; "
                     f"rmse {entry['statistics']['rmse']:.3g} N")
        effects = entry["diagnosis"].get("effects")
        if effects:
            lines.append(f"  diagnosis: {', '.join(effects)}")
        creep = entry.get("creep_equivalent")
        if creep is not None:
            values = ", ".join(f"{n} = {p['value']:.4g} {p['unit']}"
                               for n, p in creep["parameters"].items())
            lines.append(f"  creep equivalent ({creep['model']}, "
                         f"{'exact' if creep['interconversion']['exact'] else 'fitted'}): "
                         f"{values}")
    return "\n".join(lines)


def _figure(fits):
    """Data and fit [N] of each specimen, the residual [mN] below."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(8, 6.5))
    top, bottom = fig.subplots(2, 1, sharex=True, gridspec_kw={"height_ratios": [2.2, 1]})
    for i, fit in enumerate(fits):
        color = f"C{i % 10}"
        t = fit.test.t if len(fit.test.t) == len(fit.curve) else None
        t = fit.test.t[-len(fit.curve):] if t is None else t
        stride = max(1, len(t) // 600)
        data = fit.curve + fit.residual
        top.plot(t[::stride], data[::stride], ".", ms=2.5, color=color, alpha=0.45)
        top.plot(t, fit.curve, "-", lw=1.2, color=color,
                 label=f"{fit.test.sample_id}: {fit.model}")
        bottom.plot(t[::stride], fit.residual[::stride] * 1e3, ".", ms=2, color=color)
    top.set_ylabel("force [N]")
    top.set_title("relaxation fit (points: data; lines: fit)")
    top.legend(fontsize=7)
    top.grid(alpha=0.3)
    bottom.axhline(0, color="k", lw=0.8)
    bottom.set_xlabel("time [s]")
    bottom.set_ylabel("residual [mN]")
    bottom.grid(alpha=0.3)
    return fig


@click.command("fit-relaxation")
@options.files_argument()
@click.option("--model", default="maxwell", show_default=True,
              type=options.LibraryChoice(_models, extra=("auto",)),
              help="maxwell: the standard linear solid (k_e + k_1 exp(-t/tau_1)); "
                   "maxwell2: two arms; prony: the arms BIC chooses (1-4); peleg: "
                   "Peleg's F0 t/(F0 - F) = k1 + k2 t; auto: the Prony series BIC "
                   "prefers.")
@options.out("params.yaml to write or merge the 'relaxation' section (and, without a "
             "measured creep section, its creep equivalent) into.")
@options.as_json()
@options.plot()
@options.columns()
@guarded
def fit_relaxation_cmd(files, model, out, as_json, plot, columns):
    """Fit a relaxation model to stress-relaxation CSV files."""
    from peachcal.lab.relaxation_diagnosis import fit_relaxation_files

    out, plot = check_output(out), check_output(plot, figure=True, option="--plot")
    fits, sections = fit_relaxation_files(files, model, columns)
    doc = sections["relaxation"]
    write_outputs(out, lambda: _sections(out, doc), plot, lambda: _figure(fits))
    print_result(doc, as_json=as_json, summary=lambda: _summary(doc))
