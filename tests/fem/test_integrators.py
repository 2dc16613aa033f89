"""Tests of softtripod.fem.integrators: state handling, convergence orders, factorisation reuse."""

import numpy as np
import pytest

from softtripod.errors import (NotResetError, ParameterError, ParameterTypeError, ShapeError,
                              SimulationDiverged)
from softtripod.fem.integrators import ImplicitEuler, Newmark, free_dofs, static_equilibrium
from softtripod.fem.linearize import linearize
from softtripod.fem.materials import Corotational, NeoHookean
from softtripod.fem.mesh import box_mesh
from softtripod.fem.model import FemModel


def plate(law=None, damping=0.01, divisions=(6, 2, 3)):
    """A 40 x 4 x 20 mm silicone plate clamped at x = 0 (tripod-like thin part)."""
    mesh = box_mesh((40.0, 4.0, 20.0), divisions)
    model = FemModel(mesh, law or Corotational(), rayleigh_stiffness=damping)
    return mesh, model, mesh.nodes_in(lambda p: p[:, 0] < 1e-9)


def clamp_rotation(mesh, fixed, angle):
    c, s = np.cos(angle), np.sin(angle)
    q = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    return mesh.nodes[fixed] @ q.T


@pytest.mark.parametrize("scheme", [ImplicitEuler, Newmark])
def test_state_handling_and_validation(scheme):
    mesh, model, fixed = plate()
    integ = scheme(model, fixed)
    with pytest.raises(NotResetError, match="before reset"):
        integ.step(0.01)
    integ.reset(mesh.nodes)
    assert np.all(integ.v == 0.0)
    with pytest.raises(ValueError, match="'dt' parameter"):
        integ.step(0.0)
    with pytest.raises(ShapeError, match="fixed_positions"):
        integ.step(0.01, fixed_positions=np.zeros((fixed.size + 1, 3)))
    with pytest.raises(ShapeError, match="external_force"):
        integ.step(0.01, external_force=np.zeros((3, 3)))
    with pytest.raises(ShapeError, match="x0"):
        integ.reset(mesh.nodes[:-1])
    with pytest.raises(ValueError, match="finite"):
        integ.reset(np.full_like(mesh.nodes, np.nan))
    with pytest.raises(ShapeError, match="fixed_nodes"):
        scheme(model, [0, 0])
    with pytest.raises(ShapeError, match="fixed_nodes"):
        scheme(model, [mesh.n_nodes])
    with pytest.raises(ParameterError, match="newton_matrix"):
        scheme(model, fixed, newton_matrix="approximate")
    with pytest.raises(ParameterError, match="linear_solver"):
        scheme(model, fixed, linear_solver="cholmod")
    with pytest.raises(ParameterError, match="'max_iterations' parameter"):
        scheme(model, fixed, max_iterations=0)
    with pytest.raises(ParameterTypeError, match="'model' parameter"):
        scheme(mesh, fixed)


def test_static_equilibrium_is_kept_by_the_integrators():
    mesh, model, fixed = plate()
    x_eq = static_equilibrium(model, fixed)
    residual = (model.internal_force(x_eq) - model.gravity_force()).ravel()
    residual = residual[free_dofs(mesh.n_nodes, fixed)]
    assert np.abs(residual).max() < 1e-8 * np.abs(model.gravity_force()).max() * 10
    assert x_eq[:, 1].min() < -1.0  # it sags under its weight
    for scheme in (ImplicitEuler, Newmark):
        integ = scheme(model, fixed)
        integ.reset(x_eq)
        for _ in range(3):
            integ.step(0.01)
        assert np.abs(integ.x - x_eq).max() < 1e-5


def test_damped_motion_settles_to_the_static_equilibrium():
    mesh, model, fixed = plate(damping=0.02)
    tip = mesh.nodes_in(lambda p: p[:, 0] > 40.0 - 1e-9)
    force = np.zeros_like(mesh.nodes)
    force[tip, 1] = 0.2 / tip.size
    x_eq = static_equilibrium(model, fixed, external_force=force)
    integ = ImplicitEuler(model, fixed)
    integ.reset(mesh.nodes)
    for _ in range(300):
        integ.step(0.01, external_force=force)
    assert np.abs(integ.x - x_eq).max() < 1e-3
    assert np.abs(integ.v).max() < 1e-2


def first_mode_problem():
    """A clamped plate started in its first linear mode (2 um: linear regime); its period, s."""
    mesh = box_mesh((40.0, 4.0, 20.0), (4, 1, 2))
    model = FemModel(mesh, Corotational(), rayleigh_stiffness=0.0, gravity_mm_s2=(0.0, 0.0, 0.0))
    fixed = mesh.nodes_in(lambda p: p[:, 0] < 1e-9)
    m, _, k = linearize(model, mesh.nodes, fixed)
    mass = m.diagonal()
    scaled = k.toarray() / np.sqrt(np.outer(mass, mass))
    eigenvalues, vectors = np.linalg.eigh(scaled)
    shape = vectors[:, 0] / np.sqrt(mass)
    x0 = mesh.nodes.copy()
    x0.reshape(-1)[free_dofs(mesh.n_nodes, fixed)] += 0.002 * shape / np.abs(shape).max()
    return model, fixed, x0, 2 * np.pi / np.sqrt(eigenvalues[0])


def trajectory(scheme, steps, every=1):
    """Positions over half a period in ``steps`` steps, kept every ``every`` steps."""
    model, fixed, x0, period = first_mode_problem()
    integ = scheme(model, fixed, newton_tol_mm=1e-13)
    integ.reset(x0)
    kept = []
    for k in range(1, steps + 1):
        integ.step(0.5 * period / steps)
        if k % every == 0:
            kept.append(integ.x.copy())
    return np.array(kept)


def test_convergence_orders():
    """Largest error over the half period: first order for Euler, second for Newmark."""
    reference = trajectory(Newmark, 16 * 32, every=32)
    orders = {}
    for scheme in (ImplicitEuler, Newmark):
        e1 = np.abs(trajectory(scheme, 16) - reference).max()
        e2 = np.abs(trajectory(scheme, 32, every=2) - reference).max()
        orders[scheme.__name__] = np.log2(e1 / e2)
    assert 0.8 < orders["ImplicitEuler"] < 1.3, orders
    assert 1.8 < orders["Newmark"] < 2.3, orders


@pytest.mark.parametrize("law", [Corotational(), NeoHookean()], ids=["corotational", "neohookean"])
def test_factorisation_reuse_is_exact_and_rare(law):
    """A clamp swinging +-0.6 rad at 1 Hz: reuse through rotations, same answer as full Newton."""
    mesh, model, fixed = plate(law)
    x_eq = static_equilibrium(model, fixed)
    runs = {}
    for name, options in {"reuse": {}, "full": {"full_newton": True},
                          "plain": {"rotate_factorization": False}}.items():
        integ = ImplicitEuler(model, fixed, newton_tol_mm=1e-7, **options)
        integ.reset(x_eq)
        for k in range(1, 61):
            integ.step(0.01, clamp_rotation(mesh, fixed, 0.6 * np.sin(2 * np.pi * 0.01 * k)))
        runs[name] = integ
    assert np.abs(runs["reuse"].x - runs["full"].x).max() < 1e-5
    assert np.abs(runs["plain"].x - runs["full"].x).max() < 1e-5
    reuse, full = runs["reuse"].stats, runs["full"].stats
    assert reuse.steps == 60
    assert reuse.factorizations < 0.5 * full.factorizations
    assert reuse.factorizations <= runs["plain"].stats.factorizations
    assert reuse.total_s() > 0.0 and reuse.force_s > 0.0 and reuse.solve_s > 0.0


def test_prescribed_motion_that_inverts_the_body_diverges():
    mesh, model, fixed = plate()
    integ = ImplicitEuler(model, fixed)
    integ.reset(mesh.nodes)
    crushed = mesh.nodes[fixed] + np.array([80.0, 0.0, 0.0])
    with pytest.raises(SimulationDiverged):
        integ.step(0.01, crushed)
    assert np.all(integ.x == mesh.nodes)  # the state is kept at the start of the failed step


def test_static_equilibrium_needs_a_support():
    mesh, model, _ = plate()
    with pytest.raises(ShapeError, match="at least one node"):
        static_equilibrium(model, [])


def test_linearize_restricts_the_model_matrices():
    mesh, model, fixed = plate()
    model.rayleigh_mass = 0.3
    x_eq = static_equilibrium(model, fixed)
    m, d, k = linearize(model, x_eq, fixed)
    dofs = free_dofs(mesh.n_nodes, fixed)
    assert m.shape == d.shape == k.shape == (dofs.size, dofs.size)
    full_k = model.tangent_stiffness(x_eq)[dofs][:, dofs]
    assert abs(k - full_k).max() < 1e-12 * abs(full_k).max()
    assert abs(m - model.mass_matrix()[dofs][:, dofs]).max() == 0.0
    assert abs(d - model.damping_matrix(x_eq)[dofs][:, dofs]).max() < 1e-12 * abs(d).max()
    # Stable equilibrium: the free stiffness is positive definite.
    assert np.linalg.eigvalsh(k.toarray()).min() > 0.0


def test_default_tolerance_tracks_a_tight_solution():
    """The early stop (rate-based error estimate) keeps the error near the tolerance."""
    mesh, model, fixed = plate()
    x_eq = static_equilibrium(model, fixed)
    results = {}
    for tol in (1e-4, 1e-9):
        integ = ImplicitEuler(model, fixed, newton_tol_mm=tol)
        integ.reset(x_eq)
        for k in range(1, 41):
            integ.step(0.01, clamp_rotation(mesh, fixed, 0.3 * np.sin(2 * np.pi * 0.01 * k)))
        results[tol] = (integ.x.copy(), integ.stats)
    assert np.abs(results[1e-4][0] - results[1e-9][0]).max() < 1e-3
    assert results[1e-4][1].newton_iterations < results[1e-9][1].newton_iterations


def test_neohookean_with_a_stiff_part_follows_servo_like_motion():
    """Silicone plate with a 100x stiffer printed end (as the tripod's top piece), default J."""
    mesh = box_mesh((40.0, 4.0, 20.0), (8, 2, 3))
    young = np.where(mesh.element_centroids()[:, 0] > 30.0, 2.5e4, 250.0)
    model = FemModel(mesh, NeoHookean(young, 0.45))
    fixed = mesh.nodes_in(lambda p: p[:, 0] < 1e-9)
    x_eq = static_equilibrium(model, fixed)
    runs = {}
    for name, options in {"default": {}, "full": {"full_newton": True}}.items():
        integ = ImplicitEuler(model, fixed, newton_tol_mm=1e-7, **options)
        integ.reset(x_eq)
        for k in range(1, 41):
            integ.step(0.01, clamp_rotation(mesh, fixed, 0.5 * np.sin(2 * np.pi * 0.01 * k)))
        runs[name] = integ
    assert np.abs(runs["default"].x - runs["full"].x).max() < 1e-5
    assert runs["default"].stats.factorizations < 0.5 * runs["full"].stats.factorizations
