"""Disturbance rejection: a magnitude sweep of the push and the mass, closed loop against open loop.

A disturbance tells controllers apart only if it moves P well beyond the settling band when
nothing acts against it. For each magnitude (a scale on the scenario's push force or mass) the
experiment runs once open loop (the servos held at the start angles, :class:`HoldController`) and
once per controller; the rejection ratios are the closed loop's peak displacement after the
disturbance's onset, and its displacement over the last 0.25 s under the disturbance, divided
by the open loop's (< 1: the loop rejects it; the peak of a 50 ms push is mostly over before any
loop at 120 Hz can answer, the held displacement is what the loop does about it; the paper's
Fig. 8 shows the proposed controller returning P to its set-point).
"""

from __future__ import annotations

import copy

import numpy as np

from ..control.base import Controller

__all__ = ["HoldController", "sweep_items", "run_sweep_item", "rejection_sweep", "SCALES"]

#: The default magnitudes, relative to the scenario's own disturbance.
SCALES = (0.5, 1.0, 1.5)


class HoldController(Controller):
    """Holds the angles it was reset with (rad): the open-loop reference of a disturbance."""

    def reset(self, y0, t0: float = 0.0, u0=None) -> None:
        """Keep ``u0`` (rad); when None, the angles applied at the first step."""
        self._u = None if u0 is None else np.asarray(u0, dtype=float).copy()

    def step(self, y, t: float, ref, u_applied) -> np.ndarray:
        """The held angles, rad."""
        if self._u is None:
            self._u = np.asarray(u_applied, dtype=float).copy()
        return self._u.copy()

    def diagnostics(self) -> dict:
        """No signals."""
        return {}

    def has_kernel(self) -> bool:
        """Python only."""
        return False


def _scaled(data: dict, scale: float) -> dict:
    out = copy.deepcopy(data)
    for table in out.get("disturbance", []):
        if table.get("type") == "push":
            table["force_mN"] = [float(f) * scale for f in table["force_mN"]]
        elif table.get("type") == "mass":
            table["mass_kg"] = float(table["mass_kg"]) * scale
    return out


def sweep_items(scenario: dict, base_dir, controllers: dict, scales=SCALES, seed: int = 1) -> list:
    """The runs of a sweep: per scale, one open-loop run (controller None) and one per controller.

    Parameters
    ----------
    scenario : dict
        A disturbance experiment's scenario table (push or mass).
    base_dir : str or Path or None
        Where its relative paths start.
    controllers : dict of str to dict
        Name -> ``[controller]`` table.
    scales : sequence of float
        Magnitudes relative to the scenario's disturbance.
    seed : int
        Noise seed of every run (the same draw for all).
    """
    items = []
    for scale in scales:
        data = _scaled(scenario, float(scale))
        data.setdefault("run", {})["seed"] = seed
        for name, table in [(None, None), *controllers.items()]:
            run = copy.deepcopy(data)
            if table is not None:
                run["controller"] = copy.deepcopy(table)
                run.pop("differentiator", None)
            items.append({"scenario": run, "base_dir": None if base_dir is None else str(base_dir),
                          "scale": float(scale), "controller": name})
    return items


def run_sweep_item(item: dict) -> dict:
    """One run of the sweep (top level, picklable): its peak displacement after the onset, mm.

    Parameters
    ----------
    item : dict
        From :func:`sweep_items`: ``scenario``, ``base_dir``, ``scale``, ``controller`` (None:
        open loop).
    """
    from ..errors import SofttripodError
    from .scenario import Scenario, run_scenario

    class OpenLoop(Scenario):
        def build_controller(self, model=None):
            return HoldController()

    cls = OpenLoop if item["controller"] is None else Scenario
    try:
        result = run_scenario(cls.from_dict(item["scenario"], base_dir=item["base_dir"]))
    except (SofttripodError, ValueError, ArithmeticError, np.linalg.LinAlgError) as exc:
        return {**_meta(item), "peak_mm": None, "held_mm": None, "failure": f"{type(exc).__name__}: {exc}"}
    onset = result.meta.get("disturbance_start_s") or 0.0
    norm = np.linalg.norm(result.error, axis=1)
    e = norm[result.t >= onset]
    # the displacement the loop is left with: the last 0.25 s under the disturbance (before a
    # push's release, or at the end of the record for a mass)
    end = (result.meta.get("release_times") or [float(result.t[-1])])[-1]
    late = norm[(result.t >= end - 0.25) & (result.t <= end)]
    return {**_meta(item), "peak_mm": float(e.max()) if e.size else None,
            "held_mm": float(late.mean()) if late.size else None, "failure": None}


def _meta(item: dict) -> dict:
    return {"scale": item["scale"], "controller": item["controller"]}


def _ratio(closed, open_):
    return None if closed is None or not open_ else closed / open_


def rejection_sweep(scenario: dict, base_dir, controllers: dict, scales=SCALES, map_fn=map,
                    seed: int = 1) -> list:
    """Open- and closed-loop peaks and the rejection ratios over the magnitudes.

    Parameters
    ----------
    scenario : dict
        A disturbance experiment's scenario table (push or mass).
    base_dir : str or Path or None
        Where its relative paths start.
    controllers : dict of str to dict
        Name -> ``[controller]`` table.
    scales : sequence of float
        Magnitudes relative to the scenario's disturbance.
    map_fn : callable(fn, items) -> list
        Evaluates the runs (builtin map, or an engine's).
    seed : int
        Noise seed of every run.

    Returns
    -------
    list of dict
        One per scale: ``scale``, ``open_loop_peak_mm``, ``open_loop_held_mm`` (the mean
        displacement over the last 0.25 s under the disturbance) and ``controllers``: name ->
        ``{"peak_mm", "ratio", "held_mm", "held_ratio"}`` (closed / open; None if a run failed).
    """
    results = list(map_fn(run_sweep_item, sweep_items(scenario, base_dir, controllers, scales, seed)))
    out = []
    for scale in scales:
        rows = [r for r in results if r["scale"] == float(scale)]
        base = next(r for r in rows if r["controller"] is None)
        closed = {}
        for r in rows:
            if r["controller"] is None:
                continue
            closed[r["controller"]] = {
                "peak_mm": r["peak_mm"], "ratio": _ratio(r["peak_mm"], base["peak_mm"]),
                "held_mm": r["held_mm"], "held_ratio": _ratio(r["held_mm"], base["held_mm"])}
        out.append({"scale": float(scale), "open_loop_peak_mm": base["peak_mm"],
                    "open_loop_held_mm": base["held_mm"], "controllers": closed})
    return out
