"""One contract, checked on every controller: reset/step order, bad inputs lose nothing, limits."""

import numpy as np
import pytest

from softtripod.control import (ADRCController, CompensatingController, Controller, PIDController,
                                SlidingModeController, adrc_gains, gains_from_settling,
                                pid_gains_from_settling, smc_gains)
from softtripod.errors import NonFiniteError, NotResetError, ShapeError
from softtripod.model.nominal import NominalModel

LIMITS = {"u_min": [-0.4, -0.3, -0.5], "u_max": [0.6, 0.5, 0.4], "rate_max": 3.0}


class _Levantish:
    """A deterministic causal differentiator (finite differences) with the shared interface."""

    def __init__(self, order=2):
        self.order = order
        self.scheme = "backward-difference"

    def reset(self, y0, t0=0.0, derivatives=None):
        self.hist = [np.asarray(y0, float).copy()] * 3
        self.t = t0

    def step(self, y, t=None):
        y = np.asarray(y, float)
        if not np.all(np.isfinite(y)):
            raise NonFiniteError("y must be finite")
        h = t - self.t
        self.t = t
        self.hist = [y.copy()] + self.hist[:2]
        v = (self.hist[0] - self.hist[1]) / h
        a = (self.hist[0] - 2 * self.hist[1] + self.hist[2]) / (h * h)
        return np.stack([self.hist[0], v, a][: self.order + 1])


def _controllers():
    m = NominalModel.paper()
    kp, kd = gains_from_settling(0.4, 1.0)
    p, s, a = pid_gains_from_settling(1.0), smc_gains(0.4, 100.0, 0.1), adrc_gains(0.4)
    return {
        "proposed-paper-form": lambda: CompensatingController(m, _Levantish(), kp, kd, d_filter_s=0.03,
                                                              input_aware=False, **LIMITS),
        "proposed-input-aware": lambda: CompensatingController(m, _Levantish(), kp, kd,
                                                               input_aware=True, **LIMITS),
        "no-compensation": lambda: CompensatingController(m, _Levantish(), kp, kd, compensate=False, **LIMITS),
        "pid": lambda: PIDController(m, p["Kp"], p["Ki"], p["Kd"], p["tau_f"], **LIMITS),
        "smc": lambda: SlidingModeController(m, _Levantish(1), s["lam"], s["K"], s["phi"], **LIMITS),
        "adrc": lambda: ADRCController(m, a["Kp"], a["Kd"], a["observer_bandwidth_rad_s"], **LIMITS),
    }


MAKERS = _controllers()


def _drive(ctrl, rng, n=200, dt=0.01):
    ctrl.reset(np.zeros(3), 0.0, np.zeros(3))
    out = []
    for k in range(1, n + 1):
        y = rng.normal(scale=5.0, size=3)
        ref = rng.normal(scale=10.0, size=(3, 3))
        out.append(ctrl.step(y, k * dt, ref, rng.uniform(-0.3, 0.3, size=3)))
    return np.array(out)


@pytest.mark.parametrize("name", sorted(MAKERS))
def test_step_before_reset_is_refused(name):
    ctrl = MAKERS[name]()
    assert isinstance(ctrl, Controller)
    with pytest.raises(NotResetError, match="before reset"):
        ctrl.step(np.zeros(3), 0.01, np.zeros((3, 3)), np.zeros(3))


@pytest.mark.parametrize("name", sorted(MAKERS))
def test_commands_stay_within_range_and_rate_under_random_inputs(name, rng):
    u = _drive(MAKERS[name](), rng)
    lo, hi = np.array(LIMITS["u_min"]), np.array(LIMITS["u_max"])
    assert np.all(u >= lo - 1e-12) and np.all(u <= hi + 1e-12)
    steps = np.abs(np.diff(np.vstack([np.zeros(3), u]), axis=0))
    assert steps.max() <= 3.0 * 0.01 + 1e-12
    assert np.isclose(steps.max(), 0.03)  # random references do hit the rate limit


@pytest.mark.parametrize("name", sorted(MAKERS))
@pytest.mark.parametrize("bad", ["y", "ref", "u_applied"])
def test_non_finite_input_is_rejected_and_loses_nothing(name, bad, rng):
    inputs = [(rng.normal(size=3), rng.normal(size=(3, 3)), rng.normal(scale=0.1, size=3))
              for _ in range(4)]
    clean = MAKERS[name]()
    clean.reset(np.zeros(3), 0.0, np.zeros(3))
    expected = [clean.step(y, 0.01 * (k + 1), r, u) for k, (y, r, u) in enumerate(inputs)]
    ctrl = MAKERS[name]()
    ctrl.reset(np.zeros(3), 0.0, np.zeros(3))
    for k, (y, r, u) in enumerate(inputs):
        if k == 2:
            args = {"y": y.copy(), "ref": r.copy(), "u_applied": u.copy()}
            args[bad].flat[1] = np.nan
            with pytest.raises(NonFiniteError):
                ctrl.step(args["y"], 0.01 * (k + 1) - 0.001, args["ref"], args["u_applied"])
        np.testing.assert_array_equal(ctrl.step(y, 0.01 * (k + 1), r, u), expected[k])


@pytest.mark.parametrize("name", sorted(MAKERS))
def test_time_must_increase_and_shapes_are_checked(name):
    ctrl = MAKERS[name]()
    ctrl.reset(np.zeros(3), 1.0)
    with pytest.raises(ValueError, match="must increase"):
        ctrl.step(np.zeros(3), 1.0, np.zeros((3, 3)), np.zeros(3))
    with pytest.raises(ShapeError):
        ctrl.step(np.zeros(4), 1.1, np.zeros((3, 3)), np.zeros(3))


@pytest.mark.parametrize("name", sorted(MAKERS))
def test_returned_command_is_a_copy_and_diagnostics_are_logged(name, rng):
    ctrl = MAKERS[name]()
    ctrl.reset(np.zeros(3), 0.0)
    u = ctrl.step(np.ones(3), 0.01, np.zeros((3, 3)), np.zeros(3))
    u[:] = 99.0
    diag = ctrl.diagnostics()
    assert not np.any(diag["u_raw"] == 99.0)
    assert {"P_hat", "P_dot_hat", "e", "u_raw"} <= set(diag)
    if name in ("proposed-paper-form", "proposed-input-aware", "no-compensation"):
        assert {"P_ddot_hat", "d_hat"} <= set(diag)
    if name == "adrc":
        assert "d_hat" in diag
    for value in diag.values():
        assert value.shape == (3,) and np.all(np.isfinite(value))
