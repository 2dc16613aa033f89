"""The FEM plants of one process share their tripod (mesh, regions) per mesh level and material."""

from softtripod.simulation.fem_plant import FemPlantConfig, build_fem_plant, shared_tripod


def test_plants_with_one_material_share_a_tripod_and_others_do_not():
    a = build_fem_plant({"kind": "fem", "mesh": "coarse", "internal_dt_s": 0.005})
    b = build_fem_plant({"kind": "fem", "mesh": "coarse"})
    assert a.tripod is b.tripod is shared_tripod(FemPlantConfig())
    stiffer = build_fem_plant({"kind": "fem", "mesh": "coarse", "young_kPa": 325.0})
    assert stiffer.tripod is not a.tripod and stiffer.tripod.young_kPa == 325.0
    assert stiffer.tripod.mesh.n_nodes == a.tripod.mesh.n_nodes
    # a shared tripod is not changed by a plant's reset: two plants reach the same rest P
    assert (a.reset() == b.reset()).all()
