"""The FEM plant's opt-in physics keys: nodal-pressure elements and contact with the servo parts."""

import numpy as np
import pytest

from softtripod.errors import ConfigError, ParameterError
from softtripod.simulation.fem_plant import FemPlantConfig, FemTripodPlant, build_fem_plant


def test_physics_keys_from_a_scenario_table():
    plant = build_fem_plant({"kind": "fem", "formulation": "nodal-pressure", "poisson": 0.499,
                             "contact": True, "friction": 0.3,
                             "contact_stiffness_mN_mm": 3000.0}, ())
    c = plant.config
    assert (c.formulation, c.poisson, c.contact, c.friction) == ("nodal-pressure", 0.499, True, 0.3)
    assert plant.tripod.formulation == "nodal-pressure" and plant.tripod.contact
    assert plant.tripod.contact_stiffness_mN_mm == 3000.0
    defaults = FemPlantConfig()
    assert (defaults.formulation, defaults.contact) == ("standard", False)
    with pytest.raises(ConfigError, match="'plant.formulation' must be one of"):
        build_fem_plant({"formulation": "mixed"}, ())
    with pytest.raises(ParameterError, match="'friction' parameter"):
        FemPlantConfig(friction=-0.1)
    with pytest.raises(ParameterError, match="'contact_stiffness_mN_mm' parameter"):
        FemPlantConfig(contact_stiffness_mN_mm=0.0)


def test_contact_changes_nothing_where_nothing_touches():
    """About the rest pose nothing touches: with contact the plant gives the same P, bit for bit."""
    plain, touching = FemTripodPlant(), FemTripodPlant(FemPlantConfig(contact=True))
    assert np.array_equal(plain.reset(), touching.reset())
    for k in range(5):
        u = np.radians([3.0, -2.0, 1.0]) * (k + 1) / 5
        assert np.array_equal(plain.step(u, 0.01), touching.step(u, 0.01))
    assert touching.model.contact.max_depth_mm == 0.0


def test_the_reduced_model_refuses_the_new_physics():
    from softtripod.fem.reduction import ReducedTripodModel
    from softtripod.fem.tripod import Tripod
    tripod = Tripod(formulation="nodal-pressure")
    n = tripod.n_nodes
    with pytest.raises(ConfigError, match="standard formulation without contact"):
        ReducedTripodModel(tripod, np.zeros((n, 3, 2)), tripod.rest_positions, np.arange(3),
                           np.ones(3))
