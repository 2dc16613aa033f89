"""NominalModel (written by the lead in model/nominal.py): presets, validation, TOML round trip."""

import math

import numpy as np
import pytest

from softtripod.errors import ConfigError, NonFiniteError, ShapeError, SingularMatrixError
from softtripod.model.nominal import PAPER_A_P1, PAPER_A_P2, PAPER_B_PER_DEG, NominalModel


def test_paper_preset_maps_ap1_to_velocity_and_converts_b_to_per_rad():
    m = NominalModel.paper()
    np.testing.assert_array_equal(m.A_v, np.asarray(PAPER_A_P1))
    np.testing.assert_array_equal(m.A_p, np.asarray(PAPER_A_P2))
    np.testing.assert_allclose(m.B, np.asarray(PAPER_B_PER_DEG) * 180 / math.pi)
    np.testing.assert_allclose(m.B @ m.B_inv, np.eye(3), atol=1e-12)


def test_paper_preset_is_open_loop_unstable_with_real_parts_up_to_0_81():
    poles = NominalModel.paper().poles()
    assert poles.shape == (6,)
    assert max(poles.real) == pytest.approx(0.81, abs=0.01)


def test_condition_number_is_reported():
    m = NominalModel.paper()
    assert m.condition_number == pytest.approx(np.linalg.cond(m.B))
    assert 1.0 < m.condition_number < 100.0


def test_toml_round_trip_is_exact(tmp_path, rng):
    m = NominalModel(A_v=rng.normal(size=(3, 3)), A_p=rng.normal(size=(3, 3)),
                     B=rng.normal(size=(3, 3)) + 5 * np.eye(3), name="random")
    path = tmp_path / "model.toml"
    m.save(path)
    back = NominalModel.load(path)
    for key in ("A_v", "A_p", "B"):
        np.testing.assert_array_equal(getattr(back, key), getattr(m, key))
    assert back.name == "random"


def test_singular_b_is_rejected():
    B = np.array([[1.0, 2.0, 3.0], [2.0, 4.0, 6.0], [0.0, 1.0, 1.0]])
    with pytest.raises(SingularMatrixError, match="'B' parameter of NominalModel must be invertible"):
        NominalModel(A_v=np.zeros((3, 3)), A_p=np.zeros((3, 3)), B=B)


def test_wrong_shape_and_nan_are_rejected():
    with pytest.raises(ShapeError, match="'A_v' parameter of NominalModel must have shape"):
        NominalModel(A_v=np.zeros((2, 3)), A_p=np.zeros((3, 3)), B=np.eye(3))
    A = np.zeros((3, 3))
    A[1, 1] = np.nan
    with pytest.raises(NonFiniteError, match="'A_p' parameter of NominalModel must be finite"):
        NominalModel(A_v=np.zeros((3, 3)), A_p=A, B=np.eye(3))


def test_broken_model_file_names_the_key(tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text("[model]\nA_v = [[0,0,0],[0,0,0],[0,0,0]]\nA_p = [[0,0,0],[0,0,0],[0,0,0]]\n")
    with pytest.raises(ConfigError, match="model.B"):
        NominalModel.load(path)
    path.write_text("[model]\nA_v = [[0,0,0],[0,0,0],[0,0,0]]\nA_p = [[0,0,0],[0,0,0],[0,0,0]]\n"
                    "B = [[1,0,0],[0,1,0],[0,0,1]]\nextra = 1\n")
    with pytest.raises(ConfigError, match="model.extra"):
        NominalModel.load(path)


def test_acceleration_matches_state_space(rng):
    m = NominalModel.paper()
    P, V, u = rng.normal(size=(3, 5, 3))
    A, Bs = m.state_space()
    x = np.hstack([P, V])
    np.testing.assert_allclose(m.acceleration(P, V, u), (x @ A.T + u @ Bs.T)[:, 3:], atol=1e-12)


def test_affine_offset_round_trips_and_enters_the_prediction(tmp_path, rng):
    d0 = np.array([1.0e3, 2.4e4, -2.0e3])
    m = NominalModel(A_v=-np.eye(3), A_p=-800.0 * np.eye(3), B=300.0 * np.eye(3), name="a", d0=d0)
    assert m.is_affine and not NominalModel.paper().is_affine
    path = tmp_path / "model.toml"
    m.save(path)
    back = NominalModel.load(path)
    np.testing.assert_array_equal(back.d0, d0)
    np.testing.assert_allclose(m.acceleration(np.zeros(3), np.zeros(3), np.zeros(3)), d0)
    # the rest command of P0 = -A_p^-1 d0 is zero; without d0 it is the whole offset
    P0 = -np.linalg.solve(m.A_p, d0)
    np.testing.assert_allclose(m.rest_command(P0), 0.0, atol=1e-12)
    np.testing.assert_allclose(m.with_offset(None).rest_command(P0), d0 / 300.0)
    assert "d0" not in NominalModel.paper().to_dict()["model"]
    with pytest.raises(ShapeError, match="'d0' parameter of NominalModel"):
        NominalModel(A_v=m.A_v, A_p=m.A_p, B=m.B, d0=[1.0, 2.0])
