"""The study report (``DIR/report.md`` and ``DIR/report.html``) written from the results table.

Verdicts compare controller (10) with the PID on paired runs (same scenario, design point and
seed): the RMS tracking error of the PID minus that of (10) (> 0: (10) better), over the runs
both finished, and the difference of their success rates; each a mean with its 95 % percentile-
bootstrap interval (:mod:`.stats`), overall and at each level of every factor the study varies.
Nothing in the report is typed by hand.
"""

from __future__ import annotations

from pathlib import Path

from ...config import dumps_toml, load_toml
from ..report import fmt, write_report
from .factors import FACTORS
from .stats import bootstrap_mean, verdict

__all__ = ["MODEL_ERRORS", "varied", "paired", "verdict_rows", "report_blocks", "write_study_report"]

#: The factors shown as model errors in the box plots.
MODEL_ERRORS = ("model", "young_scale", "damping_scale", "added_mass_kg")


def varied(study, table) -> list[str]:
    """The factors with more than one value in ``table`` (in the order of :data:`FACTORS`).

    Parameters
    ----------
    study : Study
        The study (its ``[factors]``).
    table : pandas.DataFrame
        Its rows.
    """
    return [f for f in FACTORS if f in study.factors and table[f].nunique() > 1]


def paired(table, first: str, second: str):
    """One row per paired run of two controllers: factors, seed, and both controllers' metrics.

    Parameters
    ----------
    table : pandas.DataFrame
        The study's rows.
    first, second : str
        Controller names; their columns get the suffixes ``_a`` and ``_b``.
    """
    keys = ["scenario", "seed", *FACTORS]
    a = table[table["controller"] == first].set_index(keys)
    b = table[table["controller"] == second].set_index(keys)
    return a.merge(b, left_index=True, right_index=True, suffixes=("_a", "_b")).reset_index()


def _interval_text(iv) -> str:
    if iv is None:
        return "-"
    if iv.low is None:
        return f"{iv.mean:.3g} (n = {iv.n})"
    return f"{iv.mean:.3g} [{iv.low:.3g}, {iv.high:.3g}] (n = {iv.n})"


def verdict_rows(pairs, factors, names) -> list[list[str]]:
    """Rows of the verdict table: overall, then each level of each varied factor.

    Parameters
    ----------
    pairs : pandas.DataFrame
        :func:`paired` of (10) (``_a``) and the PID (``_b``).
    factors : sequence of str
        The varied factors.
    names : (str, str)
        The two controllers' names.
    """
    from ...viz.study_figures import binned

    def row(label, sub):
        both = sub["error_a"].isna() & sub["error_b"].isna()
        rms = (sub["rms_error_mm_b"] - sub["rms_error_mm_a"])[both]
        iv = bootstrap_mean(rms.to_numpy(dtype=float))
        succ = bootstrap_mean(sub["success_a"].astype(float) - sub["success_b"].astype(float))
        return [label, str(len(sub)), _interval_text(iv), verdict(iv, *names), _interval_text(succ),
                verdict(succ, *names)]

    rows = [row("all runs", pairs)]
    for factor in factors:
        labels, levels = binned(pairs[factor])
        for level in levels:
            rows.append(row(f"{factor} = {level}", pairs[labels == level]))
    return rows


def _summary_rows(table, controllers) -> list[list[str]]:
    rows = []
    for ctrl in controllers:
        sub = table[table["controller"] == ctrl]
        succ = bootstrap_mean(sub["success"].astype(float))
        rows.append([ctrl, str(len(sub)), str(int(sub["error"].notna().sum())), _interval_text(succ),
                     fmt(_median(sub["rms_error_mm"])), fmt(_median(sub["settling_time_s"])),
                     fmt(float(sub["wall_s"].mean()) if len(sub) else None)])
    return rows


def _median(column):
    column = column.dropna()
    return float(column.median()) if len(column) else None


def _tuned_blocks(study) -> list:
    if study.tuned is None:
        return []
    data = load_toml(study.path(study.tuned))
    return [("h", 2, "Tuned parameters"),
            ("p", f"From {study.tuned}, applied on top of the study's [controllers] tables:"),
            ("code", dumps_toml(data))]


def report_blocks(study, table, figures: dict) -> list:
    """The report's blocks (see :mod:`softtripod.experiments.report`).

    Parameters
    ----------
    study : Study
        The study as run.
    table : pandas.DataFrame
        Its rows.
    figures : dict
        "heatmaps" / "boxplots" -> PNG path (missing when not drawn).
    """
    controllers = [c for c in study.controller_names() if c in set(table["controller"])]
    factors = varied(study, table)
    failed = int(table["error"].notna().sum())
    blocks = [("h", 1, f"Robustness study: {study.name}"),
              ("p", study.description or ""),
              ("p", f"{len(table)} runs ({failed} failed): scenarios {', '.join(study.scenarios)}; "
                    f"controllers {', '.join(controllers)}; {study.sampling.method} design over "
                    f"{', '.join(factors) or 'no factor'}; seeds {study.sampling.seeds}. Metrics are "
                    "true P against the reference. Success: finished and settled within the run "
                    "(set-point references), or RMS error within the settling band (tracking)."),
              ("h", 2, "Per controller"),
              ("table", ["controller", "runs", "failed", "success rate [95 % CI]", "median RMS error, mm",
                         "median settling time, s", "mean wall time, s"],
               _summary_rows(table, controllers))]
    pair = study.compared()
    if pair is not None and set(pair) <= set(controllers):
        pairs = paired(table, *pair)
        blocks += [("h", 2, f"Verdicts: {pair[0]} (10) against {pair[1]} (PID)"),
                   ("p", f"Paired runs (same scenario, design point and seed). 'RMS gain' is the PID's "
                         f"RMS error minus that of (10), mm (> 0: (10) better), over the pairs both "
                         f"finished; 'success gain' is the difference of success rates (> 0: (10) "
                         f"better). Means with 95 % percentile-bootstrap intervals (2000 resamples "
                         f"of the pairs, seed 0)."),
                   ("table", ["where", "pairs", "RMS gain, mm [95 % CI]", "verdict (RMS)",
                              "success gain [95 % CI]", "verdict (success)"],
                    verdict_rows(pairs, factors, pair))]
    if "heatmaps" in figures:
        blocks.append(("img", figures["heatmaps"], "Success rate and median settling time per "
                       "controller against capture rate and marker noise"))
    if "boxplots" in figures:
        blocks.append(("img", figures["boxplots"], "RMS tracking error per controller over the "
                       "model errors"))
    blocks += _tuned_blocks(study)
    if failed:
        counts = table[table["error"].notna()].groupby(["controller", "error"]).size()
        rows = [[ctrl, str(n), err[:200]] for (ctrl, err), n in counts.sort_values(ascending=False)
                .head(15).items()]
        blocks += [("h", 2, "Failed runs"), ("table", ["controller", "runs", "error"], rows)]
    blocks += [("h", 2, "Settings"),
               ("table", ["factor", "unit", "what", "levels"],
                [[name, FACTORS[name].unit, FACTORS[name].description, str(study.factors[name])]
                 for name in FACTORS if name in study.factors]),
               ("p", "Controllers (each replaces the scenario's [controller] table):"),
               ("code", dumps_toml({"controllers": study.controllers}) if study.controllers
                else "the scenarios' own")]
    return blocks


def write_study_report(study, table, out_dir) -> tuple[Path, Path]:
    """Draw the figures and write ``report.md`` and ``report.html`` in ``out_dir``.

    Parameters
    ----------
    study : Study
        The study as run.
    table : pandas.DataFrame
        Its rows.
    out_dir : str or Path
        The study's directory (figures in ``figures/``).
    """
    from ...viz.study_figures import draw_boxplots, draw_heatmaps

    out_dir = Path(out_dir)
    controllers = [c for c in study.controller_names() if c in set(table["controller"])]
    figures = {}
    if len(table) and controllers:
        figures["heatmaps"] = draw_heatmaps(table, out_dir / "figures", controllers)
        errors = [f for f in MODEL_ERRORS if f in varied(study, table)]
        box = draw_boxplots(table, out_dir / "figures", controllers, errors)
        if box is not None:
            figures["boxplots"] = box
    return write_report(report_blocks(study, table, figures), out_dir,
                        f"softtripod: robustness study {study.name}")
