"""Numbers quoted in the comments of shipped scenarios match what the package computes."""

import re

import numpy as np
import pytest

from softtripod import scenarios


def test_step_y_quotes_the_rest_point_of_its_own_plant():
    from softtripod.experiments.scenario import load_scenario

    path = scenarios.path("paper/step_y.toml")
    quoted = re.search(r"P0 about\s*#?\s*\(0, ([0-9.]+), 0\) mm", path.read_text())
    assert quoted, "the comment no longer quotes P0"
    plant = load_scenario(path).build_plant()
    P0 = plant.reset(np.zeros(3))
    assert P0 == pytest.approx([0.0, float(quoted.group(1)), 0.0], abs=0.06)
