import numpy as np
import pytest

from softtripod.identification import estimate_derivatives, savgol_derivatives


def test_savgol_is_exact_on_a_cubic_with_uneven_steps(rng):
    t = np.sort(rng.uniform(0.0, 2.0, 400))
    P = np.column_stack([t ** 3, 2 * t ** 2 - t, np.ones_like(t)])
    D = savgol_derivatives(t, P, window_s=0.1, polyorder=3)
    inner = (t > 0.1) & (t < 1.9)
    np.testing.assert_allclose(D[inner, 1, 0], 3 * t[inner] ** 2, rtol=2e-3, atol=2e-3)
    np.testing.assert_allclose(D[inner, 2, 0], 6 * t[inner], rtol=2e-2, atol=2e-2)
    np.testing.assert_allclose(D[inner, 2, 1], 4.0, atol=2e-2)
    np.testing.assert_allclose(D[:, 1, 2], 0.0, atol=1e-9)


def test_savgol_on_the_record_matches_exact_derivatives(record):
    t, P, P_dot, P_ddot, _ = record
    D = estimate_derivatives(t, P, "savgol", {"window_s": 0.08})
    inner = slice(20, -20)
    assert np.max(np.abs(D[inner, 1] - P_dot[inner])) < 0.01 * np.max(np.abs(P_dot))
    assert np.max(np.abs(D[inner, 2] - P_ddot[inner])) < 0.05 * np.max(np.abs(P_ddot))


def test_bad_arguments():
    t = np.linspace(0, 1, 50)
    P = np.zeros((50, 3))
    with pytest.raises(ValueError, match="'method' parameter of estimate_derivatives"):
        estimate_derivatives(t, P, "spline")
    with pytest.raises(ValueError, match="unknown key 'L'"):
        estimate_derivatives(t, P, "savgol", {"L": 3.0})
    with pytest.raises(ValueError, match="strictly increasing"):
        estimate_derivatives(t[::-1], P, "savgol")
    with pytest.raises(ValueError, match="'polyorder' parameter"):
        savgol_derivatives(t, P, polyorder=1)


@pytest.mark.parametrize("method", ["homd", "high-gain", "hosm"])
def test_causal_differentiators_start_at_the_first_sample_and_converge(method, record):
    t, P, P_dot, P_ddot, _ = record
    D = estimate_derivatives(t, P, method)
    assert D.shape == (t.size, 3, 3)
    np.testing.assert_array_equal(D[0, 0], P[0])
    np.testing.assert_array_equal(D[0, 1:], 0.0)
    late = t > 1.0
    rel_vel = np.sqrt(np.mean((D[late, 1] - P_dot[late]) ** 2)) / P_dot[late].std()
    assert rel_vel < 0.2


def test_hosm_without_noise_identifies_the_static_gain(true_model, record):
    # Two of the three input sines are well below the model's 2 Hz modes, so the record is nearly
    # quasi-static: the static gain -A_p^-1 B is identified, B alone is not (see test_least_squares).
    from softtripod.identification import identify, static_gain

    t, P, _, _, u = record
    result = identify(t, P, u, method="hosm", offset=False)
    assert min(result.r2_train) > 0.95
    G, G_true = static_gain(result.model), static_gain(true_model)
    assert np.linalg.norm(G - G_true) / np.linalg.norm(G_true) < 0.05


def test_differentiator_options_are_checked_by_the_estimation_layer(record):
    from softtripod.errors import ConfigError

    t, P, _, _, _ = record
    with pytest.raises(ConfigError, match="differentiator"):
        estimate_derivatives(t, P, "homd", {"L": 5.0})


def test_order_and_method_keys_are_checked_not_overridden():
    t = np.arange(200) / 120.0
    P = np.column_stack([np.sin(t), np.cos(t), t])
    with pytest.raises(ValueError, match="must have order = 2.*got order = 'two'"):
        estimate_derivatives(t, P, "hosm", {"order": "two"})
    with pytest.raises(ValueError, match="method = 'homd', which conflicts with method = 'hosm'"):
        estimate_derivatives(t, P, "hosm", {"method": "homd"})
    same = estimate_derivatives(t, P, "savgol", {"method": "savgol", "order": 2})
    np.testing.assert_array_equal(same, estimate_derivatives(t, P, "savgol"))


def test_non_increasing_time_is_reported_with_plain_numbers():
    with pytest.raises(ValueError, match=r"got t\[2\] = 0.1 after t\[1\] = 0.1$"):
        estimate_derivatives([0.0, 0.1, 0.1, 0.2], np.zeros((4, 3)), "hosm")
