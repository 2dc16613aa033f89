"""Sliding-mode baseline: tuning rule, setpoint with a bounded d, boundary layer vs chattering."""

import numpy as np
import pytest

from softtripod.control import SlidingModeController, smc_gains
from softtripod.errors import UnstableGainsError

D_CONST = lambda t, P, V: np.array([50.0, -80.0, 30.0])  # noqa: E731


def test_tuning_rule():
    g = smc_gains(0.5, 100.0, 0.1, margin=0.5)
    np.testing.assert_allclose(g["lam"], np.log(50) / 0.5)
    np.testing.assert_allclose(g["K"], 150.0)
    np.testing.assert_allclose(g["phi"], 1.5 * g["lam"] * 0.1)


def test_reaches_setpoint_within_the_layer_tolerance(paper_model, loop, oracle_factory, references):
    g = smc_gains(0.4, 100.0, 0.05)
    o = oracle_factory(order=1)
    target = [5.0, 40.0, -3.0]
    r = loop(SlidingModeController(paper_model, o, g["lam"], g["K"], g["phi"]), paper_model,
             references["setpoint"](target), D_CONST, 3.0, oracle=o, P0=[0.0, 30.0, 0.0])
    assert not r["diverged"]
    assert np.abs(r["P"][-1] - target).max() <= 0.05  # |e| <= e_tol for |d| <= bound


def test_boundary_layer_removes_chattering(paper_model, loop, oracle_factory, references):
    target = references["setpoint"]([5.0, 40.0, -3.0])
    g = smc_gains(0.4, 100.0, 0.05)
    variation = {}
    for phi in (g["phi"], 0.0):
        o = oracle_factory(order=1)
        ctrl = SlidingModeController(paper_model, o, g["lam"], g["K"], phi, u_min=-3.0, u_max=3.0)
        r = loop(ctrl, paper_model, target, D_CONST, 3.0, oracle=o, P0=[0.0, 30.0, 0.0])
        assert np.abs(r["u"]).max() <= 3.0 + 1e-12
        late = r["t"] > 2.0
        variation[float(np.max(phi))] = np.abs(np.diff(r["u"][late], axis=0)).sum()  # rad over 1 s
    assert variation[0.0] > 100 * variation[float(np.max(g["phi"]))]


def test_rate_limit(paper_model, loop, oracle_factory, references):
    g = smc_gains(0.4, 100.0, 0.05)
    o = oracle_factory(order=1)
    ctrl = SlidingModeController(paper_model, o, g["lam"], g["K"], g["phi"], rate_max=8.0)
    r = loop(ctrl, paper_model, references["setpoint"]([1.0, 32.0, 0.0]), D_CONST, 1.0, oracle=o,
             P0=[0.0, 30.0, 0.0])
    assert np.abs(np.diff(r["u"], axis=0)).max() <= 8.0e-3 + 1e-12


def test_rejects_bad_gains(paper_model, oracle_factory):
    with pytest.raises(UnstableGainsError, match="lam > 0 and K > 0"):
        SlidingModeController(paper_model, oracle_factory(1), 0.0, 1.0, 0.1).reset(np.zeros(3))
    with pytest.raises(ValueError, match="'phi' parameter of SlidingModeController must be >= 0"):
        SlidingModeController(paper_model, oracle_factory(1), 1.0, 1.0, -0.1).reset(np.zeros(3))


def test_the_affine_model_s_offset_is_part_of_the_law(stable_model, loop, oracle_factory, references):
    """With d0 in the model the switching gain only has to cover the rest of d; without it a gain
    below |d0| leaves P off the set-point."""
    d0 = np.array([-20.0, 130.0, 8.0])
    P0 = -np.linalg.solve(stable_model.A_p, d0)
    g = smc_gains(0.4, 10.0, 0.05)
    errors = {}
    for affine in (True, False):
        o = oracle_factory(order=1)
        model = stable_model.with_offset(d0) if affine else stable_model
        r = loop(SlidingModeController(model, o, g["lam"], g["K"], g["phi"]), stable_model,
                 references["setpoint"](P0), lambda t, P, V: d0, 2.0, oracle=o, P0=P0)
        errors[affine] = np.abs(r["P"][-1] - P0).max()
    assert errors[True] < 1e-6
    assert errors[False] > 1.0
