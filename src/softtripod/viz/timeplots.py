"""Time plots of a closed-loop run (matplotlib, headless: figures are built without pyplot).

Each function takes a :class:`~softtripod.simulation.record.RunResult`, returns the Figure and,
given ``path``, saves it as PNG. Positions and errors in mm, time in s, servo angles in degrees
(the one place besides the drivers where degrees appear: easier to read on a plot).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from .._io import atomic_path

__all__ = ["plot_position", "plot_error", "plot_inputs", "plot_uncertainty", "save_all"]

_AXES = ("x", "y", "z")


def _figure(rows: int, title: str) -> tuple[Figure, np.ndarray]:
    fig = Figure(figsize=(8.0, 2.2 * rows + 0.6), layout="constrained")
    axes = np.atleast_1d(fig.subplots(rows, 1, sharex=True))
    fig.suptitle(title)
    axes[-1].set_xlabel("t (s)")
    return fig, axes


def _finish(fig: Figure, path) -> Figure:
    if path is not None:
        # atomic: an interrupted run never leaves a truncated PNG in place of the previous one
        with atomic_path(path) as tmp:
            fig.savefig(tmp, dpi=110)
    return fig


def plot_position(result, path=None, title: str = "P against the reference") -> Figure:
    """True and measured P (mm) against P_r, one panel per axis.

    Parameters
    ----------
    result : RunResult
        The run.
    path : str or Path, optional
        Save the figure there (PNG).
    title : str
        Figure title.
    """
    fig, axes = _figure(3, title)
    for i, ax in enumerate(axes):
        ax.plot(result.t, result.P_meas[:, i], ".", ms=1.5, color="0.6", label="measured")
        ax.plot(result.t, result.P_true[:, i], lw=1.2, label="true")
        ax.plot(result.t, result.reference[:, 0, i], "--", lw=1.0, color="k", label="reference")
        ax.set_ylabel(f"{_AXES[i]} (mm)")
    axes[0].legend(loc="best", fontsize="small")
    return _finish(fig, path)


def plot_error(result, path=None, band_mm: float | None = 0.5,
               title: str = "Tracking error (true P - reference)") -> Figure:
    """Per-axis error and its norm (mm), with the settling band.

    Parameters
    ----------
    result : RunResult
        The run.
    path : str or Path, optional
        Save the figure there (PNG).
    band_mm : float, optional
        Draw +-band_mm lines (None: no band).
    title : str
        Figure title.
    """
    fig, axes = _figure(2, title)
    err = result.error
    for i in range(3):
        axes[0].plot(result.t, err[:, i], lw=1.0, label=f"e_{_AXES[i]}")
    axes[0].set_ylabel("error (mm)")
    axes[0].legend(loc="best", fontsize="small")
    axes[1].plot(result.t, np.linalg.norm(err, axis=1), lw=1.0, color="k")
    axes[1].set_ylabel("|error| (mm)")
    if band_mm is not None:
        for ax in axes:
            ax.axhline(band_mm, ls=":", color="r", lw=0.8)
        axes[0].axhline(-band_mm, ls=":", color="r", lw=0.8)
    return _finish(fig, path)


def plot_inputs(result, path=None, title: str = "Servo commands and applied angles") -> Figure:
    """Controller command and applied servo angle (degrees), one panel per servo, with the range.

    Parameters
    ----------
    result : RunResult
        The run.
    path : str or Path, optional
        Save the figure there (PNG).
    title : str
        Figure title.
    """
    fig, axes = _figure(3, title)
    deg = 180.0 / math.pi
    for i, ax in enumerate(axes):
        ax.step(result.t, result.u_cmd[:, i] * deg, where="post", lw=0.8, label="command")
        ax.plot(result.t, result.u_applied[:, i] * deg, lw=1.2, label="applied")
        for key in ("u_min", "u_max"):
            if key in result.meta:
                ax.axhline(result.meta[key] * deg, ls=":", color="r", lw=0.8)
        ax.set_ylabel(f"u{i + 1} (deg from rest)")
    axes[0].legend(loc="best", fontsize="small")
    return _finish(fig, path)


def plot_uncertainty(result, path=None, title: str = "Estimated uncertainty d-hat") -> Figure:
    """The controller's d-hat (mm/s^2) per axis; an empty panel says when it has none.

    Parameters
    ----------
    result : RunResult
        The run.
    path : str or Path, optional
        Save the figure there (PNG).
    title : str
        Figure title.
    """
    fig, axes = _figure(1, title)
    ax = axes[0]
    d_hat = result.diagnostics.get("d_hat")
    if d_hat is None or not np.any(np.isfinite(d_hat)):
        ax.text(0.5, 0.5, "this controller does not estimate d", ha="center", va="center",
                transform=ax.transAxes)
    else:
        for i in range(d_hat.shape[1]):
            ax.plot(result.t, d_hat[:, i], lw=0.9, label=f"d_hat_{_AXES[i] if i < 3 else i}")
        ax.legend(loc="best", fontsize="small")
    ax.set_ylabel("d-hat (mm/s^2)")
    return _finish(fig, path)


def save_all(result, out_dir, band_mm: float | None = 0.5) -> list[Path]:
    """Write position.png, error.png, inputs.png and d_hat.png into ``out_dir``; return their paths.

    Parameters
    ----------
    result : RunResult
        The run.
    out_dir : str or Path
        Existing directory.
    band_mm : float, optional
        Settling band drawn on the error plot, mm.
    """
    out_dir = Path(out_dir)
    paths = [out_dir / name for name in ("position.png", "error.png", "inputs.png", "d_hat.png")]
    plot_position(result, paths[0])
    plot_error(result, paths[1], band_mm=band_mm)
    plot_inputs(result, paths[2])
    plot_uncertainty(result, paths[3])
    return paths
