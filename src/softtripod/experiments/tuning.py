"""One tuner for every controller: the same optimiser, budget, cost and tuning case for all.

Each controller variant (a ``[controller]`` table of :func:`softtripod.control.factory.build_controller`)
is tuned by Optuna's TPE sampler (seeded) over the parameters its kind exposes, in the
log-ranges of :data:`CONTROLLER_SPACES` and :data:`DIFFERENTIATOR_SPACES` (one table, here; it is
reproduced in docs/experiments.md). Every trial is ``len(seeds)`` closed-loop runs of the tuning
scenario (the step of Fig. 4) that differ only in the sensor-noise seed; its cost is the mean over
the seeds of

.. math:: J = \\mathrm{ITAE} + w_s\\, f_{lim} + w_c\\, c

with ITAE = :math:`\\int_{t_s}^{T} (t - t_s) \\lVert P - P_r \\rVert dt` (mm s^2, from the step time
:math:`t_s`), :math:`f_{lim}` the fraction of control frames with a command at a range limit *or
moving at the rate limit* (:func:`~softtripod.simulation.metrics.limited_fractions`) and :math:`c`
the command's RMS above :attr:`~softtripod.experiments.protocol.Protocol.chatter_cutoff_hz`
(degrees, largest axis; :func:`~softtripod.simulation.metrics.high_frequency_rms`): chatter that
does not saturate at the rate limit, unlike a total variation. The weights are
:class:`CostWeights`. A trial whose gains the factory rejects or whose run diverges costs
:attr:`CostWeights.failure_cost`; so does one that ends in a sustained limit cycle
(:func:`~softtripod.simulation.metrics.limit_cycle`, a loop a user would reject whatever its
ITAE), and one whose command's total variation exceeds
:attr:`CostWeights.abort_chatter_rad_s`, stopped there: on the FEM tripod a violently
chattering command multiplies the cost of a step up to twentyfold (Newton iterations), and such
a trial could never win (its chatter term alone is ten times a good trial's cost). The stop depends
on the simulated signals only, so it is as reproducible as the rest.

The first trial of every study is the controller's own table (the starting point); the best trial
is never worse than it. Trials are asked ``batch_size`` at a time per controller (constant-liar
TPE), the runs of all controllers of a round go through one ``map_fn(fn, items)`` call (the
semantics of ``list(map(fn, items))``), so that a process pool or a cluster's ``map`` evaluates
them in parallel; ``fn`` is :func:`evaluate_trial`, top level and picklable, and its items are small
dicts (the scenario table): workers rebuild the plant themselves. Same seeds and same batch size =>
same parameters, whatever evaluates the map.
"""

from __future__ import annotations

import copy
import dataclasses
import json
import math
import warnings
from typing import Callable

import numpy as np

from ..errors import (ConfigError, NonFiniteError, ParameterError, ResourceLimitError,
                      SofttripodError)
from ..simulation import metrics as _m
from ..simulation.metrics import error_norm

__all__ = ["itae", "Param", "CONTROLLER_SPACES", "DIFFERENTIATOR_SPACES", "CostWeights", "parameter_space",
           "command_metrics", "trial_cost", "evaluate_trial", "ControllerTuning", "Tuning",
           "tune_controllers", "best_so_far", "tune_repeated", "RepeatedTuning"]


def itae(t, err, start_s: float = 0.0) -> float:
    """Integral of (t - start_s) |err| over t >= start_s, trapezoid rule, mm s^2.

    Parameters
    ----------
    t : array_like, shape (N,)
        Sample times, s.
    err : array_like, shape (N,) or (N, 3)
        Error, mm (a vector error is reduced to its norm).
    start_s : float
        When the step is applied, s.
    """
    t = np.asarray(t, dtype=float)
    e = error_norm(err, "itae")
    keep = t >= start_s
    t, e = t[keep], e[keep]
    if t.size < 2:
        return 0.0
    w = (t - start_s) * e
    return float(np.sum(0.5 * (w[1:] + w[:-1]) * np.diff(t)))


@dataclasses.dataclass(frozen=True)
class Param:
    """One tuned parameter: a key of the controller table and its search range.

    Parameters
    ----------
    key : str
        Dotted key in the table (``"settling_time_s"``, ``"differentiator.L"``).
    low, high : float
        Range, in the key's own unit (0 < low < high when ``log``).
    log : bool
        Sample uniformly in log(value).
    """

    key: str
    low: float
    high: float
    log: bool = True

    def __post_init__(self):
        if not (math.isfinite(self.low) and math.isfinite(self.high) and self.low < self.high):
            raise ConfigError(f"The range of tuned parameter '{self.key}' must be finite with "
                              f"low < high; got [{self.low!r}, {self.high!r}]")
        if self.log and self.low <= 0:
            raise ConfigError(f"The log-range of tuned parameter '{self.key}' must be > 0; "
                              f"got [{self.low!r}, {self.high!r}]")


#: Controller kind -> its tuned parameters. Rule parameters, not raw gains: each rule maps its
#: parameters onto stable gains only (a settling time and a damping ratio place the poles), so no
#: trial is spent on gains the factory rejects. Every family starts from the same kind of rule (a
#: settling time of its dominant closed-loop poles, damping 1 where it has one), and every filter
#: on a derivative (d_hat's low-pass, the differentiators' epsilon, the PID's tau_f through its
#: table's ``min_filter_s``) is at least two frames at 120 Hz (1/60 s).
CONTROLLER_SPACES: dict[str, tuple[Param, ...]] = {
    "proposed": (Param("settling_time_s", 0.15, 1.5),        # s, gains of (10) by pole placement
                 Param("damping", 0.6, 1.5),                 # -
                 Param("d_filter_s", 1.0 / 60.0, 0.1)),      # s, low-pass on d_hat (>= 2 frames)
    "proposed_no_compensation": (Param("settling_time_s", 0.15, 1.5),
                                 Param("damping", 0.6, 1.5)),
    "pid": (Param("settling_time_s", 0.15, 1.5),             # s, dominant pair
            Param("damping", 0.6, 1.5),                      # -
            Param("alpha", 0.2, 3.0),                        # integral pole / w
            Param("filter_ratio", 3.0, 30.0)),               # N in tau_f = Td / N
    "adrc": (Param("settling_time_s", 0.15, 1.5),            # s
             Param("observer_ratio", 2.0, 20.0)),            # observer / controller bandwidth
    "smc": (Param("settling_time_s", 0.15, 1.5),             # s, surface slope
            Param("disturbance_bound", 50.0, 50000.0),       # mm/s^2, switching gain (covers the
                                                             # |d0| of 2.4e4 a linear model would leave)
            Param("error_tolerance_mm", 0.05, 2.0)),         # mm, boundary layer
}
#: Differentiator method -> its tuned parameters (keys inside the table's ``differentiator``).
DIFFERENTIATOR_SPACES: dict[str, tuple[Param, ...]] = {
    "hosm": (Param("differentiator.L", 300.0, 10000.0),      # mm/s^3, bound on |P'''|
             ),
    "high-gain": (Param("differentiator.epsilon", 1.0 / 60.0, 0.1),   # s, from two frames at 120 Hz
                  ),
    "homd": (Param("differentiator.epsilon", 1.0 / 60.0, 0.1),        # s, from two frames
             Param("differentiator.alpha", 0.7, 0.98, log=False)),   # homogeneity in (2/3, 1)
}
#: Explicit values that override a kind's tuned rule parameters (a table with them cannot be tuned).
_OVERRIDES = {"proposed": ("Kp", "Kd"), "proposed_no_compensation": ("Kp", "Kd"),
              "pid": ("Kp", "Ki", "Kd", "tau_f"), "adrc": ("Kp", "Kd", "observer_bandwidth_rad_s"),
              "smc": ("lam", "K", "phi")}


@dataclasses.dataclass(frozen=True)
class CostWeights:
    """Weights of the tuning cost (module notes).

    Parameters
    ----------
    saturation : float
        mm s^2 per unit fraction of control frames at a range or at the rate limit (10: 10 %
        limited costs 1 mm s^2, about the ITAE of a good 10 mm step).
    chatter : float
        mm s^2 per degree of command RMS above the protocol's cutoff (1: (10) on the FEM step
        scores about 0.6 degree, the PID cycling at the rate limit 3.5 degrees).
    reject_limit_cycle : bool
        Give a trial that ends in a sustained limit cycle the failure cost.
    failure_cost : float
        Cost of a trial whose gains are rejected or whose run diverges, mm s^2.
    abort_chatter_rad_s : float
        A run is stopped as failed once its command's total variation per second (mean of the
        axes, from its first 0.5 s on) exceeds this, rad/s (0: never stop). 20 rad/s: 25 times
        that of a clean 10 mm step on the FEM tripod (0.8 rad/s), and twice the dither of the
        PID's and the high-gain variant's starting points (8-9 rad/s, which the servo's whole
        degrees absorb): a safety net against runs that make the FEM crawl, not a filter.
    """

    saturation: float = 10.0
    chatter: float = 1.0
    failure_cost: float = 1000.0
    abort_chatter_rad_s: float = 20.0
    reject_limit_cycle: bool = True

    def __post_init__(self):
        if not isinstance(self.reject_limit_cycle, bool):
            raise ConfigError(f"The cost setting 'reject_limit_cycle' must be a bool; got "
                              f"{self.reject_limit_cycle!r}")
        for name in ("saturation", "chatter", "failure_cost", "abort_chatter_rad_s"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not (
                    math.isfinite(value) and value >= 0):
                raise ConfigError(f"The cost weight '{name}' must be a number >= 0; got {value!r}")


def _get(table: dict, key: str):
    node = table
    for part in key.split("."):
        if not isinstance(node, dict) or part not in node:
            return None
        node = node[part]
    return node


def _set(table: dict, key: str, value) -> None:
    *parents, last = key.split(".")
    node = table
    for part in parents:
        node = node.setdefault(part, {})
    node[last] = value


def parameter_space(table: dict, spaces: dict | None = None, name: str = "controller") -> tuple:
    """The tuned parameters of one controller table.

    Parameters
    ----------
    table : dict
        A ``[controller]`` table (``kind``, optional ``differentiator``).
    spaces : dict, optional
        Replaces entries of :data:`CONTROLLER_SPACES` / :data:`DIFFERENTIATOR_SPACES`: kind or
        differentiator method -> sequence of :class:`Param`.
    name : str
        The variant's name, for error messages.

    Returns
    -------
    tuple of Param

    Raises
    ------
    ConfigError
        Unknown kind or method, a table that sets gains overriding the tuned rule, a space that is
        not a sequence of Param, or names a key the kind (or its differentiator) does not take.
    """
    spaces = spaces or {}
    if not isinstance(table, dict):
        raise ConfigError(f"controller {name!r}: the table must be a dict; got {table!r}")
    kind = table.get("kind")
    if kind not in CONTROLLER_SPACES:
        raise ConfigError(f"controller {name!r}: cannot tune kind {kind!r} (tunable kinds: "
                          f"{', '.join(CONTROLLER_SPACES)})")
    explicit = [k for k in _OVERRIDES[kind] if k in table]
    if explicit:
        raise ConfigError(f"controller {name!r}: '{explicit[0]}' is given explicitly and would "
                          f"override the tuned rule parameters; remove it to tune")
    params = list(spaces.get(kind, CONTROLLER_SPACES[kind]))
    diff = table.get("differentiator")
    if diff is not None:
        method = diff.get("method") if isinstance(diff, dict) else None
        if method not in DIFFERENTIATOR_SPACES:
            raise ConfigError(f"controller {name!r}: cannot tune differentiator method {method!r} "
                              f"(tunable: {', '.join(DIFFERENTIATOR_SPACES)})")
        params += list(spaces.get(method, DIFFERENTIATOR_SPACES[method]))
    if not params or not all(isinstance(p, Param) for p in params):
        raise ConfigError(f"controller {name!r}: its parameter space must be a non-empty sequence "
                          f"of Param; got {params!r}")
    keys = [p.key for p in params]
    if len(set(keys)) != len(keys):
        raise ConfigError(f"controller {name!r}: a parameter is tuned twice in {keys}")
    from ..control.factory import CONTROLLER_KINDS
    from ..estimation.config import METHODS

    fields = {f.name for f in dataclasses.fields(CONTROLLER_KINDS[kind])} - {"differentiator"}
    fields |= {f"differentiator.{k}" for k in METHODS.get((diff or {}).get("method"), ())}
    unknown = [k for k in keys if k not in fields]
    if unknown:
        raise ConfigError(f"controller {name!r}: '{unknown[0]}' is not a parameter of kind {kind!r}"
                          f"{' with this differentiator' if unknown[0].startswith('differentiator.') else ''}")
    return tuple(params)


def _initial_point(table: dict, params, name: str) -> dict:
    """The table's own values of the tuned parameters (the factory's defaults where absent).

    A value outside its range moves to the nearest bound (e.g. the default d_filter_s = 0, no
    filter, starts at the log-range's 2 ms).
    """
    from ..control.factory import CONTROLLER_KINDS

    defaults = {f.name: f.default for f in dataclasses.fields(CONTROLLER_KINDS[table["kind"]])}
    point = {}
    for p in params:
        value = _get(table, p.key)
        if value is None and "." not in p.key:
            value = defaults.get(p.key)
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"controller {name!r}: '{p.key}' must be a number to start the "
                              f"tuning from; got {value!r}")
        point[p.key] = float(min(max(value, p.low), p.high))
    return point


def _with_params(table: dict, point: dict) -> dict:
    out = copy.deepcopy(table)
    for key, value in point.items():
        _set(out, key, float(value))
    return out


def command_metrics(result, start_s: float = 0.0, protocol=None) -> dict:
    """What a user sees in a run's command: limits, chatter, a limit cycle (per control frame).

    Parameters
    ----------
    result : RunResult
        A run (``meta`` with ``u_min``, ``u_max`` and, when known, ``rate_max``).
    start_s : float
        Chatter is measured from here (the step), s.
    protocol : Protocol, optional
        The thresholds (default :data:`~softtripod.experiments.protocol.PROTOCOL`).

    Returns
    -------
    dict
        ``saturated_fraction`` (frames at a range limit), ``limited_fraction`` (at a range or the
        rate limit), ``chatter_deg`` (RMS above the cutoff, degrees, largest axis),
        ``limit_cycle`` (1.0 or 0.0) and ``chatter_rad_s`` (total variation per second, rad/s,
        mean of the axes; the tuning's abort criterion).
    """
    from .protocol import PROTOCOL

    p = PROTOCOL if protocol is None else protocol
    meta = result.meta
    tf, uf = _m.frame_commands(result.t_capture, result.u_cmd)
    rate = meta.get("rate_max")
    lim = _m.limited_fractions(tf, uf, meta["u_min"], meta["u_max"], rate)
    span = float(tf[-1] - tf[0]) if tf.size > 1 else 0.0
    tv = float(np.abs(np.diff(uf, axis=0)).sum(axis=0).mean() / span) if span > 0 else 0.0
    hf = _m.high_frequency_rms(tf, uf, p.chatter_cutoff_hz, start_s=start_s)
    cycle = rate is not None and _m.limit_cycle(
        tf, uf, rate, p.chatter_cutoff_hz, p.limit_cycle_window_s, p.limit_cycle_rate_share,
        p.limit_cycle_rms_rad)
    return {"saturated_fraction": _m.to_json_value(lim["range"]),
            "limited_fraction": _m.to_json_value(lim["any"]), "chatter_deg": math.degrees(hf),
            "limit_cycle": 1.0 if cycle else 0.0, "chatter_rad_s": tv}


def trial_cost(result, weights: CostWeights) -> dict:
    """Cost of one tuning run and its terms (module notes).

    Parameters
    ----------
    result : RunResult
        A run of the tuning scenario (a step reference: ``meta["step_times"]``).
    weights : CostWeights
        The weights.

    Returns
    -------
    dict
        ``itae_mm_s2``, :func:`command_metrics`'s terms and ``cost`` (mm s^2; the failure cost
        for a sustained limit cycle when ``weights.reject_limit_cycle``).
    """
    steps = result.meta.get("step_times") or (0.0,)
    value = itae(result.t, result.error, float(steps[-1]))
    terms = command_metrics(result, float(steps[-1]))
    limited = terms["limited_fraction"] or 0.0
    cost = value + weights.saturation * limited + weights.chatter * terms["chatter_deg"]
    if terms["limit_cycle"] and weights.reject_limit_cycle:
        cost = max(cost, weights.failure_cost)
    return {"itae_mm_s2": float(value), **terms, "cost": float(cost)}


def _chatter_guard(controller, bound_rad_s: float):
    """``controller`` wrapped so that it raises once its command chatters beyond a bound (CostWeights)."""
    from ..control.base import Controller

    class ChatterGuard(Controller):
        def __init__(self):
            self._t0 = self._last = None
            self._tv = 0.0

        def reset(self, y0, t0: float = 0.0, u0=None) -> None:
            self._t0 = self._last = None
            self._tv = 0.0
            controller.reset(y0, t0, u0)

        def step(self, y, t: float, ref, u_applied) -> np.ndarray:
            u = np.asarray(controller.step(y, t, ref, u_applied), dtype=float)
            if self._last is None:
                self._t0 = float(t)
            else:
                self._tv += float(np.abs(u - self._last).mean())
            self._last = u.copy()
            elapsed = float(t) - self._t0
            if elapsed >= 0.5 and self._tv / elapsed > bound_rad_s:
                raise ResourceLimitError(f"command chatter {self._tv / elapsed:.3g} rad/s above the "
                                         f"tuning's bound of {bound_rad_s:g} rad/s at t = {float(t):.3f} s")
            return u

        def diagnostics(self) -> dict:
            return controller.diagnostics()

        def has_kernel(self) -> bool:
            return False    # the guard is Python: the runner must call step(), not the kernel

        def __getattr__(self, name):
            return getattr(controller, name)

    return ChatterGuard()


def _guarded_scenario(bound_rad_s: float):
    from .scenario import Scenario

    class GuardedScenario(Scenario):
        def build_controller(self, model=None):
            controller = super().build_controller(model)
            return controller if bound_rad_s <= 0 else _chatter_guard(controller, bound_rad_s)

    return GuardedScenario


def evaluate_trial(item: dict) -> dict:
    """One closed-loop run of a trial (the ``fn`` given to ``map_fn``; runs in any worker).

    Parameters
    ----------
    item : dict
        ``scenario`` (the complete scenario table, controller and seed set), ``base_dir`` (str,
        where its relative paths start) and ``weights`` (the fields of :class:`CostWeights`).

    Returns
    -------
    dict
        :func:`trial_cost`'s terms, plus ``failure`` (None, or the error of rejected gains, a
        diverged or a chatter-stopped run: then ``cost`` is the failure cost and the terms are None).
    """
    from .scenario import run_scenario

    weights = CostWeights(**item["weights"])
    scenario_class = _guarded_scenario(weights.abort_chatter_rad_s)
    try:
        result = run_scenario(scenario_class.from_dict(item["scenario"], base_dir=item["base_dir"]))
        out = trial_cost(result, weights)
        if not math.isfinite(out["cost"]):
            raise NonFiniteError(f"non-finite cost {out}")
    except (SofttripodError, ValueError, ArithmeticError, np.linalg.LinAlgError) as exc:
        # The base scenario was checked before the tuning: what fails now is these parameters.
        return {**{k: None for k in _TERMS}, "cost": weights.failure_cost,
                "failure": f"{type(exc).__name__}: {exc}"}
    if out["limit_cycle"] and weights.reject_limit_cycle:
        return {**out, "failure": "sustained limit cycle in the last "
                                  f"{_protocol().limit_cycle_window_s:g} s (rejected)"}
    return {**out, "failure": None}


#: The cost terms of a trial (tuning.json, tuned.toml's [tuning.result]).
_TERMS = ("itae_mm_s2", "saturated_fraction", "limited_fraction", "chatter_deg", "limit_cycle",
          "chatter_rad_s")


def _protocol():
    from .protocol import PROTOCOL
    return PROTOCOL


@dataclasses.dataclass
class ControllerTuning:
    """The tuning of one controller variant.

    Parameters
    ----------
    name : str
        The variant.
    table : dict
        The tuned ``[controller]`` table (the starting table with the best parameters).
    params : dict
        Dotted key -> best value.
    cost, initial_cost : float
        Mean cost over the tuning seeds of the best trial and of the starting point, mm s^2.
    terms : dict
        The best trial's mean ``itae_mm_s2``, ``saturated_fraction``, ``chatter_rad_s``.
    space : tuple of Param
        What was tuned.
    history : list of dict
        Every trial: ``params``, ``cost``, ``failures`` (number of its runs that failed).
    """

    name: str
    table: dict
    params: dict
    cost: float
    initial_cost: float
    terms: dict
    space: tuple
    history: list

    @property
    def best_so_far(self) -> list:
        """The best cost after each trial (mm s^2): the tuning's convergence curve."""
        return best_so_far([h["cost"] for h in self.history])


def best_so_far(costs) -> list:
    """Running minimum of a sequence of trial costs (mm s^2): where it flattens, more trials of
    the same sampler stopped paying.

    Parameters
    ----------
    costs : sequence of float
        Trial costs in the order they were run.
    """
    out, best = [], math.inf
    for c in costs:
        best = min(best, float(c))
        out.append(best)
    return out


@dataclasses.dataclass
class Tuning:
    """The outcome of :func:`tune_controllers`.

    Parameters
    ----------
    controllers : dict of str to ControllerTuning
        Per variant, in the order given.
    budget : int
        Trials per controller.
    seeds : list of int
        Noise seeds of every trial's runs.
    sampler_seed, batch_size : int
        The sampler's seed and the trials asked per round.
    weights : CostWeights
        The cost.
    case : str
        The tuning scenario's name.
    """

    controllers: dict
    budget: int
    seeds: list
    sampler_seed: int
    batch_size: int
    weights: CostWeights
    case: str

    def tables(self) -> dict:
        """Variant -> tuned ``[controller]`` table."""
        return {name: copy.deepcopy(t.table) for name, t in self.controllers.items()}

    def to_toml_dict(self) -> dict:
        """``[tuning]`` metadata and ``[controllers.<name>]`` tables (see :mod:`softtripod.tuned`)."""
        import optuna

        cost = {name: {"best_mm_s2": t.cost, "initial_mm_s2": t.initial_cost,
                       **{k: v for k, v in t.terms.items() if v is not None}}
                for name, t in self.controllers.items()}
        meta = {"case": self.case, "budget": self.budget, "runs_per_trial": len(self.seeds),
                "seeds": list(self.seeds), "sampler": "optuna.samplers.TPESampler",
                "optuna_version": optuna.__version__, "sampler_seed": self.sampler_seed,
                "batch_size": self.batch_size,
                "cost": "ITAE (mm s^2) + saturation * fraction of frames at a range or rate limit "
                        "+ chatter * command RMS above the cutoff (deg); a sustained limit cycle "
                        "costs the failure cost",
                "weights": dataclasses.asdict(self.weights), "result": cost}
        return {"tuning": meta, "controllers": self.tables()}


def _sampler(seed: int, budget: int):
    import optuna

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
        return optuna.samplers.TPESampler(seed=seed, n_startup_trials=max(2, budget // 4),
                                          multivariate=True, constant_liar=True)


def _check_int(value, name: str, low: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < low:
        raise ConfigError(f"The '{name}' parameter of tune_controllers must be an integer >= {low}; "
                          f"got {value!r}")
    return value


def tune_controllers(scenario: dict, base_dir, controllers: dict, budget: int, seeds,
                     sampler_seed: int = 0, batch_size: int = 2, weights: CostWeights | None = None,
                     map_fn: Callable = map, spaces: dict | None = None,
                     progress: Callable[[int, int], None] | None = None) -> Tuning:
    """Tune every controller variant on the same case with the same optimiser, budget and cost.

    Parameters
    ----------
    scenario : dict or sequence of dict
        The tuning case's scenario table (a step reference, or a constant one with a
        disturbance), or several cases (e.g. the step and the push): every trial runs each case on
        every seed and its cost is the mean over all those runs. Each case's [controller] is
        replaced by each trial's, its ``run.seed`` (and ``sensor.seed`` if set) by each tuning
        seed.
    base_dir : str or Path, or a sequence of them (one per case)
        Where the scenario's relative paths start.
    controllers : dict of str to dict
        Variant name -> its ``[controller]`` table (the starting point; limits, differentiator
        method and other untuned settings are kept).
    budget : int
        Trials per controller (>= 2); every trial is ``len(seeds)`` runs.
    seeds : sequence of int
        Noise seeds of the tuning runs (>= 2 distinct, >= 0).
    sampler_seed : int
        Seed of every controller's TPE sampler.
    batch_size : int
        Trials asked per controller and round (the map's width).
    weights : CostWeights, optional
        The cost (default :class:`CostWeights`).
    map_fn : callable(fn, items) -> list
        Evaluates ``fn`` on every item, results in order (default: builtin map, in this process).
    spaces : dict, optional
        Overrides of the parameter spaces (:func:`parameter_space`).
    progress : callable(done, total), optional
        Called after each round with the runs done and the total, for a progress bar.

    Returns
    -------
    Tuning

    Raises
    ------
    ConfigError
        An unknown kind or method, a bad space, a base scenario that does not load, a scenario
        without a step reference, or bad seeds / budget.
    ParameterError
        ``map_fn`` returned a different number of results than items.
    """
    import optuna

    from .scenario import Scenario

    weights = CostWeights() if weights is None else weights
    budget = _check_int(budget, "budget", 2)
    batch_size = _check_int(batch_size, "batch_size", 1)
    sampler_seed = _check_int(sampler_seed, "sampler_seed", 0)
    seeds = [_check_int(s, "seeds", 0) for s in seeds]
    if len(set(seeds)) < 2:
        raise ConfigError(f"The 'seeds' parameter of tune_controllers must hold >= 2 distinct "
                          f"seeds (the cost is averaged over them); got {seeds!r}")
    if not isinstance(controllers, dict) or not controllers:
        raise ConfigError("The 'controllers' parameter of tune_controllers must map names to tables")
    cases = list(scenario) if isinstance(scenario, (list, tuple)) else [scenario]
    dirs = list(base_dir) if isinstance(base_dir, (list, tuple)) else [base_dir] * len(cases)
    if not cases or len(dirs) != len(cases):
        raise ConfigError("tune_controllers needs at least one tuning case and one base_dir per case")
    for case in cases:
        kind = (case.get("reference") or {}).get("kind")
        if kind != "step" and not (kind in ("constant", "hold") and case.get("disturbance")):
            raise ConfigError(f"The tuning case {case.get('name', '?')!r} must have a step reference "
                              "(the ITAE counts from the step) or a constant one with a disturbance")
    dirs = [None if d is None else str(d) for d in dirs]
    runs = [(c, d, seed) for c, d in zip(cases, dirs) for seed in seeds]

    def item(table: dict, seed: int, case: dict | None = None, case_dir=None) -> dict:
        data = copy.deepcopy(cases[0] if case is None else case)
        data["controller"] = copy.deepcopy(table)
        data.pop("differentiator", None)
        data.setdefault("run", {})["seed"] = seed
        if "seed" in data.get("sensor", {}):
            data["sensor"]["seed"] = seed
        return {"scenario": data, "base_dir": dirs[0] if case is None else case_dir,
                "weights": dataclasses.asdict(weights)}

    # Identical variants (proposed and proposed_hosm) share one study: same sampler, same result.
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    studies: dict = {}
    owners: dict = {}
    for name, table in controllers.items():
        space = parameter_space(table, spaces, name)
        start = _initial_point(table, space, name)
        try:
            for case, case_dir in zip(cases, dirs):
                Scenario.from_dict(item(table, seeds[0], case, case_dir)["scenario"], base_dir=case_dir)
        except ConfigError as exc:
            raise ConfigError(f"controller {name!r} on the tuning scenario: {exc}") from exc
        key = json.dumps(table, sort_keys=True)
        owners[name] = key
        if key in studies:
            continue
        study = optuna.create_study(direction="minimize", sampler=_sampler(sampler_seed, budget))
        study.enqueue_trial(start)
        studies[key] = {"study": study, "table": table, "space": space, "history": []}
    total = len(studies) * budget * len(runs)
    done = 0
    while any(len(s["history"]) < budget for s in studies.values()):
        asked = []
        for entry in studies.values():
            for _ in range(min(batch_size, budget - len(entry["history"]))):
                trial = entry["study"].ask()
                point = {p.key: trial.suggest_float(p.key, p.low, p.high, log=p.log)
                         for p in entry["space"]}
                asked.append((entry, trial, point))
        items = [item(_with_params(entry["table"], point), seed, case, case_dir)
                 for entry, _, point in asked for case, case_dir, seed in runs]
        results = list(map_fn(evaluate_trial, items))
        if len(results) != len(items):
            raise ParameterError(f"The 'map_fn' parameter of tune_controllers must return one result "
                                 f"per item; got {len(results)} for {len(items)}")
        width = len(runs)
        for i, (entry, trial, point) in enumerate(asked):
            done_runs = results[i * width:(i + 1) * width]
            cost = float(np.mean([r["cost"] for r in done_runs]))
            entry["study"].tell(trial, cost)
            terms = {k: (None if any(r[k] is None for r in done_runs)
                         else float(np.mean([r[k] for r in done_runs]))) for k in _TERMS}
            entry["history"].append({"params": point, "cost": cost, "terms": terms,
                                     "failures": sum(r["failure"] is not None for r in done_runs),
                                     "failure": next((r["failure"] for r in done_runs if r["failure"]), None)})
        done += len(items)
        if progress is not None:
            progress(done, total)
    out = {}
    for name, key in owners.items():
        entry = studies[key]
        history = entry["history"]
        best = min(range(len(history)), key=lambda i: (history[i]["cost"], i))
        out[name] = ControllerTuning(
            name=name, table=_with_params(entry["table"], history[best]["params"]),
            params=dict(history[best]["params"]), cost=history[best]["cost"],
            initial_cost=history[0]["cost"], terms=dict(history[best]["terms"]),
            space=entry["space"], history=copy.deepcopy(history))
    return Tuning(out, budget, seeds, sampler_seed, batch_size, weights,
                  " + ".join(str(c.get("name", "")) for c in cases))


@dataclasses.dataclass
class RepeatedTuning:
    """The same tuning under several sampler seeds: its own spread, and the best of them.

    Parameters
    ----------
    runs : dict of int to Tuning
        Sampler seed -> its tuning.
    """

    runs: dict

    def best(self) -> Tuning:
        """A :class:`Tuning` holding, per variant, the best result over the sampler seeds."""
        seeds = list(self.runs)
        first = self.runs[seeds[0]]
        out = {}
        for name in first.controllers:
            out[name] = min((self.runs[s].controllers[name] for s in seeds), key=lambda t: t.cost)
        return dataclasses.replace(first, controllers=out)

    def spread(self) -> dict:
        """Variant -> {"best_mm_s2": [best cost per sampler seed], "curves": [best-so-far per seed]}."""
        first = self.runs[next(iter(self.runs))]
        return {name: {"sampler_seeds": list(self.runs),
                       "best_mm_s2": [self.runs[s].controllers[name].cost for s in self.runs],
                       "curves": [self.runs[s].controllers[name].best_so_far for s in self.runs]}
                for name in first.controllers}


def tune_repeated(scenario, base_dir, controllers: dict, budget: int, seeds, sampler_seeds,
                  batch_size: int = 2, weights: CostWeights | None = None, map_fn: Callable = map,
                  spaces: dict | None = None) -> RepeatedTuning:
    """:func:`tune_controllers` once per sampler seed (same cases, budget, cost and start).

    Parameters
    ----------
    scenario, base_dir, controllers, budget, seeds, batch_size, weights, map_fn, spaces
        As :func:`tune_controllers`.
    sampler_seeds : sequence of int
        The TPE sampler's seeds (>= 1 distinct).

    Returns
    -------
    RepeatedTuning
    """
    sampler_seeds = [_check_int(s, "sampler_seeds", 0) for s in sampler_seeds]
    if not sampler_seeds or len(set(sampler_seeds)) != len(sampler_seeds):
        raise ConfigError(f"The 'sampler_seeds' parameter of tune_repeated must hold distinct "
                          f"seeds; got {sampler_seeds!r}")
    return RepeatedTuning({s: tune_controllers(scenario, base_dir, controllers, budget, seeds, s,
                                               batch_size, weights, map_fn, spaces)
                           for s in sampler_seeds})
