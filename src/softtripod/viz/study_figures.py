"""Figures of a robustness study (headless, Agg backend), drawn from its results table.

- :func:`draw_heatmaps`: per controller, success rate and median settling time against capture
  rate (columns) and marker noise (rows);
- :func:`draw_boxplots`: RMS tracking error per controller over the levels of each model error.

A factor with more than :data:`MAX_LEVELS` distinct values (a Latin-hypercube range) is shown in
:data:`MAX_LEVELS` quantile bins labelled by their range.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .._io import atomic_path

__all__ = ["MAX_LEVELS", "binned", "draw_heatmaps", "draw_boxplots"]

#: Most levels a factor is shown with before it is binned.
MAX_LEVELS = 4


def binned(values, max_levels: int = MAX_LEVELS):
    """Labels of ``values`` for plotting: the values themselves, or quantile bins of a range.

    Parameters
    ----------
    values : pandas.Series
        One factor's column.
    max_levels : int
        Most distinct labels.

    Returns
    -------
    (pandas.Series, list)
        The label of each row and the labels in order.
    """
    import pandas as pd

    unique = sorted(values.dropna().unique())
    if len(unique) <= max_levels:
        labels = [f"{v:g}" if isinstance(v, (float, int, np.floating)) else str(v) for v in unique]
        mapping = dict(zip(unique, labels))
        return values.map(mapping), labels
    x = values.astype(float)
    codes = pd.qcut(x, max_levels, labels=False, duplicates="drop")
    groups = [x[codes == k] for k in sorted(codes.dropna().unique())]
    labels = [f"{g.min():.3g}-{g.max():.3g}" for g in groups]
    return codes.map(dict(zip(sorted(codes.dropna().unique()), labels))), labels


def _figure(n_rows: int, n_cols: int, width: float, height: float):
    import matplotlib
    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width * n_cols, height * n_rows), layout="constrained")
    axes = np.atleast_2d(fig.subplots(n_rows, n_cols, squeeze=False))
    return fig, axes


def _save(fig, path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=100, format="png")
    return path


def _cell_grid(sub, column: str, noise_levels, rate_levels) -> np.ndarray:
    """Mean success (or median of ``column``) per (noise, rate) cell; NaN where empty."""
    grid = np.full((len(noise_levels), len(rate_levels)), np.nan)
    for i, nl in enumerate(noise_levels):
        for j, rl in enumerate(rate_levels):
            cell = sub[(sub["_noise"] == nl) & (sub["_rate"] == rl)][column]
            if column == "success" and len(cell):
                grid[i, j] = cell.astype(float).mean()
            elif column != "success" and cell.notna().any():
                grid[i, j] = cell.dropna().median()
    return grid


def draw_heatmaps(table, out_dir, controllers) -> Path:
    """Success rate and median settling time per controller against capture rate and noise.

    Parameters
    ----------
    table : pandas.DataFrame
        The study's rows (columns ``capture_rate_hz``, ``noise_mm``, ``success``,
        ``settling_time_s``, ``controller``).
    out_dir : str or Path
        Where ``heatmaps.png`` goes.
    controllers : sequence of str
        One column of panels each, in order.

    Returns
    -------
    Path
        The PNG file.
    """
    rate, rate_levels = binned(table["capture_rate_hz"])
    noise, noise_levels = binned(table["noise_mm"])
    frame = table.assign(_rate=rate, _noise=noise)
    fig, axes = _figure(2, len(controllers), 3.4, 2.9)
    panels = (("success", "success rate", "RdYlGn", (0.0, 1.0)),
              ("settling_time_s", "median settling time, s", "viridis_r", None))
    for row, (column, title, cmap, limits) in enumerate(panels):
        grids = [_cell_grid(frame[frame["controller"] == ctrl], column, noise_levels, rate_levels)
                 for ctrl in controllers]
        finite = np.concatenate([g[np.isfinite(g)] for g in grids])
        if limits is None:   # one colour scale for every controller
            limits = (float(finite.min()), float(finite.max())) if finite.size else (0.0, 1.0)
        vmin, vmax = limits
        for col, (ctrl, grid) in enumerate(zip(controllers, grids)):
            ax = axes[row, col]
            image = ax.imshow(grid, cmap=cmap, vmin=vmin, vmax=vmax, origin="lower", aspect="auto")
            for i in range(grid.shape[0]):
                for j in range(grid.shape[1]):
                    text = "-" if not np.isfinite(grid[i, j]) else f"{grid[i, j]:.2g}"
                    ax.text(j, i, text, ha="center", va="center", fontsize=8)
            ax.set_xticks(range(len(rate_levels)), rate_levels, fontsize=7)
            ax.set_yticks(range(len(noise_levels)), noise_levels, fontsize=7)
            ax.set_xlabel("capture rate, Hz")
            ax.set_ylabel("marker noise, mm")
            ax.set_title(f"{ctrl}: {title}", fontsize=9)
            fig.colorbar(image, ax=ax, shrink=0.8)
    return _save(fig, Path(out_dir) / "heatmaps.png")


def draw_boxplots(table, out_dir, controllers, factors) -> Path | None:
    """RMS tracking error per controller over the levels of each model-error factor.

    Parameters
    ----------
    table : pandas.DataFrame
        The study's rows (``rms_error_mm``, ``controller`` and the ``factors`` columns).
    out_dir : str or Path
        Where ``boxplots.png`` goes.
    controllers : sequence of str
        Boxes side by side at each level, in order.
    factors : sequence of str
        One panel each (those the study varies); none gives no figure.

    Returns
    -------
    Path or None
        The PNG file.
    """
    if not factors:
        return None
    fig, axes = _figure(1, len(factors), 4.2, 3.2)
    width = 0.8 / max(len(controllers), 1)
    for ax, factor in zip(axes[0], factors):
        labels, levels = binned(table[factor])
        frame = table.assign(_level=labels)
        for k, ctrl in enumerate(controllers):
            sub = frame[frame["controller"] == ctrl]
            data = [sub[sub["_level"] == lv]["rms_error_mm"].dropna().to_numpy() for lv in levels]
            positions = np.arange(len(levels)) + (k - (len(controllers) - 1) / 2) * width
            keep = [i for i, d in enumerate(data) if d.size]
            if keep:
                parts = ax.boxplot([data[i] for i in keep], positions=positions[keep],
                                   widths=width * 0.9, patch_artist=True, showfliers=True)
                for box in parts["boxes"]:
                    box.set_facecolor(f"C{k}")
                    box.set_alpha(0.6)
            ax.plot([], [], color=f"C{k}", lw=6, alpha=0.6, label=ctrl)
        ax.set_xticks(range(len(levels)), levels, fontsize=7)
        ax.set_yscale("log")
        ax.set_xlabel(factor)
        ax.set_ylabel("RMS error, mm")
    axes[0, 0].legend(fontsize=7)
    return _save(fig, Path(out_dir) / "boxplots.png")
