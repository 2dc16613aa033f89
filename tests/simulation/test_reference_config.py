"""The [reference] table: one schema for scenario files and robot files, one builder."""

import numpy as np
import pytest

from softtripod.config import from_dict
from softtripod.errors import ConfigError, ParameterError
from softtripod.hardware.config import RobotConfig
from softtripod.simulation.reference_config import ReferenceConfig

P0 = np.array([1.0, 30.0, 2.0])
STEPS = [{"time_s": 1.0, "point_mm": [0.0, 5.0, 0.0]}, {"time_s": 2.0, "point_mm": [0.0, 0.0, 0.0]}]


def test_hold_stays_at_P0():
    ref = ReferenceConfig().build(P0)
    np.testing.assert_allclose(ref.evaluate_many(np.array([0.0, 10.0]))[:, 0], [P0, P0])


def test_steps_start_at_P0_and_relative_ones_are_offsets_from_it():
    absolute = from_dict(ReferenceConfig, {"kind": "step", "steps": STEPS}).build(P0)
    np.testing.assert_allclose(absolute.evaluate(0.5)[0], P0)
    np.testing.assert_allclose(absolute.evaluate(1.5)[0], [0.0, 5.0, 0.0])
    relative = from_dict(ReferenceConfig, {"kind": "step", "relative": True, "steps": STEPS}).build(P0)
    np.testing.assert_allclose(relative.evaluate(0.5)[0], P0)
    np.testing.assert_allclose(relative.evaluate(1.5)[0], P0 + [0.0, 5.0, 0.0])
    given = from_dict(ReferenceConfig, {"kind": "step", "relative": True, "steps": STEPS,
                                        "initial_mm": [0.0, -1.0, 0.0]}).build(P0)
    np.testing.assert_allclose(given.evaluate(0.5)[0], P0 + [0.0, -1.0, 0.0])


def test_constant_and_paper():
    const = from_dict(ReferenceConfig, {"kind": "constant", "relative": True,
                                        "point_mm": [0.0, -5.0, 0.0]}).build(P0)
    np.testing.assert_allclose(const.evaluate(3.0)[0], P0 + [0.0, -5.0, 0.0])
    paper = from_dict(ReferenceConfig, {"kind": "paper", "offset_mm": [0.0, 30.0, 0.0]}).build(P0)
    np.testing.assert_allclose(paper.evaluate(0.0)[0], [0.0, 40.0, 0.0])   # offset + 10 cos(0) on y


@pytest.mark.parametrize("uses, table", [
    (False, {"kind": "constant", "point_mm": [0.0, 1.0, 0.0]}),
    (False, {"kind": "step", "steps": STEPS, "initial_mm": [0.0, 0.0, 0.0]}),
    (True, {"kind": "step", "steps": STEPS}),
    (True, {"kind": "hold"}),
    (True, {"kind": "paper", "relative": True}),
])
def test_uses_initial_position_says_when_P0_matters(uses, table):
    config = from_dict(ReferenceConfig, table)
    assert config.uses_initial_position is uses
    if not uses:
        t = np.linspace(0.0, 3.0, 7)
        np.testing.assert_allclose(config.build(P0).evaluate_many(t), config.build(-P0).evaluate_many(t))


def test_the_robot_file_reads_the_same_table():
    robot = from_dict(RobotConfig, {"controller": {"kind": "pid"},
                                    "reference": {"kind": "step", "steps": STEPS}})
    assert robot.reference == from_dict(ReferenceConfig, {"kind": "step", "steps": STEPS})


@pytest.mark.parametrize("table, match", [
    ({"kind": "steps", "steps": [[1.0, 0.0, 33.0, 0.0]]}, r"'reference\.kind' must be one of"),
    ({"kind": "step", "steps": [[1.0, 0.0, 33.0, 0.0]]}, r"'reference\.steps\[0\]' must be a table"),
    ({"kind": "step"}, r"needs at least one entry in 'steps'"),
    ({"kind": "hold", "point_mm": [0.0, 0.0, 0.0]}, r"'point_mm' does not apply to kind = 'hold'"),
    ({"kind": "constant"}, r"needs 'point_mm'"),
    ({"kind": "step", "steps": STEPS[::-1]}, r"increasing times"),
])
def test_bad_tables_name_the_key(table, match):
    with pytest.raises(ConfigError, match=match):
        from_dict(ReferenceConfig, table, "reference")


def test_direct_construction_checks_the_kind():
    with pytest.raises(ParameterError, match="'kind' must be one of"):
        ReferenceConfig(kind="spiral")


def test_arrays_are_accepted_when_built_from_python():
    config = ReferenceConfig(kind="constant", point_mm=np.array([0.0, 1.0, 0.0]))
    np.testing.assert_allclose(config.build(P0).evaluate(0.0)[0], [0.0, 1.0, 0.0])
    with pytest.raises(ParameterError, match="'offset_mm' does not apply to kind = 'constant'"):
        ReferenceConfig(kind="constant", point_mm=(0.0, 1.0, 0.0), offset_mm=np.zeros(3))
