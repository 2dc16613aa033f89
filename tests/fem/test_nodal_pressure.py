"""The nodal-pressure (ANP) formulation: exact derivatives, no locking, the tripod's volume."""

import gmsh
import numpy as np
import pytest

from softtripod.errors import ConfigError, ParameterError
from softtripod.fem.integrators import static_equilibrium
from softtripod.fem.materials import Corotational, NeoHookean
from softtripod.fem.mesh import TetMesh, box_mesh
from softtripod.fem.model import FemModel


@pytest.fixture(scope="module")
def block():
    return box_mesh((4.0, 3.0, 2.0), (4, 3, 2))


@pytest.mark.parametrize("law", [NeoHookean, Corotational])
def test_force_and_tangent_are_the_energy_derivatives(block, law):
    rng = np.random.default_rng(3)
    model = FemModel(block, law(250.0, 0.49), formulation="nodal-pressure")
    x = block.nodes + 0.05 * rng.standard_normal(block.nodes.shape)
    f = model.internal_force(x)
    h = 1e-6
    grad = np.zeros_like(x)
    K = model.tangent_stiffness(x).toarray()
    K_fd = np.zeros_like(K)
    for j in range(x.size):
        xp, xm = x.copy().reshape(-1), x.copy().reshape(-1)
        xp[j] += h
        xm[j] -= h
        grad.reshape(-1)[j] = (model.strain_energy(xp.reshape(-1, 3))
                               - model.strain_energy(xm.reshape(-1, 3))) / (2 * h)
        K_fd[:, j] = (model.internal_force(xp.reshape(-1, 3))
                      - model.internal_force(xm.reshape(-1, 3))).reshape(-1) / (2 * h)
    assert np.abs(grad - f).max() < 1e-7 * np.abs(f).max()
    assert np.abs(K - K_fd).max() < 1e-7 * np.abs(K).max()
    assert np.abs(K - K.T).max() < 1e-12 * np.abs(K).max()
    # the Newton matrix's version is positive semi-definite
    assert np.linalg.eigvalsh(model.projected_stiffness(x).toarray()).min() > -1e-9 * np.abs(K).max()


def test_homogeneous_deformation_is_the_standard_law(block):
    """Every node sees the same J: the Neo-Hookean energy and forces are unchanged (patch test)."""
    A = np.eye(3) + 0.02 * np.random.default_rng(4).standard_normal((3, 3))
    x = block.nodes @ A.T
    anp = FemModel(block, NeoHookean(250.0, 0.4999), formulation="nodal-pressure")
    std = FemModel(block, NeoHookean(250.0, 0.4999))
    assert anp.strain_energy(x) == pytest.approx(std.strain_energy(x), rel=1e-10)
    scale = np.abs(std.internal_force(x)).max()
    assert np.abs(anp.internal_force(x) - std.internal_force(x)).max() < 1e-9 * scale


def test_formulation_is_checked(block):
    with pytest.raises(ParameterError, match="formulation"):
        FemModel(block, formulation="mixed")
    from softtripod.fem.tripod import Tripod
    with pytest.raises(ConfigError, match="formulation"):
        Tripod(formulation="f-bar")


def _hollow_sphere(a, b, h):
    gmsh.initialize()
    try:
        gmsh.option.setNumber("General.Terminal", 0)
        gmsh.model.add("sphere")
        outer = gmsh.model.occ.addSphere(0, 0, 0, b)
        inner = gmsh.model.occ.addSphere(0, 0, 0, a)
        gmsh.model.occ.cut([(3, outer)], [(3, inner)])
        gmsh.model.occ.synchronize()
        gmsh.option.setNumber("Mesh.MeshSizeMin", h)
        gmsh.option.setNumber("Mesh.MeshSizeMax", h)
        gmsh.option.setNumber("Mesh.RandomSeed", 1.0)
        gmsh.model.mesh.generate(3)
        tags, coords, _ = gmsh.model.mesh.getNodes()
        _, conn = gmsh.model.mesh.getElementsByType(4)
    finally:
        gmsh.finalize()
    index = np.full(int(tags.max()) + 1, -1)
    index[tags.astype(int)] = np.arange(tags.size)
    tets = index[conn.astype(int)].reshape(-1, 4)
    used = np.unique(tets)
    remap = np.full(tags.size, -1)
    remap[used] = np.arange(used.size)
    return TetMesh(coords.reshape(-1, 3)[used], remap[tets])


def _lame_sphere(a, b, ua, E, nu):
    """Linear elasticity, hollow sphere, u(a) = ua, free outer face: (energy uJ, u(b) mm)."""
    mu, lam = E / (2 * (1 + nu)), E * nu / ((1 + nu) * (1 - 2 * nu))
    B = ua / (4 * mu / ((3 * lam + 2 * mu) * b ** 3) * a + 1 / a ** 2)
    A = 4 * mu * B / ((3 * lam + 2 * mu) * b ** 3)
    pressure = 4 * mu * B * (1 / a ** 3 - 1 / b ** 3)
    return 0.5 * pressure * 4 * np.pi * a ** 2 * ua, A * b + B / b ** 2


@pytest.mark.slow
def test_hollow_sphere_near_incompressible_against_lame():
    """Inner face (r = 5 mm) pushed out by 0.01 mm, nu = 0.4999, against Lame's solution.

    Standard tetrahedra lock (energy ~100 x Lame's); the nodal-pressure ones converge: the
    outer face's displacement within 2 % on both meshes, the energy (the reaction) 2.4 x Lame's
    at h = 2 mm and 1.25 x at h = 1.25 mm (the standard formulation at nu = 0.3: 1.26 and 1.08).
    """
    a, b, ua, E, nu = 5.0, 10.0, 0.01, 250.0, 0.4999
    energy_exact, ub_exact = _lame_sphere(a, b, ua, E, nu)
    errors = []
    for h in (2.0, 1.25):
        mesh = _hollow_sphere(a, b, h)
        r = np.linalg.norm(mesh.nodes, axis=1)
        inner, outer = np.flatnonzero(r < a * (1 + 1e-6)), np.flatnonzero(r > b * (1 - 1e-6))
        start = mesh.nodes * (1 + ua * a ** 2 / r ** 3)[:, None]
        result = {}
        for formulation in ("standard", "nodal-pressure"):
            model = FemModel(mesh, NeoHookean(E, nu), gravity_mm_s2=(0, 0, 0),
                             formulation=formulation)
            x = static_equilibrium(model, inner, mesh.nodes[inner] * (1 + ua / a), x0=start)
            ub = np.linalg.norm(x[outer], axis=1).mean() - b
            result[formulation] = (model.strain_energy(x) / energy_exact, ub / ub_exact)
        assert result["standard"][0] > 50.0  # locked
        assert abs(result["nodal-pressure"][1] - 1.0) < 0.05
        errors.append(result["nodal-pressure"][0] - 1.0)
    assert errors[1] < 0.3
    assert errors[0] / errors[1] > 3.0  # converges (faster than h^2 here)


@pytest.mark.slow
def test_tripod_keeps_its_volume_at_rest():
    """nu = 0.499 nodal-pressure tripod, coarse: every node's volume and the folds' within 3 %.

    With the standard elements and nu = 0.45 the most compressed element of the folds keeps
    76 % of its volume (medium; 81.5 % coarse).
    """
    from softtripod.fem.tripod import Tripod
    tripod = Tripod(level="coarse", poisson=0.499, formulation="nodal-pressure")
    x = tripod.assembled_pose()
    model = tripod.build_model()
    mesh = tripod.mesh.tet_mesh()
    silicone = tripod.mesh.region == 0
    ratios = model.nodal_volume_ratios(x)[np.unique(mesh.tets[silicone])]
    assert np.abs(ratios - 1.0).max() < 0.03
    centroids = mesh.nodes[mesh.tets].mean(axis=1)
    fold = silicone & (np.hypot(centroids[:, 0], centroids[:, 2]) >= 35.0)
    assert abs(mesh.volumes(x)[fold].sum() / mesh.volumes()[fold].sum() - 1.0) < 0.03
    assert abs(mesh.volumes(x)[silicone].sum() / mesh.volumes()[silicone].sum() - 1.0) < 0.01
