"""The paper's figures redrawn from simulated runs: position errors over time (Figs. 4-9).

Every paper figure of Section VII plots the three components of the position error P - P_r (mm)
against time (s), one panel per run, side by side where the paper compares two runs (Fig. 4: PID
left, controller (10) right; Fig. 8: temporary push left, permanent mass right; Fig. 9: without and
with compensation). :data:`PAPER_FIGURES` lists them as data; :func:`draw_paper_figures` draws
whichever of them the runs allow. Headless (Agg backend).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

from .._io import atomic_path

__all__ = ["FigureSpec", "PAPER_FIGURES", "plot_errors", "error_figure", "draw_paper_figures"]

_AXIS_COLOURS = ("tab:red", "tab:green", "tab:blue")


@dataclasses.dataclass(frozen=True)
class FigureSpec:
    """One figure: a file stem, a caption and its panels as (experiment, controller, panel title).

    Parameters
    ----------
    stem : str
        File name without extension (``fig4`` -> ``fig4.png``).
    caption : str
        The caption (states which paper figure it reproduces).
    panels : tuple of (str, str, str)
        (experiment, controller, panel title) for each panel, left to right.
    """

    stem: str
    caption: str
    panels: tuple[tuple[str, str, str], ...]


PAPER_FIGURES = (
    FigureSpec("fig4", "Fig. 4: stabilisation to a point on the y axis, the PID tuned like every "
               "variant (left) and controller (10) (right)", (("step_y", "pid", "PID"), ("step_y", "proposed", "controller (10)"))),
    FigureSpec("fig5", "Fig. 5: stabilisation to a point in zone 1 via controller (10)",
               (("zone1", "proposed", "zone 1"),)),
    FigureSpec("fig6", "Fig. 6: stabilisation to a point in zone 2 via controller (10)",
               (("zone2", "proposed", "zone 2"),)),
    FigureSpec("fig7", "Fig. 7: stabilisation to a point in zone 3 via controller (10)",
               (("zone3", "proposed", "zone 3"),)),
    FigureSpec("fig8", "Fig. 8: robustness to a temporary push (left) and a permanent added mass (right)",
               (("push", "proposed", "temporary push"), ("mass", "proposed", "permanent mass"))),
    FigureSpec("fig9", "Fig. 9: tracking without (left) and with (right) uncertainty compensation",
               (("tracking", "proposed_no_compensation", "without compensation"),
                ("tracking", "proposed", "with compensation"))),
    FigureSpec("estimators_step", "Estimator comparison on the step of Fig. 4: controller (10) with each "
               "differentiator, and the ADRC baseline",
               (("step_y", "proposed_high_gain", "high-gain"), ("step_y", "proposed_homd", "HOMD"),
                ("step_y", "proposed_hosm", "HOSM"), ("step_y", "adrc", "ADRC"))),
    FigureSpec("estimators_tracking", "Estimator comparison on the tracking of Fig. 9",
               (("tracking", "proposed_high_gain", "high-gain"), ("tracking", "proposed_homd", "HOMD"),
                ("tracking", "proposed_hosm", "HOSM"), ("tracking", "adrc", "ADRC"))),
)


def plot_errors(ax, t, error, title: str = "", band_mm: float | None = 0.5, events=()) -> None:
    """Draw the three error components on ``ax``.

    Parameters
    ----------
    ax : matplotlib Axes
        Where to draw.
    t : array_like, shape (N,)
        Time, s.
    error : array_like, shape (N, 3)
        P - P_r (x, y, z), mm.
    title : str
        Panel title.
    band_mm : float or None
        Draw the +/- band (mm) used for settling; None for none.
    events : sequence of (float, str)
        Vertical markers (time in s, label), e.g. a push's start and release.
    """
    t = np.asarray(t, dtype=float)
    error = np.asarray(error, dtype=float)
    for k, (axis, colour) in enumerate(zip("xyz", _AXIS_COLOURS)):
        ax.plot(t, error[:, k], color=colour, lw=1.2, label=f"$e_{axis}$")
    if band_mm:
        ax.axhspan(-band_mm, band_mm, color="0.85", zorder=0, label=f"$\\pm${band_mm:g} mm")
    for time, label in events:
        ax.axvline(time, color="0.4", ls="--", lw=0.8)
        ax.annotate(label, (time, 1.0), xycoords=("data", "axes fraction"), rotation=90, va="top",
                    ha="right", fontsize=7, color="0.3")
    ax.set_title(title, fontsize=10)
    ax.set_xlabel("time (s)")
    ax.grid(True, lw=0.3)


def error_figure(panels, caption: str, band_mm: float | None = 0.5):
    """A one-row figure of error panels sharing the y axis.

    Parameters
    ----------
    panels : sequence of (title, t, error, events)
        Per panel: title, time (s, (N,)), error (mm, (N, 3)) and event markers (see :func:`plot_errors`).
    caption : str
        Figure suptitle.
    band_mm : float or None
        Settling band drawn on each panel, mm.

    Returns
    -------
    matplotlib.figure.Figure
    """
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    n = len(panels)
    fig = Figure(figsize=(4.2 * n + 0.6, 3.4), layout="constrained")
    axes = fig.subplots(1, n, sharey=True, squeeze=False)[0]
    for ax, (title, t, error, events) in zip(axes, panels):
        plot_errors(ax, t, error, title, band_mm, events)
    axes[0].set_ylabel("position error $P - P_r$ (mm)")
    axes[-1].legend(loc="upper right", fontsize=7)
    fig.suptitle(caption, fontsize=10)
    return fig


def draw_paper_figures(runs: dict, out_dir, specs=PAPER_FIGURES, band_mm: float = 0.5,
                       events: dict | None = None) -> dict[str, Path]:
    """Draw every figure of ``specs`` whose panels are all present in ``runs``; save them as PNG.

    Parameters
    ----------
    runs : dict
        ``runs[experiment][controller] = (t, error)`` with t in s, (N,), and error P - P_r in mm, (N, 3).
    out_dir : str or Path
        Directory for the PNG files (created if needed).
    specs : sequence of FigureSpec
        The figures to draw (default: the paper's, then the estimator comparisons).
    band_mm : float
        Settling band drawn on each panel, mm.
    events : dict, optional
        ``events[experiment] = [(time_s, label), ...]`` vertical markers.

    Returns
    -------
    dict of str to Path
        Figure stem -> written file, for the figures that could be drawn.
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    events = events or {}
    written = {}
    for spec in specs:
        if not all(exp in runs and ctrl in runs[exp] for exp, ctrl, _ in spec.panels):
            continue
        panels = [(title, *runs[exp][ctrl], tuple(events.get(exp, ()))) for exp, ctrl, title in spec.panels]
        fig = error_figure(panels, spec.caption, band_mm)
        path = out_dir / f"{spec.stem}.png"
        with atomic_path(path) as tmp:
            fig.savefig(tmp, dpi=110)
        written[spec.stem] = path
    return written
