"""Figures of the fits, as matplotlib ``Figure`` objects built without pyplot (no global
state, no window; a notebook shows them inline once). matplotlib is imported lazily.
:func:`figure_bytes` renders one to PNG/PDF/SVG bytes for an atomic write."""

import io
from pathlib import Path

__all__ = ["creep_figure", "figure_bytes", "friction_figure"]


def _figure(**kwargs):
    from matplotlib.figure import Figure

    return Figure(**kwargs)


def _colors():
    import matplotlib

    return matplotlib.rcParams["axes.prop_cycle"].by_key()["color"]


def figure_bytes(fig, path):
    """Render ``fig`` in the format named by ``path``'s suffix."""
    fmt = Path(path).suffix.lstrip(".").lower() or "png"
    buf = io.BytesIO()
    fig.savefig(buf, format=fmt, dpi=130, bbox_inches="tight")
    return buf.getvalue()


def creep_figure(fits):
    """Data and fitted curve of each specimen [mm], residual [µm] against time below."""
    fig = _figure(figsize=(8, 6.5))
    top, bottom = fig.subplots(2, 1, sharex=True, gridspec_kw={"height_ratios": [2.2, 1]})
    colors = _colors()
    for i, fit in enumerate(fits):
        c = colors[i % len(colors)]
        t = fit.test.t
        stride = max(1, len(t) // 600)
        top.plot(t[::stride], fit.test.x[::stride] * 1e3, ".", ms=2.5, color=c, alpha=0.45)
        label = f"{fit.test.sample_id}: k={fit.parameters['k'].value:.0f} N/m, " \
                f"t_rel={fit.parameters['t_rel'].value:.1f} s"
        top.plot(t, fit.curve * 1e3, "-", lw=1.2, color=c, label=label)
        bottom.plot(t[::stride], fit.residual[::stride] * 1e6, ".", ms=2, color=c, alpha=0.6)
    top.set_ylabel("displacement [mm]")
    top.set_title(f"creep fit, model {fits[0].model.name} (points: data; lines: fit)")
    top.legend(fontsize=7, loc="lower right")
    top.grid(alpha=0.3)
    bottom.axhline(0, color="k", lw=0.8)
    bottom.set_xlabel("time [s]")
    bottom.set_ylabel("residual [µm]")
    bottom.grid(alpha=0.3)
    fig.align_ylabels()
    return fig


def friction_figure(fit):
    """Shear against normal force with the fitted law; residuals below."""
    import numpy as np

    fig = _figure(figsize=(6.5, 6))
    top, bottom = fig.subplots(2, 1, sharex=True, gridspec_kw={"height_ratios": [2.2, 1]})
    order = np.argsort(fit.normal)
    top.plot(fit.normal, fit.shear, "o", ms=4, label="trials")
    n_line = np.linspace(0, fit.normal.max() * 1.05, 50)
    offset = fit.offset.value if fit.offset is not None else 0.0
    lo, hi = fit.mu_ci95
    top.plot(n_line, offset + fit.mu.value * n_line, "-",
             label=f"mu = {fit.mu.value:.4f} ± {fit.mu.stderr:.4f}"
                   + (f", offset {offset:.3f} N" if fit.offset is not None else ""))
    top.fill_between(n_line, offset + lo * n_line, offset + hi * n_line, alpha=0.2,
                     label="95 % CI of mu")
    top.set_ylabel("shear force F [N]")
    top.set_title(f"shear-box friction, model {fit.model}")
    top.legend(fontsize=8)
    top.grid(alpha=0.3)
    bottom.axhline(0, color="k", lw=0.8)
    bottom.plot(fit.normal[order], fit.residual[order], "o", ms=4)
    bottom.set_xlabel("normal force N [N]")
    bottom.set_ylabel("residual [N]")
    bottom.grid(alpha=0.3)
    return fig


def calibration_figure(result):
    """The fitted creep curve, the naive DEM curve and the calibrated one [mm]; the
    calibrated DEM curve minus the fit [µm] below."""
    fig = _figure(figsize=(8, 6.5))
    top, bottom = fig.subplots(2, 1, sharex=True, gridspec_kw={"height_ratios": [2.2, 1]})
    t = result.times
    top.plot(t, result.target * 1e3, "k-", lw=2.5, alpha=0.35,
             label=f"fitted {result.model} creep curve (target)")
    top.plot(t, result.initial_curve * 1e3, "--", lw=1.2,
             label=f"DEM, fitted values used naively (rmse_rel {result.rmse_rel_initial:.1%})")
    top.plot(t, result.final_curve * 1e3, "-", lw=1.2,
             label=f"DEM, calibrated (rmse_rel {result.rmse_rel:.1e})")
    top.set_ylabel("platen travel [mm]")
    top.set_title(f"DEM creep test calibrated in {result.iterations} iterations "
                  f"({result.dem_runs} DEM runs)")
    top.legend(fontsize=8, loc="lower right")
    top.grid(alpha=0.3)
    bottom.axhline(0, color="k", lw=0.8)
    bottom.plot(t, (result.final_curve - result.target) * 1e6, "-", lw=1)
    bottom.set_xlabel("time [s]")
    bottom.set_ylabel("DEM − fit [µm]")
    bottom.grid(alpha=0.3)
    fig.align_ylabels()
    return fig
