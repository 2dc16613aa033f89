"""Tests of ``softtripod render`` and of softtripod.viz.render."""

import numpy as np
import pytest
from PIL import Image

from softtripod.cli.main import main
from softtripod.errors import ConfigError, ShapeError
from softtripod.fem.tripod import Tripod
from softtripod.identification.logs import write_log
from softtripod.simulation.fem_plant import FemTripodPlant
from softtripod.viz.render import Pose, animate_poses, render_pose, replay_angles


@pytest.fixture(autouse=True)
def cache(tmp_path_factory, monkeypatch):
    monkeypatch.setenv("SOFTTRIPOD_CACHE", str(tmp_path_factory.getbasetemp() / "meshes"))


def _log(path, duration_s=0.3):
    t = np.arange(0.0, duration_s, 1.0 / 120.0)
    u = np.radians(np.column_stack([20 + 10 * np.sin(2 * np.pi * 2 * t), np.full(t.size, 20.0),
                                    np.full(t.size, 20.0)]))
    write_log(path, t, np.zeros((t.size, 3)), u)
    return t, u


def test_static_pose_png(tmp_path, capsys):
    out = tmp_path / "pose.png"
    assert main(["render", "--angles-deg", "20", "5", "5", "--out", str(out)]) == 0
    assert f"wrote {out}" in capsys.readouterr().out
    with Image.open(out) as img:
        assert img.format == "PNG" and img.size == (600, 500)
        pixels = np.asarray(img.convert("RGB"), dtype=float)
    # the silicone (blue) and the clamps (orange) are drawn
    blue = (pixels[..., 2] > pixels[..., 0] + 40) & (pixels[..., 2] > 120)
    orange = (pixels[..., 0] > pixels[..., 2] + 80) & (pixels[..., 0] > 150)
    assert blue.mean() > 0.01 and orange.mean() > 0.001


def test_log_replay_gif_and_picture(tmp_path):
    log = tmp_path / "log.csv"
    _log(log)
    gif = tmp_path / "run.gif"
    assert main(["render", "--log", str(log), "--out", str(gif), "--fps", "10"]) == 0
    with Image.open(gif) as img:
        assert img.format == "GIF" and img.n_frames == 3      # 0.3 s at 10 frames per second
    png = tmp_path / "mid.png"
    assert main(["render", "--log", str(log), "--out", str(png), "--time", "0.1"]) == 0
    assert png.stat().st_size > 10_000


def test_default_pose_is_the_rest_pose(tmp_path):
    import argparse

    from softtripod.cli.render import add_parser
    sub = argparse.ArgumentParser().add_subparsers()
    args = add_parser(sub).parse_args(["--out", str(tmp_path / "default.png")])
    assert args.angles_deg == [0.0, 0.0, 0.0]             # the kit's rest pose (model.angles)
    assert main(["render", "--out", str(tmp_path / "default.png")]) == 0
    assert (tmp_path / "default.png").stat().st_size > 10_000


def test_step_animation(tmp_path):
    gif = tmp_path / "step.gif"
    assert main(["render", "--angles-deg", "20", "20", "20", "--out", str(gif), "--fps", "10",
                 "--duration", "0.2"]) == 0
    with Image.open(gif) as img:
        assert img.n_frames == 3


def test_replay_matches_stepping_the_plant():
    t = np.linspace(0.0, 0.2, 21)
    u = np.radians(np.column_stack([np.linspace(10, 30, 21), np.full(21, 10.0), np.full(21, 10.0)]))
    plant = FemTripodPlant()
    poses = replay_angles(plant, t, u, fps=20.0)
    assert [round(p.t, 3) for p in poses] == [0.0, 0.05, 0.1, 0.15, 0.2]
    other = FemTripodPlant()
    other.reset(u[0])
    for k in range(1, 21):
        other.step(u[k], 0.01)
    # equal up to the Newton tolerance (1e-6 mm per step)
    np.testing.assert_allclose(poses[-1].x, other.snapshot(), atol=1e-4)


def test_errors(tmp_path, capsys):
    assert main(["render", "--out", str(tmp_path / "x.txt")]) == 1
    assert "--out must end in one of" in capsys.readouterr().err
    assert main(["render", "--log", str(tmp_path / "missing.csv"), "--out",
                 str(tmp_path / "a.gif")]) == 1
    assert "no such file" in capsys.readouterr().err
    tripod = Tripod()
    x = tripod.rest_positions
    with pytest.raises(ConfigError, match="'out' parameter of render_pose must end in"):
        render_pose(tripod, x, np.zeros(3), tmp_path / "a.gif")
    with pytest.raises(ConfigError, match="'poses' parameter of animate_poses"):
        animate_poses(tripod, [], tmp_path / "a.gif")
    with pytest.raises(ShapeError, match="'x' parameter of draw_tripod must have shape"):
        render_pose(tripod, x[:-1], np.zeros(3), tmp_path / "a.png")
    with pytest.raises(ShapeError, match="'t' parameter of replay_angles"):
        replay_angles(FemTripodPlant(), [0.0, 0.0], np.zeros((2, 3)))
    assert isinstance(Pose(0.0, x, np.zeros(3)).x, np.ndarray)
