"""The element kernels' tangent tensors agree with their directional derivatives and the forces."""

import numpy as np
import pytest

from softtripod.fem import kernels


def _random_deformation(rng, stretch=0.15):
    """A proper deformation gradient: a random rotation times a stretch near the identity."""
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    if np.linalg.det(q) < 0:
        q[:, 0] = -q[:, 0]
    return q @ (np.eye(3) + stretch * rng.normal(size=(3, 3)))


def _inverse_transpose(F):
    return np.ascontiguousarray(np.linalg.inv(F).T)


@pytest.mark.parametrize("seed", range(5))
def test_neo_hookean_tensor_is_the_directional_derivative(seed):
    rng = np.random.default_rng(seed)
    F = _random_deformation(rng)
    Finv_t = _inverse_transpose(F)
    mu, lam = 30.0, 700.0
    C = np.zeros((9, 9))
    kernels.nh_tangent_tensor(F, Finv_t, mu, lam, 1.0, C)
    for _ in range(3):
        dF = rng.normal(size=(3, 3))
        dP = np.empty((3, 3))
        kernels._nh_dstress(F, Finv_t, dF, dP, mu, lam, np.empty((3, 3)))
        np.testing.assert_allclose((C @ dF.ravel()).reshape(3, 3), dP, rtol=1e-12, atol=1e-9)


def test_neo_hookean_tensor_is_the_derivative_of_the_stress():
    rng = np.random.default_rng(7)
    F = _random_deformation(rng)
    mu, lam = 30.0, 700.0
    C = np.zeros((9, 9))
    kernels.nh_tangent_tensor(F, _inverse_transpose(F), mu, lam, 1.0, C)
    h = 1e-6
    for k in range(9):
        E = np.zeros(9)
        E[k] = h
        stresses = []
        for sign in (1.0, -1.0):
            Fk = F + sign * E.reshape(3, 3)
            P = np.empty((3, 3))
            kernels._nh_stress(Fk, _inverse_transpose(Fk), P, mu, lam)
            stresses.append(P.ravel())
        np.testing.assert_allclose(C[:, k], (stresses[0] - stresses[1]) / (2 * h), rtol=1e-6,
                                   atol=1e-4)


@pytest.mark.parametrize("seed", range(5))
def test_warped_tensor_is_the_directional_derivative(seed):
    rng = np.random.default_rng(seed)
    R, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    mu, lam = 30.0, 700.0
    C = np.zeros((9, 9))
    kernels.warped_tangent_tensor(np.ascontiguousarray(R), mu, lam, 2.5, C)
    for _ in range(3):
        dF = rng.normal(size=(3, 3))
        dP = np.empty((3, 3))
        kernels._warped_dstress(np.ascontiguousarray(R), dF, dP, mu, lam, np.empty((3, 3)))
        np.testing.assert_allclose((C @ dF.ravel()).reshape(3, 3), 2.5 * dP, rtol=1e-12,
                                   atol=1e-9)
