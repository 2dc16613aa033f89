"""The private kernels: Ackermann basis and the eigenvalue mapping of the exact scheme."""

import numpy as np
from scipy.linalg import expm

from softtripod.estimation import HighGainDifferentiator
from softtripod.estimation.kernels import ackermann_basis, pack_parameters
from softtripod.estimation.gains import gain_polynomial_roots


def _phi(order, tau):
    return expm(np.diag(np.ones(order), 1) * tau)


def test_ackermann_basis_places_any_monic_polynomial(rng):
    for order in (1, 2, 4):
        size = order + 1
        basis = ackermann_basis(order)
        for tau in (0.003, 0.1, 2.0):
            wanted = rng.uniform(-0.9, 0.9, size)
            q = np.poly(wanted - 1.0)[::-1]  # q(1 + x) = prod (x - (mu_j - 1)), low order first
            p = (q @ basis) / tau ** np.arange(size)
            c = np.eye(size)[0]
            placed = np.linalg.eigvals(_phi(order, tau) - np.outer(p, c))
            np.testing.assert_allclose(np.sort(placed.real), np.sort(wanted), atol=1e-7)


def test_exact_scheme_error_map_has_eigenvalues_exp_s_tau():
    # For the linear (high-gain) case one step maps the error by Phi - p c^T: probe it column by
    # column with a zero signal and compare its characteristic polynomial with the one whose roots
    # are exp(tau * s_j), s_j the continuous error poles (here -1, -2, -3 over epsilon).
    tau, eps = 0.02, 0.01
    d = HighGainDifferentiator(order=2, epsilon=eps, lambdas=(6.0, 11.0, 6.0), scheme="exact",
                               dt=tau)
    columns = []
    for j in range(3):
        start = np.eye(3)[j]
        d.reset([start[0]], derivatives=start[1:, None])
        d.kernel()[1]["prev"] = 0.0  # the held sample: zero signal
        columns.append(d.step([0.0])[:, 0])
    error_map = np.array(columns).T
    want = np.poly(np.exp(tau * np.array([-1.0, -2.0, -3.0]) / eps))
    np.testing.assert_allclose(np.poly(error_map), want, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(np.sort(np.linalg.eigvals(error_map).real),
                               np.sort(np.exp(tau * np.array([-1.0, -2.0, -3.0]) / eps)),
                               rtol=1e-6)


def test_parameters_pair_conjugate_roots():
    gains = np.array([2.0, 2.12, 1.1])
    prm = pack_parameters(gains, 2 / 3, gain_polynomial_roots(gains), "exact")[0]
    assert sorted(prm["root_kind"][:3].tolist()) == [0.0, 1.0, 2.0]
    assert prm["levant"]  # the last exponent is zero: set-valued sign term


def test_backward_difference_map_turns_backward_differences_into_derivatives(rng):
    # for a polynomial of degree <= n, z_j = nabla^j y_k / tau^j and M z gives y^(i)(t_k) exactly
    from softtripod.estimation.kernels import backward_difference_map

    order, tau = 3, 0.1
    coef = rng.standard_normal(order + 1)
    poly = np.polynomial.Polynomial(coef)
    t_k = 1.3
    samples = poly(t_k - tau * np.arange(order + 1))  # y_k, y_(k-1), ...
    diffs = []
    row = samples.copy()
    for j in range(order + 1):
        diffs.append(row[0] / tau ** j)
        row = row[:-1] - row[1:]
    derivs = [poly.deriv(i)(t_k) if i else poly(t_k) for i in range(order + 1)]
    np.testing.assert_allclose(backward_difference_map(order, tau) @ np.array(diffs), derivs,
                               rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(backward_difference_map(2), [[1, 0, 0], [0, 1, 0.5], [0, 0, 1]])


def test_implicit_reset_shows_the_given_derivatives():
    from softtripod.estimation import LevantDifferentiator

    d = LevantDifferentiator(order=2, L=5.0, scheme="implicit", dt=0.01)
    shown = d.reset([1.0, 2.0], derivatives=[[3.0, 4.0], [5.0, 6.0]])
    np.testing.assert_allclose(shown, [[1, 2], [3, 4], [5, 6]], atol=1e-12)
    np.testing.assert_allclose(d.estimates, shown, atol=0)
