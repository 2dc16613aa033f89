"""Modes, Rayleigh damping fitted to modal ratios, and pluck tests of the integrators' damping."""

import numpy as np
import pytest

from softtripod.errors import ParameterError
from softtripod.fem.integrators import ImplicitEuler, Newmark, static_equilibrium
from softtripod.fem.materials import NeoHookean
from softtripod.fem.mesh import box_mesh
from softtripod.fem.model import FemModel
from softtripod.fem.modes import modal_damping_ratios, modes_about, rayleigh_for_ratios


def beam(alpha=0.0, beta=0.0):
    """A 40 x 4 x 10 mm silicone cantilever (E 250 kPa), clamped at x = 0, no gravity."""
    mesh = box_mesh((40.0, 4.0, 10.0), (8, 2, 2))
    model = FemModel(mesh, NeoHookean(250.0, 0.45), rayleigh_mass=alpha, rayleigh_stiffness=beta,
                     gravity_mm_s2=(0.0, 0.0, 0.0))
    return mesh, model, mesh.nodes_in(lambda p: p[:, 0] < 1e-9)


def decrement_ratios(signal):
    """Damping ratios from the logarithmic decrement of successive positive peaks."""
    s = np.asarray(signal)
    peaks = [i for i in range(1, s.size - 1) if s[i] > s[i - 1] and s[i] >= s[i + 1] and s[i] > 0]
    delta = np.log(s[peaks][:-1] / s[peaks][1:])
    return delta / np.sqrt(4 * np.pi ** 2 + delta ** 2)


def test_rayleigh_fit_meets_the_ratio_at_both_modes():
    alpha, beta = rayleigh_for_ratios(0.08, [100.0, 300.0])
    w = np.array([100.0, 300.0])
    np.testing.assert_allclose(alpha / (2 * w) + beta * w / 2, 0.08, rtol=1e-12)
    # with K_w != K the stiffness share is phi^T K_w phi
    alpha, beta = rayleigh_for_ratios(0.1, [100.0, 300.0], [5e3, 1e5])
    np.testing.assert_allclose((alpha + beta * np.array([5e3, 1e5])) / (2 * w), 0.1, rtol=1e-12)
    for bad in ([100.0, 100.0], [100.0], [-1.0, 10.0]):
        with pytest.raises(ParameterError, match="omega"):
            rayleigh_for_ratios(0.1, bad)
    with pytest.raises(ParameterError, match="zeta"):
        rayleigh_for_ratios(1.5, [10.0, 20.0])
    with pytest.raises(ParameterError, match="negative"):
        rayleigh_for_ratios(0.1, [100.0, 300.0], [1e6, 1e4])


@pytest.mark.parametrize("scheme, steps_per_period, within", [(Newmark, 40, 0.10),
                                                              (Newmark, 20, 0.10)])
def test_pluck_decrement_matches_the_set_ratio(scheme, steps_per_period, within):
    mesh, model, fixed = beam()
    modes = modes_about(model, fixed, mesh.nodes, 3)
    zeta = 0.05
    alpha, beta = rayleigh_for_ratios(zeta, modes.omega[:2], modes.kappa[:2])
    np.testing.assert_allclose(modal_damping_ratios(modes, alpha, beta)[:2], zeta, rtol=1e-9)
    _, model, fixed = beam(alpha, beta)
    tip = mesh.nodes_in(lambda p: p[:, 0] > 40.0 - 1e-9)
    load = np.zeros((mesh.n_nodes, 3))
    load[tip, 1] = -0.5 / tip.size
    x0 = static_equilibrium(model, fixed, external_force=load, x0=mesh.nodes)
    integ = scheme(model, fixed)
    integ.reset(x0)
    dt = 2 * np.pi / modes.omega[0] / steps_per_period
    tip_y = []
    for _ in range(6 * steps_per_period):
        integ.step(dt)
        tip_y.append(integ.x[tip, 1].mean() - mesh.nodes[tip, 1].mean())
    measured = decrement_ratios(tip_y)
    assert measured.size >= 4
    np.testing.assert_allclose(measured, zeta, rtol=within)
    # implicit Euler at the same step damps the first mode more than twice as much
    integ = ImplicitEuler(model, fixed)
    integ.reset(x0)
    euler = []
    for _ in range(3 * steps_per_period):
        integ.step(dt)
        euler.append(integ.x[tip, 1].mean() - mesh.nodes[tip, 1].mean())
    assert np.all(decrement_ratios(euler) > 2.0 * zeta)


def test_the_tripod_rings_at_the_set_ratio():
    from softtripod.simulation.fem_plant import FemPlantConfig
    config = FemPlantConfig(damping_ratio=0.1)
    tripod = config.build_tripod()
    model = tripod.build_model()
    assert (model.rayleigh_mass, model.rayleigh_stiffness) == config.rayleigh()
    x0 = tripod.assembled_pose()
    modes = modes_about(model, tripod.fixed_nodes, x0, 6)
    ratios = modal_damping_ratios(modes, *config.rayleigh())
    np.testing.assert_allclose(ratios[[0, 5]], 0.1, rtol=1e-9)
    # pluck: the top pressed down by 0.2 N and let go; Newmark at 1 ms (20 steps per period)
    push = np.zeros_like(x0)
    push[tripod.top_nodes, 1] = -200.0 / tripod.top_nodes.size
    x = static_equilibrium(model, tripod.fixed_nodes, tripod.fixed_positions(np.zeros(3)),
                           external_force=push, x0=x0)
    integ = Newmark(model, tripod.fixed_nodes)
    integ.reset(x)
    rest = tripod.top_point(x0)[1]
    drop = []
    for _ in range(100):
        integ.step(1e-3)
        drop.append(rest - tripod.top_point(integ.x)[1])
    measured = decrement_ratios(drop)
    assert measured.size >= 3
    np.testing.assert_allclose(measured, 0.1, rtol=0.10)
