"""A tiny reproduction plan on the nominal plant (fast), for pipeline tests."""

import pytest

_COMMON = """
[model]
source = "synthetic"

[plant]
kind = "nominal"
internal_dt_s = 0.001

[sensor]
rate_hz = 120.0
latency_s = 0.004166666666666667
noise_mm = 0.02

[controller]
kind = "proposed"
settling_time_s = 0.15

[controller.differentiator]
method = "hosm"
order = 2
L = 20000.0

[run]
duration_s = {duration}
dt_s = 0.004166666666666667
seed = 3
u0_rad = [0.2, 0.2, 0.2]

[metrics]
band_mm = 0.5
transient_s = {transient}
"""

_REFERENCES = {
    "step": '[reference]\nkind = "step"\nrelative = true\nsteps = [{ time_s = 0.1, point_mm = [0.0, 3.0, 0.0] }]\n',
    "hold": '[reference]\nkind = "constant"\nrelative = true\npoint_mm = [0.0, 2.0, 0.0]\n',
    "paper": '[reference]\nkind = "paper"\nrelative = true\noffset_mm = [0.0, 0.0, 0.0]\n'
             'amplitude_mm = [2.0, 2.0, 2.0]\n',
}
_DISTURBANCES = {
    "push": '[[disturbance]]\ntype = "push"\nstart_s = 0.4\nduration_s = 0.2\nforce_mN = [0.0, -20.0, 0.0]\n',
    "mass": '[[disturbance]]\ntype = "mass"\nmass_kg = 0.0005\nstart_s = 0.4\n',
}

_CONTROLLERS = """
[controllers.proposed]
kind = "proposed"
settling_time_s = 0.15
[controllers.proposed.differentiator]
method = "hosm"
order = 2
L = 20000.0

[controllers.proposed_hosm]
kind = "proposed"
settling_time_s = 0.15
[controllers.proposed_hosm.differentiator]
method = "hosm"
order = 2
L = 20000.0

[controllers.proposed_no_compensation]
kind = "proposed_no_compensation"
settling_time_s = 0.15
[controllers.proposed_no_compensation.differentiator]
method = "hosm"
order = 2
L = 20000.0

[controllers.pid]
kind = "pid"
settling_time_s = 0.3

[controllers.smc]
kind = "smc"
settling_time_s = -1.0
"""


def write_plan(directory, controllers=None):
    """Write seven tiny scenario files and a manifest into ``directory``; return the manifest path."""
    kinds = {"step_y": ("step", None, 1.0), "zone1": ("step", None, 1.0), "zone2": ("step", None, 1.0),
             "zone3": ("step", None, 1.0), "push": ("hold", "push", 1.2), "mass": ("hold", "mass", 1.5),
             "tracking": ("paper", None, 2.0)}
    controllers = controllers or ["proposed", "pid"]
    lines = ['description = "tiny"\n', '[identification]\nscenario = "step_y.toml"\nexcitation = "kit"\n'
             'method = "savgol"\ncontroller_model = "identified"\n',
             '[tuning]\nexperiment = "step_y"\nbudget = 3\nseeds = [11, 12]\nbatch_size = 2\n',
             '[evaluation]\nseeds = [1, 2]\n',
             '[quick]\nexcitation_duration_s = 3.0\nbudget = 2\nevaluation_seeds = [4]\n'
             'durations_s = { step_y = 0.8 }\n[quick.controllers]\nstep_y = ["proposed"]\n']
    for name, (ref, dist, duration) in kinds.items():
        text = _COMMON.format(duration=duration, transient=0.3 if ref == "paper" else 0.0)
        text += _REFERENCES[ref] + (_DISTURBANCES[dist] if dist else "")
        (directory / f"{name}.toml").write_text(f'name = "{name}"\n' + text)
        lines.append(f'[experiments.{name}]\nscenario = "{name}.toml"\nfigure = "Fig. x"\n'
                     f'controllers = {controllers!r}\n'.replace("'", '"'))
    path = directory / "reproduce.toml"
    path.write_text("\n".join(lines) + _CONTROLLERS)
    return path


@pytest.fixture
def plan(tmp_path):
    """Path of a tiny manifest (nominal plant) in a temporary directory."""
    return write_plan(tmp_path)


@pytest.fixture
def plan_writer():
    """The function writing a tiny plan: ``plan_writer(directory, controllers=None) -> manifest path``."""
    return write_plan
