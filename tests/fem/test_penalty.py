"""Penalty contact with regularised friction: reactions, friction law, the kit's extreme poses."""

import numpy as np
import pytest

from softtripod.fem.integrators import ImplicitEuler, static_equilibrium
from softtripod.fem.materials import NeoHookean
from softtripod.fem.mesh import box_mesh
from softtripod.fem.model import FemModel
from softtripod.fem.penalty import DEFAULT_SLIP_VELOCITY_MM_S, PenaltyContact, surface_points


def _block_on_plane(divisions, friction=0.0):
    mesh = box_mesh((10.0, 5.0, 10.0), divisions, origin=(-5.0, 0.0, -5.0))
    model = FemModel(mesh, NeoHookean(250.0, 0.3), density_kg_mm3=1e-6, rayleigh_stiffness=0.0)
    faces = mesh.boundary_faces()
    bottom = faces[(mesh.nodes[faces][:, :, 1] < 1e-9).all(axis=1)]
    nodes, weights = surface_points(bottom, np.unique(bottom))
    contact = PenaltyContact(nodes, weights, 2000.0, friction=friction)
    contact.set_boxes([[0.0, 0.0, 0.0]], [np.eye(3)], [[-1e3, -50.0, -1e3]], [[1e3, 0.0, 1e3]])
    model.contact = contact
    return mesh, model, contact


def test_block_pressed_on_a_plane_balances_the_load():
    """The top face pushed 0.5 mm down: the plane's reaction = the press's force + the weight."""
    mesh, model, contact = _block_on_plane((4, 2, 4))
    top = np.flatnonzero(mesh.nodes[:, 1] > 5.0 - 1e-9)
    pressed = mesh.nodes[top] - [0.0, 0.5, 0.0]
    x = static_equilibrium(model, top, pressed, x0=mesh.nodes)
    model.contact = None
    elastic = model.internal_force(x)
    model.contact = contact
    contact.add_forces(x, np.zeros_like(x))
    free = np.setdiff1d(np.arange(mesh.n_nodes), top)
    # the press pushes the body down with elastic[top] (mN); the plane carries it and the weight
    # of the free nodes (the press carries its own nodes' weight)
    expected = -elastic[top].sum(axis=0)[1] - model.gravity_force()[free].sum(axis=0)[1]
    assert contact.reaction[1] > 1000.0
    assert contact.reaction[1] == pytest.approx(expected, rel=0.01)
    assert np.abs(contact.reaction[[0, 2]]).max() < 1e-6 * contact.reaction[1]
    # penetration of the order of the load per point over k (a few hundredths of a mm)
    assert 0.0 < contact.max_depth_mm < 0.1


def test_static_friction_holds_and_creeps_at_the_regularised_rate():
    """A block under gravity pushed sideways by half mu N: friction balances the push, and the
    block creeps at the regularised law's speed eps r / sqrt(1 - r^2), r = 0.5."""
    mesh, model, contact = _block_on_plane((2, 1, 2), friction=0.5)
    weight = model.total_mass() * 9810.0
    top = np.flatnonzero(mesh.nodes[:, 1] > 5.0 - 1e-9)
    push = np.zeros((mesh.n_nodes, 3))
    push[top, 0] = 0.25 * weight / top.size
    integ = ImplicitEuler(model, [])
    integ.reset(mesh.nodes.copy())
    for _ in range(50):  # settle on the plane
        integ.step(1e-3)
    for _ in range(100):
        integ.step(1e-3, external_force=push)
    # the undamped block rings on its penalty springs: the instantaneous reaction holds m a_y too
    assert contact.reaction[1] == pytest.approx(weight, rel=0.01)
    assert contact.reaction[0] == pytest.approx(-0.25 * weight, rel=0.01)
    creep = integ.v[:, 0].mean()
    assert creep == pytest.approx(DEFAULT_SLIP_VELOCITY_MM_S * 0.5 / np.sqrt(0.75), rel=0.02)
    assert not contact._in_step  # friction is off outside the step


def test_bad_contact_input_is_refused():
    from softtripod.errors import ShapeError
    with pytest.raises(ShapeError):
        PenaltyContact(np.zeros((2, 2), int), np.ones((2, 2)), 1.0)
    with pytest.raises(ShapeError):
        PenaltyContact(np.zeros((1, 3), int), [[0.5, 0.0, 0.0]], 1.0)
    c = PenaltyContact(np.zeros((1, 3), int), [[1.0, 0.0, 0.0]], 1.0)
    with pytest.raises(ShapeError):
        c.set_boxes([[0, 0, 0]], [np.eye(3)], [[0, 0, 0]], [[1, -1, 1]])


@pytest.mark.slow
def test_kit_with_contact_keeps_out_of_the_servo_parts_at_extreme_poses():
    """Medium mesh (its legs reach the servos; the coarse mesh's never do): an arm pair at the
    lower limit, the third high, where without contact the leg sinks 2.75 mm into its servo."""
    from softtripod.fem.contact import clearance
    from softtripod.fem.tripod import Tripod
    from softtripod.model.angles import U_MIN_RAD
    u = np.array([U_MIN_RAD, U_MIN_RAD, np.radians(67.0)])
    tripod = Tripod(level="medium", contact=True)
    x = tripod.static_pose(u)
    c = clearance(tripod, x, u)
    assert min(c.servo_body_mm, c.servo_arm_mm, c.clamp_jaws_mm, c.base_mm) > -0.5


@pytest.mark.slow
def test_nearly_incompressible_coarse_kit_rests_on_its_servos_at_the_lower_corner():
    """Coarse mesh, nodal-pressure elements, nu = 0.499, all arms at the lower limit: without
    contact the legs sink 0.40 mm into the mounting plates, with it at most 0.5 mm (0.09)."""
    from softtripod.fem.contact import clearance
    from softtripod.fem.tripod import Tripod
    from softtripod.model.angles import U_MIN_RAD
    u = np.full(3, U_MIN_RAD)
    tripod = Tripod(level="coarse", poisson=0.499, formulation="nodal-pressure", contact=True)
    x = tripod.static_pose(u)
    c = clearance(tripod, x, u)
    assert min(c.servo_body_mm, c.servo_arm_mm, c.clamp_jaws_mm, c.base_mm) > -0.5
    assert c.servo_body_mm < 0.5  # it does rest on them


def test_sliding_friction_is_coulomb():
    """Pushed with 1.5 mu N (below tipping), the block slides at (F - mu N) / m."""
    mesh, model, contact = _block_on_plane((2, 1, 2), friction=0.5)
    mass = model.total_mass()
    weight = mass * 9810.0
    top = np.flatnonzero(mesh.nodes[:, 1] > 5.0 - 1e-9)
    push = np.zeros((mesh.n_nodes, 3))
    push[top, 0] = 0.75 * weight / top.size
    integ = ImplicitEuler(model, [])
    integ.reset(mesh.nodes.copy())
    for _ in range(50):
        integ.step(1e-3)
    v0 = integ.v[:, 0].mean()
    for _ in range(100):
        integ.step(1e-3, external_force=push)
    acceleration = (integ.v[:, 0].mean() - v0) / 0.1
    assert contact.reaction[0] == pytest.approx(-0.5 * contact.reaction[1], rel=0.01)
    assert acceleration == pytest.approx(0.25 * weight / mass, rel=0.02)
