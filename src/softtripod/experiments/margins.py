"""A sampled-data stability margin check of every tuned controller, on the plant itself.

A tuned controller is only as good as its margin: gains tuned to the edge of the loop's
stability pass a cost on one case and cycle on the robot, whose latency and servo lag are not
the model's. The check reruns the tuning case (the step of Fig. 4) with the loop's sampled-data
delays made worse, all at once:

- one more frame of motion-capture latency (1/120 s on top of 4.2 ms),
- the servo's lag doubled (20 -> 40 ms),

keeping the zero-order hold of the commands at the frame rate and everything else, beside the
same run unperturbed. A controller **passes** when the perturbed run finishes without diverging
and without a sustained limit cycle (:func:`~softtripod.simulation.metrics.limit_cycle`) and ends
no more than 3 bands farther from the target than the unperturbed run (a slow controller is not
failed for being slow, only for losing its stability). It is a margin by simulation, not a linear
one: it applies unchanged to the nonlinear laws (HOSM and HOMD differentiators, sliding mode) and
to the FEM plant, for which no linear loop model is exact.
"""

from __future__ import annotations

import copy
import dataclasses
import math

import numpy as np

__all__ = ["MarginSpec", "margin_item", "run_margin", "check_margins"]


@dataclasses.dataclass(frozen=True)
class MarginSpec:
    """How much worse the loop's delays are made.

    Parameters
    ----------
    extra_latency_frames : float
        Added motion-capture latency, in frames of the capture rate.
    lag_factor : float
        Multiplies the servo's time constant.
    end_bands : float
        The final error (mean of the last 0.5 s) may exceed the unperturbed run's by at most this
        many settling bands.
    """

    extra_latency_frames: float = 1.0
    lag_factor: float = 2.0
    end_bands: float = 3.0


def margin_item(scenario: dict, base_dir, table: dict, spec: MarginSpec = MarginSpec(),
                seed: int = 1) -> dict:
    """The perturbed run of one controller table, as a picklable item for :func:`run_margin`.

    Parameters
    ----------
    scenario : dict
        The tuning scenario's table.
    base_dir : str or Path or None
        Where its relative paths start.
    table : dict
        The controller's ``[controller]`` table.
    spec : MarginSpec
        The perturbation.
    seed : int
        Noise seed.
    """
    data = copy.deepcopy(scenario)
    data["controller"] = copy.deepcopy(table)
    data.pop("differentiator", None)
    sensor = data.setdefault("sensor", {})
    rate = float(sensor.get("rate_hz", 120.0))
    latency = float(sensor.get("latency_s", 0.0)) + spec.extra_latency_frames / rate
    sensor["latency_s"] = latency
    run = data.setdefault("run", {})
    dt = float(run.get("dt_s", 1.0 / (2 * rate)))
    # the loop's grid must hold the latency as whole steps: refine it if needed
    steps = latency / dt
    if abs(steps - round(steps)) > 1e-9:
        run["dt_s"] = latency / max(1, math.ceil(steps))
    run["seed"] = seed
    if "seed" in sensor:
        sensor["seed"] = seed
    servo = data.setdefault("servo", {})
    servo["time_constant_s"] = float(servo.get("time_constant_s", 0.02)) * spec.lag_factor
    return {"scenario": data, "base_dir": None if base_dir is None else str(base_dir),
            "end_bands": spec.end_bands}


def run_margin(item: dict) -> dict:
    """Run one perturbed case (top level, picklable: any worker).

    Parameters
    ----------
    item : dict
        From :func:`margin_item`: ``scenario``, ``base_dir``, ``end_bands``.

    Returns
    -------
    dict
        ``passes`` (bool), ``failure`` (the error of a failed run, or None), ``limit_cycle``,
        ``final_error_mm``, ``limited_fraction``, ``chatter_deg``.
    """
    from ..errors import SofttripodError
    from .scenario import Scenario, run_scenario
    from .tuning import command_metrics

    try:
        result = run_scenario(Scenario.from_dict(item["scenario"], base_dir=item["base_dir"]))
    except (SofttripodError, ValueError, ArithmeticError, np.linalg.LinAlgError) as exc:
        return {"passes": False, "failure": f"{type(exc).__name__}: {exc}", "limit_cycle": None,
                "final_error_mm": None, "limited_fraction": None, "chatter_deg": None}
    steps = result.meta.get("step_times") or (0.0,)
    terms = command_metrics(result, float(steps[-1]))
    e = np.linalg.norm(result.error, axis=1)
    final = float(np.mean(e[result.t >= result.t[-1] - 0.5]))
    band = float(result.meta.get("band_mm", 0.5))
    ok = bool(math.isfinite(final) and not terms["limit_cycle"])
    return {"passes": ok, "failure": None, "limit_cycle": bool(terms["limit_cycle"]),
            "final_error_mm": final, "limited_fraction": terms["limited_fraction"],
            "chatter_deg": terms["chatter_deg"], "band_mm": band}


def check_margins(scenario: dict, base_dir, tables: dict, spec: MarginSpec = MarginSpec(),
                  map_fn=map, seed: int = 1) -> dict:
    """:func:`run_margin` for every controller table (identical tables run once).

    Parameters
    ----------
    scenario : dict
        The tuning scenario's table (the step).
    base_dir : str or Path or None
        Where its relative paths start.
    tables : dict of str to dict
        Variant -> tuned ``[controller]`` table.
    spec : MarginSpec
        The perturbation.
    map_fn : callable(fn, items) -> list
        Evaluates the runs (builtin map, or an engine's).
    seed : int
        Noise seed of the runs.

    Returns
    -------
    dict
        Variant -> :func:`run_margin`'s result of the perturbed run, with ``passes`` judged
        against the unperturbed run and its ``nominal_final_error_mm``.
    """
    import json

    keys = {name: json.dumps(t, sort_keys=True, default=str) for name, t in tables.items()}
    unique = list(dict.fromkeys(keys.values()))
    first = {k: next(n for n in tables if keys[n] == k) for k in unique}
    nominal = MarginSpec(0.0, 1.0, spec.end_bands)
    items = [margin_item(scenario, base_dir, tables[first[k]], s, seed)
             for k in unique for s in (nominal, spec)]
    results = list(map_fn(run_margin, items))
    by_key = {}
    for i, k in enumerate(unique):
        base, hard = results[2 * i], results[2 * i + 1]
        out = dict(hard)
        out["nominal_final_error_mm"] = base["final_error_mm"]
        if out["passes"] and base["final_error_mm"] is not None:
            out["passes"] = bool(out["final_error_mm"]
                                 <= base["final_error_mm"] + spec.end_bands * out["band_mm"])
        by_key[k] = out
    return {name: dict(by_key[keys[name]]) for name in tables}
