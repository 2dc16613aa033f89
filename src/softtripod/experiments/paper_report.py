"""The reproduction report (``report.md`` and ``report.html``) written from a :class:`Reproduction`.

It puts the paper's claims beside the measured numbers, one figure per paper figure (position
errors over time, the paper's layout), the identification record, the tuned parameters of every
controller, the estimator comparison, every run's metrics with 95 % intervals over the seeds, and
the settings. Nothing in it is typed by hand: every number comes from the runs of this
reproduction.
"""

from __future__ import annotations

import math

import numpy as np

from ..config import dumps_toml, load_toml
from ..errors import ConfigError
from ..viz.paper_figures import PAPER_FIGURES, draw_paper_figures
from .claims import evaluate_claims, settling_ratio
from .manifest import EXPERIMENTS, METRICS
from .report import fmt, metrics_table, write_report

__all__ = ["estimator_ranking", "headline", "report_blocks", "write_paper_report",
           "tuned_parameters_table", "intervals_table", "claims_table", "DECISION_RULE"]

#: The decision rule in words (report, README, docs/experiments.md "Protocol").
DECISION_RULE = ("Decision rule, fixed before the run (softtripod.experiments.protocol): over the "
                 "evaluation seeds, the median of each run's value (a settling or recovery time not "
                 "reached, with a 0.5 s dwell, within the record is censored: +inf) with its "
                 "distribution-free 95 % interval; a claim holds when the interval is within the "
                 "bound, fails when it lies entirely beyond it, and is undecided otherwise. "
                 "'within' counts the seeds within the bound, with its exact (Clopper-Pearson) "
                 "95 % interval. Only the step's about 0.4 s, the PID's about 1 s and their ratio "
                 "of about 2.5 are the paper's own numbers; every other bound is ours.")


def _num(value, infinite: str = "inf") -> str:
    """fmt, with an infinite value (a censored time, an unbounded interval) spelled out."""
    if isinstance(value, float) and math.isinf(value):
        return infinite if value > 0 else "-inf"
    return fmt(value)


def _interval_cell(interval: dict) -> str:
    if not interval:
        return "-"
    return f"{_num(interval['median'])} [{_num(interval['low'])}, {_num(interval['high'])}]"


def claims_table(results) -> tuple[list, list]:
    """Header and rows of the claims: the paper's number and our bound in separate columns.

    Parameters
    ----------
    results : sequence of ClaimResult
        From :func:`~softtripod.experiments.claims.evaluate_claims`.
    """
    rows = []
    for r in results:
        c = r.claim
        bound = ("" if c.source == "paper" else "ours: ") + ((">= " if c.at_least else "<= ") + fmt(c.bound))
        within = (f"{r.within}/{r.n} [{fmt(r.within_interval[0], 2)}, {fmt(r.within_interval[1], 2)}]"
                  if r.n else "-")
        rows.append([c.statement, c.paper_value or "none", bound, _interval_cell(r.interval),
                     within, r.verdict])
    return (["claim", "the paper's own number", "bound", "median [95 % CI]", "within bound [95 % CI]",
             "verdict"], rows)

_ESTIMATORS = ("proposed_high_gain", "proposed_homd", "proposed_hosm", "adrc")


def estimator_ranking(metrics: dict, experiment: str, metric: str = "rms_error_mm") -> list:
    """Estimator variants on one experiment, best (smallest ``metric``) first; missing values last.

    Parameters
    ----------
    metrics : dict
        ``metrics[experiment][controller][metric]``.
    experiment : str
        Which experiment.
    metric : str
        Which metric (smaller is better).

    Returns
    -------
    list of (str, float or None)
    """
    runs = metrics.get(experiment, {})
    rows = [(name, runs[name].get(metric)) for name in _ESTIMATORS if name in runs]
    return sorted(rows, key=lambda item: (item[1] is None, item[1] if item[1] is not None else 0.0))


def headline(metrics: dict) -> list[str]:
    """One sentence per measured headline number of the paper's Section VII.

    Parameters
    ----------
    metrics : dict
        ``metrics[experiment][controller][metric]``.
    """
    def get(exp, ctrl, key):
        return metrics.get(exp, {}).get(ctrl, {}).get(key)

    lines = []
    ts_p, ts_pid = get("step_y", "proposed", "settling_time_s"), get("step_y", "pid", "settling_time_s")
    if "step_y" in metrics:
        ratio = settling_ratio(metrics)
        lines.append(f"Step on y (10 mm, band 0.5 mm): controller (10) settles in {fmt(ts_p)} s, the tuned "
                     f"PID in {fmt(ts_pid)} s (ratio PID/(10): {fmt(ratio)}; the paper: about 1.0 s vs "
                     f"0.4 s, ratio 2.5). Means over the evaluation seeds; a dash: not settled in every seed.")
    zones = [get(f"zone{k}", "proposed", "settling_time_s") for k in (1, 2, 3)]
    if any(f"zone{k}" in metrics for k in (1, 2, 3)):
        lines.append("Zones 1-3: settling times " + ", ".join(fmt(z) for z in zones) + " s (claim: <= 1 s).")
    if "push" in metrics:
        lines.append(f"Temporary push: back within 0.5 mm {fmt(get('push', 'proposed', 'recovery_time_s'))} s "
                     f"after release, peak error {fmt(get('push', 'proposed', 'max_error_mm'))} mm (claim: <= 1 s).")
    if "mass" in metrics:
        lines.append(f"Permanent mass: steady-state error {fmt(get('mass', 'proposed', 'steady_state_error_mm'))} mm "
                     f"(claim: <= 0.5 mm).")
    if "tracking" in metrics:
        with_c = get("tracking", "proposed", "rms_error_mm")
        without = get("tracking", "proposed_no_compensation", "rms_error_mm")
        ratio = None if with_c is None or not without else with_c / without
        lines.append(f"Tracking: RMS error {fmt(with_c)} mm with compensation, {fmt(without)} mm without "
                     f"(ratio {fmt(ratio)}; claims: <= 1 mm and <= 1/3).")
    return lines


def _identification_blocks(rep) -> list:
    ident = rep.identification
    fit = ident.result
    sig = ident.excitation
    blocks = [("h", 2, "Identification of the nominal model (Section VII-B-1)"),
              ("p", f"Excitation '{sig.name}' ({sig.duration_s:g} s, angles between {sig.range_deg[0]:g} and "
                    f"{sig.range_deg[1]:g} degrees) played open loop through the servo model, the plant and the "
                    f"motion capture; P' and P'' by the {fit.method.upper()} differentiator; least squares for "
                    f"[A_v, A_p, B] with a constant offset, the last {fit.holdout_fraction:.0%} of the record "
                    f"held out. The identified model is the nominal model of every controller in the "
                    f"experiments below, as in the paper (controller model: "
                    f"{rep.manifest.identification.controller_model})."),
              ("table", ["quantity", "x", "y", "z"],
               [["R^2 of P'' (held out)", *(fmt(v) for v in fit.r2_test)],
                ["R^2 of P'' (fit)", *(fmt(v) for v in fit.r2_train)],
                ["residual d RMS (mm/s^2)", *(fmt(v) for v in fit.residual["rms_mm_s2"])],
                ["residual d mean (mm/s^2)", *(fmt(v) for v in fit.residual["mean_mm_s2"])],
                ["residual d max (mm/s^2)", *(fmt(v) for v in fit.residual["max_abs_mm_s2"])]]),
              ("p", f"cond(B) = {fmt(fit.condition_B)}; regressor condition number "
                    f"{fmt(fit.regressor_condition)}; {fit.n_train} samples fitted, {fit.n_test} held out.")]
    if ident.alternatives:
        rows = [[f"'{sig.name}' (used)", *(fmt(v) for v in fit.r2_test), fmt(fit.condition_B)]]
        rows += [[f"'{name}'", *(fmt(v) for v in alt.r2_test), fmt(alt.condition_B)]
                 for name, alt in ident.alternatives.items()]
        blocks += [("p", "The same identification with other excitations (their models are not used):"),
                   ("table", ["excitation", "R^2 of P'' held out, x", "y", "z", "cond(B)"], rows)]
    blocks.append(("h", 3, "Identified, FEM-condensed and printed models"))
    rows = []
    for label, s in ident.comparison.items():
        rows.append([label, fmt(s["max_pole_real_1_s"]), fmt(s["slowest_pole_abs_1_s"]),
                     fmt(s["fastest_pole_abs_1_s"]), fmt(s["condition_B"]),
                     ", ".join(fmt(v) for v in s.get("r2_record", [])),
                     fmt(s["relative_difference"]["B"]), fmt(s["static_gain_relative_difference"])])
    blocks.append(("table", ["model", "max Re(pole) (1/s)", "min |pole| (1/s)", "max |pole| (1/s)", "cond(B)",
                             "R^2 of P'' on the record, best offset (x, y, z)", "|dB|/|B_id|", "|dG|/|G_id|"], rows))
    blocks.append(("p", "G = -A_p^-1 B is the static gain (mm/rad). The FEM-condensed model is the Guyan "
                        "condensation of the FEM tripod at the excitation's centre "
                        f"({', '.join(fmt(float(np.rad2deg(a))) for a in ident.operating_point_rad)} degrees); "
                        "the paper's model is its printed matrices with B converted to per rad."))
    for label, s in ident.comparison.items():
        gain = s["static_gain_mm_per_rad"]
        if gain is not None:
            text = "\n".join("  ".join(f"{v:9.2f}" for v in row) for row in gain)
            blocks.append(("p", f"Static gain of the {label} model (mm/rad; rows x, y, z; columns motors 1-3):"))
            blocks.append(("code", text))
    return blocks


#: The paired comparisons of the report: (experiment, controller a, controller b, metrics).
PAIRED = (("step_y", "proposed", "pid", ("settling_time_s", "itae_mm_s2", "steady_state_error_mm")),
          ("step_y", "proposed", "proposed_no_compensation", ("itae_mm_s2", "steady_state_error_mm")),
          ("push", "proposed", "pid", ("max_error_mm", "recovery_time_s")),
          ("mass", "proposed", "pid", ("steady_state_error_mm",)),
          ("tracking", "proposed", "proposed_no_compensation", ("rms_error_mm",)))


def _paired_blocks(rep) -> list:
    from .protocol import paired_comparison

    runs = getattr(rep, "runs", None) or {}
    rows = []
    for exp, a, b, names in PAIRED:
        if a not in runs.get(exp, {}) or b not in runs.get(exp, {}):
            continue
        for metric in names:
            cmp = paired_comparison([m.get(metric) for m in runs[exp][a]],
                                    [m.get(metric) for m in runs[exp][b]])
            d = cmp["difference"]
            diff = "-" if not d["n"] else (_interval_cell(d) if d["coverage"] is not None
                                           else f"{_num(d['median'])} (no 95 % CI)")
            rows.append([exp, f"{a} vs {b}", metric, f"{cmp['a_better']} / {cmp['b_better']} / {cmp['ties']}",
                         fmt(cmp["sign_p"], 2), f"{diff} ({d['pairs']} pairs)"])
    if not rows:
        return []
    return [("h", 2, "Paired comparisons on the same noise draws"),
            ("p", "Each seed runs both controllers on the same noise draw. Counts: seeds where the first "
                  "is better (lower) / the second / ties (a censored time is worse than any reached one; "
                  "two censored tie); the exact two-sided sign test over the untied seeds; the median "
                  "difference second minus first over the seeds where both are finite, with its "
                  "distribution-free 95 % interval."),
            ("table", ["experiment", "pair", "metric", "first better / second better / ties",
                       "sign test p", "median difference [95 % CI]"], rows)]


def _reach_blocks(rep) -> list:
    reach = rep.reach
    if not reach:
        return []
    blocks = [("h", 2, "The references against the static workspace")]
    if "error" in reach:
        return blocks + [("p", f"Not computed: {reach['error']}")]
    rows = [[exp, str(r["targets"]), str(r["reachable"]), fmt(r["farthest_out_mm"]),
             fmt(r.get("rms_out_mm"))] for exp, r in reach.items()]
    blocks.append(("p", "Each experiment's set-point (or, for the tracking, its samples every 0.1 s after "
                        "the transient) checked against the FEM tripod's static equilibria within the "
                        "experiment's servo range (softtripod.fem.workspace, docs/fem.md \"Workspace\"): "
                        "a target out of reach cannot be held by any controller."))
    blocks.append(("table", ["experiment", "targets", "statically reachable", "farthest out (mm)",
                             "RMS distance out (mm): the floor under any RMS error"], rows))
    return blocks


def tuned_parameters_table(tuned: dict) -> tuple[list, list]:
    """(header, rows) of the tuned parameters: one row per variant.

    Parameters
    ----------
    tuned : dict
        A tuned-parameters file as read from TOML (``controllers`` and optional ``tuning``).
    """
    from .tuning import parameter_space

    result = tuned.get("tuning", {}).get("result", {})
    rows = []
    for name, table in tuned["controllers"].items():
        keys = [p.key for p in parameter_space(table, name=name)]
        values = {k: table.get(k) if "." not in k else table.get("differentiator", {}).get(k.split(".")[1])
                  for k in keys}
        method = table.get("differentiator", {}).get("method")
        cost = result.get(name, {})
        rows.append([name, table["kind"] + (f" ({method})" if method else ""),
                     ", ".join(f"{k} = {fmt(v)}" for k, v in values.items()),
                     fmt(cost.get("initial_mm_s2")), fmt(cost.get("best_mm_s2")),
                     fmt(cost.get("itae_mm_s2")),
                     fmt(cost.get("limited_fraction", cost.get("saturated_fraction"))),
                     fmt(cost.get("chatter_deg"))])
    header = ["variant", "kind", "tuned parameters (s, mm/s^3, mm/s^2, mm)", "cost at start (mm s^2)",
              "tuned cost (mm s^2)", "ITAE (mm s^2)", "at a range or rate limit", "chatter (deg RMS above cutoff)"]
    return header, rows


def _margin_blocks(rep) -> list:
    margins = getattr(rep, "margins", None)
    if not margins:
        return []
    blocks = [("h", 2, "Sampled-data margin check of every tuned controller")]
    if "error" in margins:
        return blocks + [("p", f"Not computed: {margins['error']}")]
    blocks.append(("p", "The tuning case rerun with one more frame of motion-capture latency and the "
                        "servo's lag doubled (softtripod.experiments.margins): a controller passes when "
                        "it neither diverges nor ends in a sustained limit cycle and ends at most three "
                        "bands farther from the target than the same run unperturbed."))
    rows = [[name, "yes" if m["passes"] else "no", fmt(m.get("nominal_final_error_mm")),
             fmt(m.get("final_error_mm")),
             "-" if m.get("limit_cycle") is None else ("yes" if m["limit_cycle"] else "no"),
             fmt(m.get("limited_fraction")), fmt(m.get("chatter_deg")), m.get("failure") or ""]
            for name, m in margins.items()]
    blocks.append(("table", ["variant", "passes", "final error unperturbed (mm)", "final error (mm)", "limit cycle",
                             "at a range or rate limit", "chatter (deg)", "failure"], rows))
    return blocks


def _rejection_blocks(rep) -> list:
    sweeps = getattr(rep, "rejection", None)
    if not sweeps:
        return []
    blocks = [("h", 2, "Disturbance rejection: a magnitude sweep"),
              ("p", "Each disturbance scaled by 0.5, 1 and 1.5 and run once open loop (servos held at rest) "
                    "and once per controller on the same noise draw (softtripod.experiments.rejection): "
                    "peak displacement of P after the onset and its mean over the last 0.25 s under the "
                    "disturbance (held), and their ratios closed / open loop (< 1: the loop rejects it).")]
    rows = []
    for exp, sweep in sweeps.items():
        if isinstance(sweep, dict) and "error" in sweep:
            rows.append([exp, "-", "-", f"failed: {sweep['error']}", "-", "-"])
            continue
        for row in sweep:
            for name, c in row["controllers"].items():
                rows.append([exp, fmt(row["scale"]), fmt(row["open_loop_peak_mm"]),
                             fmt(row.get("open_loop_held_mm")), name, fmt(c["peak_mm"]), fmt(c["ratio"]),
                             fmt(c.get("held_mm")), fmt(c.get("held_ratio"))])
    blocks.append(("table", ["experiment", "scale", "open-loop peak (mm)", "open-loop held (mm)",
                             "controller", "closed-loop peak (mm)", "peak ratio", "closed-loop held (mm)",
                             "held ratio"], rows))
    return blocks


def _tuning_blocks(rep) -> list:
    blocks = [("h", 2, "Tuning of every controller")]
    if rep.tuning_failure:
        return blocks + [("p", f"The tuning failed ({rep.tuning_failure}); every variant ran with its "
                               "starting table.")]
    path = rep.out_dir / "tuned.toml"
    if not path.exists():
        return []
    tuned = load_toml(path)
    meta = tuned.get("tuning", {})
    source = ("tuned in this run" if rep.tuning is not None else
              f"loaded from {rep.manifest.mode(rep.quick).tuned} (shipped, not re-tuned in this mode)")
    weights = meta.get("weights", {})
    blocks.append(("p", f"Every variant {source}: the same optimiser ({meta.get('sampler', '?')}, seed "
                        f"{meta.get('sampler_seed', '?')}), the same budget ({meta.get('budget', '?')} trials "
                        f"of {meta.get('runs_per_trial', '?')} runs, noise seeds {meta.get('seeds', '?')}), the "
                        f"same cost on the same case ({meta.get('case', '?')}): {meta.get('cost', '?')}; "
                        f"weights {fmt(weights.get('saturation'))} and {fmt(weights.get('chatter'))}. "
                        "Scored below on other "
                        f"seeds ({', '.join(map(str, rep.seeds))}) and on the other experiments."))
    header, rows = tuned_parameters_table(tuned)
    blocks.append(("table", header, rows))
    return blocks


def intervals_table(intervals: dict, metric_names, experiments=None) -> tuple[list, list]:
    """(header, rows): each metric as "median [95 % CI]" over the seeds, per run.

    A settling or recovery time that some seeds lack (not settled with the dwell) is censored
    and counted, e.g. "0.62 [0.55, inf] (2/10 censored)"; with fewer than 6 seeds no 95 % interval
    exists. Summaries without a median (older files) show "mean +- 95 % half-width".

    Parameters
    ----------
    intervals : dict
        ``intervals[experiment][controller][metric]`` from
        :func:`~softtripod.experiments.seed_stats.summarise_seeds`.
    metric_names : sequence of str
        Columns, in order.
    experiments : sequence of str, optional
        Rows' experiments, in order (default: the mapping's).
    """
    def cell(stat) -> str:
        med = (stat or {}).get("median")
        if med is not None:   # None in the JSON-safe summary: +inf (censored or unbounded)
            text = "inf" if med["median"] is None else fmt(med["median"])
            text += (f" [{fmt(med['low'])}, {'inf' if med['high'] is None else fmt(med['high'])}]"
                     if med["coverage"] is not None else " (no 95 % CI)")
            return text if not med["censored"] else f"{text} ({med['censored']}/{med['n']} censored)"
        if not stat or stat["mean"] is None:
            return "-"
        text = fmt(stat["mean"]) + ("" if stat["half_width"] is None else f" +- {fmt(stat['half_width'], 2)}")
        return text if stat["n"] == stat["of"] else f"{text} ({stat['n']}/{stat['of']})"

    rows = [[exp, ctrl, *(cell(stats_.get(m)) for m in metric_names)]
            for exp in experiments or list(intervals) for ctrl, stats_ in intervals.get(exp, {}).items()]
    return ["experiment", "controller", *metric_names], rows


def _estimator_blocks(metrics: dict) -> list:
    blocks = [("h", 2, "Which estimator works best at motion-capture rates and noise?")]
    any_rows = False
    for exp, metric in (("step_y", "settling_time_s"), ("tracking", "rms_error_mm"), ("push", "max_error_mm")):
        ranking = estimator_ranking(metrics, exp, metric)
        if len(ranking) < 2:
            continue
        any_rows = True
        runs = metrics[exp]
        header, rows = metrics_table({exp: {n: runs[n] for n, _ in ranking}}, METRICS)
        blocks.append(("p", f"{exp}: ranked by {metric} (smallest first): "
                            + ", ".join(f"{n} {fmt(v)}" for n, v in ranking) + "."))
        blocks.append(("table", header, rows))
    if not any_rows:
        blocks.append(("p", "Not run in this mode (the estimator variants need at least two runs on an "
                            "experiment)."))
    return blocks


def _description(manifest, experiment: str) -> str:
    try:
        return str(load_toml(manifest.path(manifest.experiments[experiment].scenario)).get("description", ""))
    except ConfigError:
        return ""


def report_blocks(rep, figures: dict) -> list:
    """The report's blocks (see :mod:`softtripod.experiments.report`).

    Parameters
    ----------
    rep : Reproduction
        What the reproduction produced.
    figures : dict of str to Path
        Figure stem -> PNG file, as drawn by :func:`~softtripod.viz.paper_figures.draw_paper_figures`.
    """
    metrics = rep.metrics
    first = rep.manifest.experiments
    plant = rep.manifest.mode(rep.quick).plant
    blocks = [("h", 1, "Reproduction of G. Zheng's soft tripod experiments (Section VII) in simulation"),
              ("p", f"Mode: {'quick (reduced)' if rep.quick else 'full'}; plant overrides {plant or 'none'}; "
                    f"wall time {rep.wall_s:.0f} s. Errors are true P (the FEM tripod's) minus the reference; "
                    "the controllers see P only through the motion-capture model (noise, latency) and act "
                    "through the servo model (whole degrees, rate limit, lag)."),
              ("h", 2, "Headline numbers")]
    blocks += [("p", line) for line in headline(metrics)]
    blocks.append(("h", 2, "The paper's claims against the simulated robot"))
    results = evaluate_claims(rep.runs or metrics)
    blocks.append(("p", f"{DECISION_RULE} {len(rep.seeds)} evaluation seeds."))
    header, rows = claims_table(results)
    blocks.append(("table", header, rows))
    failing = [r for r in results if r.verdict == "fails"]
    if failing:
        blocks.append(("p", "Where a claim does not hold, the number above is the honest measurement on the "
                            "simulated robot; docs/experiments.md discusses the reasons (servo resolution and "
                            "lag, the quasi-static FEM tripod, the noise-limited estimate of P'', the crude "
                            "identified model)."))
    blocks += _paired_blocks(rep)
    blocks += _reach_blocks(rep)
    blocks.append(("h", 2, "Figures (position errors over time, the paper's layout)"))
    for spec in PAPER_FIGURES:
        if spec.stem in figures:
            blocks.append(("img", figures[spec.stem], spec.caption))
    blocks += _identification_blocks(rep)
    blocks += _tuning_blocks(rep)
    blocks += _margin_blocks(rep)
    blocks += _rejection_blocks(rep)
    blocks += _estimator_blocks(metrics)
    blocks.append(("h", 2, "All runs"))
    blocks.append(("p", f"Median [distribution-free 95 % interval] over the evaluation seeds "
                        f"{', '.join(map(str, rep.seeds))}; every metric is true P against the reference. "
                        "Settling and recovery times need a 0.5 s dwell in the band; a run without one is "
                        "censored (+inf). limited_fraction: control frames at a range or the rate limit; "
                        "chatter_deg: the command's RMS above 5 Hz; limit_cycle: 1 when the last 0.5 s "
                        "hold a sustained limit cycle. Figures show the first seed."))
    header, rows = intervals_table(rep.intervals, METRICS, [e for e in EXPERIMENTS if e in rep.intervals])
    blocks.append(("table", header, rows))
    failures = [(o.experiment, o.controller, o.failure) for runs in rep.outcomes.values()
                for o in runs.values() if o.failure]
    if failures:
        blocks.append(("h", 3, "Failed runs"))
        blocks.append(("table", ["experiment", "controller", "error"], [list(f) for f in failures]))
    blocks.append(("h", 2, "Settings"))
    rows = [[exp, first[exp].figure, first[exp].scenario, _description(rep.manifest, exp),
             f"runs/{exp}/<controller>.csv"] for exp in EXPERIMENTS if exp in rep.outcomes]
    blocks.append(("table", ["experiment", "paper", "scenario file", "what", "logs"], rows))
    used = sorted({c for runs in rep.outcomes.values() for c in runs})
    blocks.append(("p", "Controller variants (each replaces the scenario's [controller] table):"))
    blocks.append(("code", dumps_toml({"controllers": {c: rep.manifest.controllers[c] for c in used}})))
    return blocks


def write_paper_report(rep) -> tuple:
    """Draw the figures and write ``report.md`` and ``report.html`` into ``rep.out_dir``.

    Parameters
    ----------
    rep : Reproduction
        What the reproduction produced.

    Returns
    -------
    (Path, Path)
        The Markdown and HTML files.
    """
    runs = {exp: {ctrl: (o.t, o.error) for ctrl, o in by_ctrl.items() if o.failure is None and o.t.size}
            for exp, by_ctrl in rep.outcomes.items()}
    events = {}
    for exp, by_ctrl in rep.outcomes.items():
        for o in by_ctrl.values():
            if o.events:
                events[exp] = o.events
                break
    figures = draw_paper_figures(runs, rep.out_dir / "figures", events=events)
    return write_report(report_blocks(rep, figures), rep.out_dir, "softtripod: reproduction of Zheng's experiments")

