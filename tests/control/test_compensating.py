"""The compensating controller (9)-(10): Theorems 1 and 2, Fig. 9's comparison, erratum 8, limits."""

import numpy as np
import pytest

from softtripod.control import CompensatingController, gains_from_settling
from softtripod.errors import NonFiniteError, NotResetError, ShapeError, UnstableGainsError

KP, KD = gains_from_settling(0.4, 1.0)


def smooth_d(t, P, V):
    """A smooth bounded uncertainty of a few hundred mm/s^2 (|d| / Kp ~ 1 mm)."""
    return np.array([150 * np.sin(1.3 * t), 100 * np.cos(0.7 * t) - 120, 80 * np.sin(2 * t) + 0.5 * P[0]])


def _make(model, oracle, **kw):
    # the paper's form of the law: the oracle returns the true P, P', P'', not estimates of y - q
    kw.setdefault("input_aware", False)
    return CompensatingController(model, oracle, KP, KD, **kw)


def test_theorem1_tracking_with_exact_derivatives(paper_model, loop, oracle_factory, references):
    o = oracle_factory()
    r = loop(_make(paper_model, o), paper_model, references["paper"], smooth_d, 6.0, oracle=o,
             P0=[-8.0, 31.0, 9.0])
    err = np.abs(r["P"] - r["Pr"])
    late = r["t"] > 1.0
    assert not r["diverged"]
    assert err[late].max() < 2e-3  # mm: only the hold of d over one 1 ms sample remains
    np.testing.assert_allclose(r["d_hat"], r["d"], atol=1e-8)  # (9) with B u is exact


def test_without_compensation_the_error_is_of_order_d_over_kp(paper_model, loop, oracle_factory,
                                                               references):
    o = oracle_factory()
    r = loop(_make(paper_model, o, compensate=False), paper_model, references["paper"], smooth_d,
             6.0, oracle=o, P0=[-8.0, 31.0, 9.0])
    late = r["t"] > 1.0
    err = np.abs(r["P"] - r["Pr"])[late].max(axis=0)
    scale = np.abs(r["d"][late]).max(axis=0) / KP
    assert np.all(err > 0.3 * scale) and np.all(err < 1.5 * scale)
    assert err.max() > 0.5  # mm, versus < 0.002 mm with compensation


def test_theorem2_step_force_is_rejected(paper_model, loop, oracle_factory, references):
    step = np.array([200.0, -300.0, 150.0])  # mm/s^2, on from t = 1 s

    def d(t, P, V):
        return step * (t >= 1.0)

    target = references["setpoint"]([5.0, 35.0, -4.0])
    for compensate in (True, False):
        o = oracle_factory()
        r = loop(_make(paper_model, o, compensate=compensate), paper_model, target, d, 4.0,
                 oracle=o, P0=[5.0, 35.0, -4.0])
        final = r["P"][-1] - r["Pr"][-1]
        if compensate:
            assert np.abs(final).max() < 1e-9
            assert np.abs(r["P"] - r["Pr"]).max() < 0.05  # only one sample of d unknown
        else:
            np.testing.assert_allclose(final, step / KP, rtol=1e-3)  # e = P_r - P = -Kp^-1 d


def test_literal_eq9_creates_the_algebraic_loop(paper_model, loop, oracle_factory, references):
    o = oracle_factory()
    r = loop(_make(paper_model, o, literal_eq9=True), paper_model, references["paper"], smooth_d,
             2.0, oracle=o, P0=[-8.0, 31.0, 9.0])
    u = r["u"]
    # u_k ~ -u_(k-1) + ...: the command flips sign every sample and grows.
    flips = np.mean(np.sign(u[1:50, 0]) != np.sign(u[:49, 0]))
    assert flips > 0.9
    assert r["diverged"] or np.abs(r["P"] - r["Pr"]).max() > 100.0


def test_commands_respect_range_and_rate(paper_model, loop, oracle_factory, references):
    o = oracle_factory()
    ctrl = _make(paper_model, o, u_min=-0.3, u_max=0.4, rate_max=2.0)
    r = loop(ctrl, paper_model, references["setpoint"]([20.0, 60.0, -15.0]), lambda t, P, V: np.zeros(3),
             4.0, oracle=o)
    u = r["u"]
    assert u.min() >= -0.3 - 1e-12 and u.max() <= 0.4 + 1e-12
    assert np.abs(np.diff(u, axis=0)).max() <= 2.0 * 1e-3 + 1e-12
    assert np.abs(u[0]).max() <= 2.0 * 1e-3 + 1e-12  # from u0 = 0
    raw = ctrl.diagnostics()["u_raw"]
    assert raw.shape == (3,)


def test_incremental_form_does_not_wind_up(stable_model, loop, oracle_factory, references):
    """Saturated for a while, then released: no windup overshoot (u starts from u_applied).

    On a stable plant: the paper's model is open-loop unstable and escapes while saturated.
    """
    paper_model = stable_model
    o = oracle_factory()
    goal = np.array([0.0, 8.0, 0.0])
    u_static = np.linalg.solve(paper_model.B, -paper_model.A_p @ goal)  # holds P at goal, at rest
    bound = 1.5 * np.abs(u_static).max()
    r = loop(_make(paper_model, o, u_min=-bound, u_max=bound), paper_model,
             references["setpoint"](goal), lambda t, P, V: np.zeros(3), 5.0, oracle=o)
    assert np.abs(r["u"]).max() <= bound + 1e-12
    assert np.mean(np.abs(r["u"]).max(axis=1) >= bound - 1e-12) > 0.01  # it did saturate
    assert np.abs(r["P"][-1] - goal).max() < 1e-3
    assert r["P"][:, 1].max() <= 8.0 * 1.05


def test_step_before_reset_and_bad_inputs(paper_model, oracle_factory):
    o = oracle_factory()
    c = _make(paper_model, o)
    ref = np.zeros((3, 3))
    with pytest.raises(NotResetError, match="before reset"):
        c.step(np.zeros(3), 0.01, ref, np.zeros(3))
    c.reset(np.zeros(3), 0.0, np.zeros(3))
    with pytest.raises(ShapeError, match="'y' parameter of CompensatingController"):
        c.step(np.zeros(2), 0.01, ref, np.zeros(3))
    with pytest.raises(ShapeError, match="'ref'"):
        c.step(np.zeros(3), 0.01, np.zeros(3), np.zeros(3))
    o.truth[1, 0] = np.nan
    with pytest.raises(NonFiniteError, match="must be finite"):
        c.step(np.zeros(3), 0.01, ref, np.zeros(3))
    o.truth[1, 0] = 0.0
    with pytest.raises(NonFiniteError):
        c.step(np.zeros(3), 0.01, ref, np.array([0.0, np.inf, 0.0]))
    u = c.step(np.zeros(3), 0.01, ref, np.zeros(3))  # nothing was lost
    np.testing.assert_allclose(u, 0.0, atol=1e-12)
    with pytest.raises(ValueError, match="must increase"):
        c.step(np.zeros(3), 0.01, ref, np.zeros(3))


def test_reset_rejects_bad_configuration(paper_model, oracle_factory):
    with pytest.raises(UnstableGainsError, match="Hurwitz"):
        CompensatingController(paper_model, oracle_factory(), [1.0, -1.0, 1.0], KD).reset(np.zeros(3))
    with pytest.raises(ValueError, match="order >= 2"):
        CompensatingController(paper_model, oracle_factory(order=1), KP, KD).reset(np.zeros(3))
    with pytest.raises(ValueError, match="'u_min' parameter of CompensatingController must be below"):
        CompensatingController(paper_model, oracle_factory(), KP, KD, u_min=1.0, u_max=0.5).reset(np.zeros(3))
    with pytest.raises(TypeError, match="'model' parameter"):
        CompensatingController("paper", oracle_factory(), KP, KD).reset(np.zeros(3))


def test_with_a_real_differentiator_the_d_hat_filter_is_needed(paper_model, loop, references):
    """With a lagging P'' estimate, (9) + (10) is a one-sample integrator on P'' - xi3 and
    diverges; a first-order filter on d_hat (tau_d ~ 3 x the differentiator's lag) restores it."""
    from softtripod.estimation import levant
    results = {}
    for tau in (0.0, 0.03):
        diff = levant.LevantDifferentiator(order=2, L=1e4, scheme="exact", dt=1e-3)
        r = loop(CompensatingController(paper_model, diff, KP, KD, d_filter_s=tau,
                                        input_aware=False), paper_model,
                 references["paper"], smooth_d, 6.0 if tau else 2.0, P0=[-10.0, 30.0, 10.0])
        results[tau] = r
    assert results[0.0]["diverged"]
    r = results[0.03]
    assert not r["diverged"]
    err = np.abs(r["P"] - r["Pr"])[r["t"] > 2.0].max()
    assert err < 0.05  # mm; about 1 mm without compensation (test above)


@pytest.mark.parametrize("rate_hz, noise_mm, plain_bound, aware_bound", [
    (1000.0, 0.0, 0.05, 0.005),   # measured: plain (tau_d = 0.03 s) 0.036 mm, input-aware 0.003 mm
    (120.0, 0.2, None, 1.5),      # measured: plain diverges, input-aware 1.0 mm max (0.5 mm rms)
])
def test_input_aware_differentiation(paper_model, loop, references, rng, rate_hz, noise_mm,
                                     plain_bound, aware_bound):
    from softtripod.estimation import levant
    dt = 1.0 / rate_hz
    for aware in (False, True):
        diff = levant.LevantDifferentiator(order=2, L=1e4, scheme="exact", dt=dt)
        ctrl = CompensatingController(paper_model, diff, KP, KD, input_aware=aware,
                                      d_filter_s=0.0 if aware else 0.03)
        r = loop(ctrl, paper_model, references["paper"], smooth_d, 6.0, dt=dt,
                 substeps=max(1, int(round(dt / 5e-4))), P0=[-10.0, 30.0, 10.0],
                 noise_mm=noise_mm, rng=rng)
        bound = aware_bound if aware else plain_bound
        if bound is None:
            assert r["diverged"]
            continue
        assert not r["diverged"]
        err = np.linalg.norm(r["P"] - r["Pr"], axis=1)[r["t"] > 2.0]
        assert err.max() < bound


@pytest.mark.parametrize("aware", [False, True])
def test_replay_equals_stepping(paper_model, rng, aware):
    from softtripod.estimation import levant
    n = 300
    t = 1e-3 * np.arange(1, n + 1)
    Y = np.stack([np.sin(3 * t), np.cos(2 * t), t], axis=1) + 0.01 * rng.normal(size=(n, 3))
    refs = rng.normal(size=(n, 3, 3))
    U = 0.1 * rng.normal(size=(n, 3))
    outs = []
    for mode in ("step", "replay"):
        c = CompensatingController(paper_model, levant.LevantDifferentiator(order=2, L=1e3, dt=1e-3),
                                   KP, KD, d_filter_s=0.02, input_aware=aware, u_min=-0.5,
                                   u_max=0.5, rate_max=20.0)
        c.reset(np.zeros(3), 0.0, np.zeros(3))
        if mode == "step":
            outs.append(np.array([c.step(Y[k], t[k], refs[k], U[k]) for k in range(n)]))
        else:
            outs.append(np.vstack([c.replay(Y[:100], t[:100], refs[:100], U[:100]),
                                   c.replay(Y[100:], t[100:], refs[100:], U[100:])]))
        last = c.diagnostics()
    np.testing.assert_allclose(outs[1], outs[0], rtol=1e-12, atol=1e-12)
    bad = U.copy()
    bad[5, 1] = np.nan
    c.reset(np.zeros(3), 0.0, np.zeros(3))
    with pytest.raises(NonFiniteError, match="'U' parameter"):
        c.replay(Y, t, refs, bad)
    np.testing.assert_allclose(c.replay(Y, t, refs, U), outs[0], rtol=1e-12, atol=1e-12)
    assert set(last) >= {"d_hat", "P_ddot_hat"}


def test_replay_fallback_for_other_controllers(paper_model, oracle_factory):
    from softtripod.control import PIDController
    c = PIDController(paper_model, 50.0, 10.0, 10.0, 0.01)
    c.reset(np.zeros(3))
    Y = np.ones((5, 3))
    out = c.replay(Y, 0.01 * np.arange(1, 6), np.zeros((5, 3, 3)), np.zeros((5, 3)))
    c2 = PIDController(paper_model, 50.0, 10.0, 10.0, 0.01)
    c2.reset(np.zeros(3))
    np.testing.assert_array_equal(out, [c2.step(Y[k], 0.01 * (k + 1), np.zeros((3, 3)), np.zeros(3)) for k in range(5)])
    with pytest.raises(ShapeError, match="'refs'"):
        c.replay(Y, 0.1 + 0.01 * np.arange(5), np.zeros((5, 3)), np.zeros((5, 3)))


@pytest.mark.parametrize("affine", [True, False])
def test_without_compensation_the_affine_model_holds_the_rest_pose(stable_model, loop,
                                                                    oracle_factory, references, affine):
    """P measured from the base: the plant's constant d0 holds P0 = -A_p^-1 d0 at u = 0. The law
    without d-hat on the affine model commands u = 0 there; on the linear model it pushes towards
    P = 0 and settles at the offset's error -Kp^-1 d0 (the dropped-offset ablation)."""
    d0 = np.array([-20.0, 130.0, 8.0])
    P0 = -np.linalg.solve(stable_model.A_p, d0)
    model = stable_model.with_offset(d0) if affine else stable_model
    Kp, Kd = gains_from_settling(0.5, 1.0)
    o = oracle_factory(order=2)
    ctrl = CompensatingController(model, o, Kp, Kd, compensate=False, input_aware=False)
    r = loop(ctrl, stable_model, references["setpoint"](P0), lambda t, P, V: d0, 2.0, oracle=o, P0=P0)
    err = np.abs(r["P"][-1] - P0).max()
    if affine:
        assert err < 1e-9
        assert np.abs(r["u"]).max() < 1e-9
    else:
        np.testing.assert_allclose(r["P"][-1] - P0, d0 / Kp, rtol=0.02)  # e = -Kp^-1 d0
