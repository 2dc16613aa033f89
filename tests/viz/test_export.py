"""Tests of softtripod.viz.export (the deformed mesh as .vtu) and of ``softtripod render --out *.vtu``."""

import os
import subprocess
import sys

import numpy as np
import pytest

from softtripod.errors import ConfigError, NonFiniteError, ShapeError
from softtripod.fem.meshing import REGION_CLAMP, REGION_TOP_PIECE
from softtripod.fem.tripod import Tripod
from softtripod.viz.export import read_vtu, write_vtu

CLI = [sys.executable, "-m", "softtripod.cli.main"]


@pytest.fixture(scope="module")
def tripod():
    return Tripod(level="coarse")


def test_write_read_back(tripod, tmp_path):
    u = np.radians([10.0, -5.0, 3.0])
    x = tripod.static_pose(u)
    out = write_vtu(tmp_path / "sub" / "pose.vtu", tripod, x)
    assert out == tmp_path / "sub" / "pose.vtu" and out.exists()
    assert [p.name for p in out.parent.iterdir()] == ["pose.vtu"]  # no temporary left behind
    points, tets, region, disp = read_vtu(out)
    assert points.shape == (tripod.n_nodes, 3) and tets.shape == (tripod.mesh.n_tets, 4)
    np.testing.assert_allclose(points, x, rtol=0, atol=1e-9)
    np.testing.assert_array_equal(tets, tripod.mesh.tets)
    np.testing.assert_array_equal(region, tripod.mesh.region)
    assert set(region) == {0, REGION_TOP_PIECE, REGION_CLAMP, REGION_CLAMP + 1, REGION_CLAMP + 2}
    np.testing.assert_allclose(disp, x - tripod.rest_positions, rtol=0, atol=1e-9)
    # the pose is not the construction pose: the clamps moved by tens of mm
    assert np.abs(disp).max() > 10.0


def test_write_vtu_rejects(tripod, tmp_path):
    x = tripod.assembled_pose()
    with pytest.raises(ConfigError, match=r"\.vtu"):
        write_vtu(tmp_path / "pose.vtk", tripod, x)
    with pytest.raises(ShapeError):
        write_vtu(tmp_path / "pose.vtu", tripod, x[:-1])
    bad = x.copy()
    bad[3, 1] = np.nan
    with pytest.raises(NonFiniteError):
        write_vtu(tmp_path / "pose.vtu", tripod, bad)
    assert not any(tmp_path.iterdir())


def test_read_vtu_rejects_other_meshes(tmp_path):
    import meshio
    path = tmp_path / "tri.vtu"
    meshio.write(path, meshio.Mesh(np.eye(3), [("triangle", np.array([[0, 1, 2]]))]))
    with pytest.raises(ShapeError, match="not a tripod mesh"):
        read_vtu(path)


@pytest.mark.slow
def test_cli_writes_the_rest_pose_mesh(tripod, tmp_path):
    """``softtripod render --out pose.vtu``, as its --help documents it (default: the rest pose)."""
    out = tmp_path / "pose.vtu"
    env = dict(os.environ, SOFTTRIPOD_CACHE=os.environ.get("SOFTTRIPOD_CACHE",
                                                           str(tmp_path / "cache")))
    proc = subprocess.run(CLI + ["render", "--out", str(out)],
                          capture_output=True, text=True, env=env, timeout=280)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == f"wrote {out}"
    points, tets, region, disp = read_vtu(out)
    rest = tripod.static_pose(np.zeros(3))
    np.testing.assert_allclose(points, rest, rtol=0, atol=1e-9)
    np.testing.assert_array_equal(region, tripod.mesh.region)
    assert tets.shape == (tripod.mesh.n_tets, 4)


def test_cli_rejects_unknown_suffix(tmp_path, capsys):
    from softtripod.cli.main import main
    assert main(["render", "--out", str(tmp_path / "pose.stl")]) != 0
    assert ".vtu" in capsys.readouterr().err
    assert not any(tmp_path.iterdir())
