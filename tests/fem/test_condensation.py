"""Tests of the Guyan condensation of the FEM tripod onto P (softtripod.fem.condensation)."""

import numpy as np
import pytest
import scipy.sparse.linalg as spla

from softtripod.errors import ShapeError
from softtripod.fem.condensation import DEFAULT_OPERATING_POINT_RAD, condense, condense_details
from softtripod.fem.integrators import free_dofs, static_equilibrium
from softtripod.fem.tripod import Tripod
from softtripod.model.nominal import NominalModel
from softtripod.simulation.fem_plant import FemTripodPlant

U0 = np.zeros(3)                        # the kit's rest pose (P_y about 32.7 mm, coarse)


@pytest.fixture(scope="module")
def tripod(tmp_path_factory):
    mp = pytest.MonkeyPatch()
    mp.setenv("SOFTTRIPOD_CACHE", str(tmp_path_factory.getbasetemp() / "meshes"))
    try:
        yield Tripod(level="coarse")
    finally:
        mp.undo()


@pytest.fixture(scope="module")
def details(tripod):
    return condense_details(tripod, U0)


def test_result_is_a_nominal_model_with_invertible_B(details):
    model = details.model
    assert isinstance(model, NominalModel) and model.name == "fem-condensed"
    assert model.condition_number < 100.0
    # the condensed tripod is stable and damped: every pole in the left half-plane
    assert np.all(model.poles().real < 0.0)
    np.testing.assert_allclose(details.mass, details.mass.T, atol=1e-12)
    assert np.all(np.linalg.eigvalsh(details.stiffness) > 0.0)
    # the masses seen by P are fractions of the 32 g part
    assert np.all((np.diag(details.mass) > 0.001) & (np.diag(details.mass) < 0.032))
    np.testing.assert_allclose(details.offset, -(model.A_p @ details.P0 + model.B @ U0))


def test_static_gain_matches_the_nonlinear_fem(tripod, details):
    model = tripod.build_model()
    h = 2e-3
    for i in range(3):
        du = np.zeros(3)
        du[i] = h
        plus = static_equilibrium(model, tripod.fixed_nodes, tripod.fixed_positions(U0 + du),
                                  x0=details.x0)
        minus = static_equilibrium(model, tripod.fixed_nodes, tripod.fixed_positions(U0 - du),
                                   x0=details.x0)
        fd = (tripod.top_point(plus) - tripod.top_point(minus)) / (2 * h)
        # the condensed gain is the tangent of the static map
        np.testing.assert_allclose(details.static_gain[:, i], fd, atol=1e-4 * np.abs(fd).max())
    # and the nominal model's equilibrium reproduces it: -A_p^-1 B = S
    m = details.model
    np.testing.assert_allclose(-np.linalg.solve(m.A_p, m.B), details.static_gain, rtol=1e-8,
                               atol=1e-8)


def test_guyan_frequencies_bound_the_fem_ones_from_above(tripod, details):
    model = tripod.build_model()
    free = free_dofs(model.n_nodes, tripod.fixed_nodes)
    K = model.tangent_stiffness(details.x0)[free][:, free].tocsc()
    M = model.mass_matrix()[free][:, free].tocsc()
    lam = np.sort(spla.eigsh(K, k=3, M=M, sigma=0, which="LM", return_eigenvectors=False))
    fem_hz = np.sqrt(lam) / (2 * np.pi)
    guyan_hz = details.natural_frequencies_hz()
    assert np.all(guyan_hz >= fem_hz * (1 - 1e-9))   # Rayleigh-Ritz
    assert guyan_hz[0] < 1.15 * fem_hz[0]             # the first (vertical) mode is close


def test_small_step_settles_where_the_condensed_model_says(tmp_path, monkeypatch):
    monkeypatch.setenv("SOFTTRIPOD_CACHE", str(tmp_path))
    plant = FemTripodPlant()
    model = condense(plant, U0)
    P0 = plant.reset(U0)
    du = np.radians([3.0, 0.0, 0.0])
    for _ in range(40):
        P = plant.step(U0 + du, 0.01)
    predicted = -np.linalg.solve(model.A_p, model.B @ du)
    np.testing.assert_allclose(P - P0, predicted, atol=0.05 * np.abs(predicted).max())
    assert plant.time == pytest.approx(0.4)


def test_default_operating_point_is_the_working_point(tripod, details):
    np.testing.assert_allclose(DEFAULT_OPERATING_POINT_RAD, U0)
    default = condense_details(tripod)
    np.testing.assert_allclose(default.u0, U0)
    np.testing.assert_allclose(default.static_gain, details.static_gain, rtol=1e-9)
    assert 30.0 < default.P0[1] < 36.0                    # the rest pose's height
    # u > 0 lifts each arm tip and raises P: about 0.13 mm per degree per arm (dP_y/du_i > 0)
    assert np.all(0.1 < np.radians(1.0) * default.static_gain[1])
    assert np.all(np.radians(1.0) * default.static_gain[1] < 0.2)


def test_bad_inputs(tripod):
    with pytest.raises(TypeError, match="'plant_or_tripod' parameter of condense"):
        condense("tripod")
    with pytest.raises(ShapeError, match="'u0' parameter of condense must have shape"):
        condense(tripod, [0.0, 0.0])
