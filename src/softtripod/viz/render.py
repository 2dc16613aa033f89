"""Pictures and animations of the FEM tripod, headless (matplotlib Agg; GIF through pillow).

:func:`draw_tripod` draws one deformed pose on a 3-D axes: the boundary triangles of the mesh,
shaded by a fixed light and coloured by region (silicone, printed top piece, clamps), the servo
arms, the markers and P. :func:`render_pose` writes one picture; :func:`animate_poses` writes a
GIF (pillow) or an MP4 (ffmpeg, when installed); :func:`replay_angles` drives the FEM plant with
a sequence of servo angles (a run's log) and collects the poses to animate.

Units: mm and rad throughout; axes are labelled in mm in the robot frame (y up).
"""

from __future__ import annotations

import dataclasses
import shutil
import weakref
from pathlib import Path

import numpy as np

from .._io import atomic_path
from .._validation import as_array, check_positive
from ..errors import ConfigError, ShapeError
from ..fem.meshing import REGION_CLAMP, REGION_TOP_PIECE

__all__ = ["Pose", "draw_tripod", "render_pose", "animate_poses", "replay_angles",
           "PICTURE_SUFFIXES", "ANIMATION_SUFFIXES"]

PICTURE_SUFFIXES = (".png", ".pdf", ".svg", ".jpg")
ANIMATION_SUFFIXES = (".gif", ".mp4")

_FACES = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]])
_COLOURS = {"silicone": np.array([0.35, 0.62, 0.86]), "top": np.array([0.55, 0.55, 0.55]),
            "clamp": np.array([0.93, 0.6, 0.25])}
#: Boundary triangles and their regions, per tripod (computed once: animations redraw often).
_BOUNDARY_CACHE: "weakref.WeakKeyDictionary" = weakref.WeakKeyDictionary()
_LIGHT = np.array([0.3, 0.9, 0.3]) / np.linalg.norm([0.3, 0.9, 0.3])


@dataclasses.dataclass(frozen=True)
class Pose:
    """One frame to draw.

    Parameters
    ----------
    t : float
        Time, s.
    x : ndarray, shape (N, 3)
        Node positions, mm.
    u : ndarray, shape (3,)
        Servo arm angles, rad.
    """

    t: float
    x: np.ndarray
    u: np.ndarray


def _boundary(tets: np.ndarray, region: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Boundary triangles (outward) and the region of the element each belongs to."""
    faces = tets[:, _FACES].reshape(-1, 3)
    owner = np.repeat(np.arange(tets.shape[0]), 4)
    _, inverse, counts = np.unique(np.sort(faces, axis=1), axis=0, return_inverse=True,
                                   return_counts=True)
    keep = counts[inverse.ravel()] == 1
    return faces[keep], region[owner[keep]]


def draw_tripod(ax, tripod, x, u, title: str | None = None, limits_mm=None) -> None:
    """Draw the tripod at node positions ``x`` and arm angles ``u`` on a 3-D ``ax``.

    Parameters
    ----------
    ax : mpl_toolkits.mplot3d.axes3d.Axes3D
        Target axes (cleared first).
    tripod : Tripod
        The FEM tripod (mesh, regions, geometry, markers).
    x : array_like, shape (N, 3)
        Node positions, mm.
    u : array_like, shape (3,)
        Arm angles, rad from the kit's rest pose (for drawing the servo arms; positive = tip up,
        :mod:`softtripod.model.angles`).
    title : str, optional
        Axes title.
    limits_mm : tuple of 3 (low, high) pairs, optional
        Axis limits (x, y, z), mm; default a box around the robot (y from -30 to 50 mm).
    """
    from mpl_toolkits.mplot3d.art3d import Line3DCollection, Poly3DCollection

    x = as_array(x, "x", "draw_tripod", (tripod.n_nodes, 3))
    u = as_array(u, "u", "draw_tripod", (3,))
    cache = _BOUNDARY_CACHE.get(tripod)
    if cache is None:
        cache = _BOUNDARY_CACHE[tripod] = _boundary(tripod.mesh.tets, tripod.mesh.region)
    faces, region = cache
    tri = x[faces]
    normals = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    normals /= np.maximum(np.linalg.norm(normals, axis=1, keepdims=True), 1e-12)
    shade = 0.45 + 0.55 * np.abs(normals @ _LIGHT)
    base = np.tile(_COLOURS["silicone"], (faces.shape[0], 1))
    base[region == REGION_TOP_PIECE] = _COLOURS["top"]
    base[region >= REGION_CLAMP] = _COLOURS["clamp"]
    colours = np.column_stack([base * shade[:, None], np.full(faces.shape[0], 1.0)])
    # matplotlib's y axis is drawn as depth: plot (x, z, y) so that the robot's y is up.
    swap = [0, 2, 1]
    ax.clear()
    ax.add_collection3d(Poly3DCollection(tri[:, :, swap], facecolors=colours, edgecolors="none"))
    g = tripod.geometry
    arms = []
    for k in range(3):
        R, c, axis_point = g.arm_transform(k, float(u[k]))
        tip = axis_point + R @ (g.clamp_centre(k) - c)
        arms.append([axis_point[swap], tip[swap]])
    ax.add_collection3d(Line3DCollection(arms, colors="k", linewidths=3.0))
    servo = np.array([g.working_axis_point(k) for k in range(3)])
    ax.scatter(*servo[:, swap].T, color="k", s=30, depthshade=False)
    markers = tripod.markers(x)
    P = markers.mean(axis=0)
    ax.scatter(*markers[:, swap].T, color="red", s=18, depthshade=False)
    ax.scatter(*P[swap], color="black", marker="x", s=40, depthshade=False)
    if limits_mm is None:
        r = g.arm_tip_radius_mm + 15.0
        # y from below the servo axes, so that poses with the arms turned down stay in the box,
        # to above the highest pose (P_y about 72 mm)
        limits_mm = ((-r, r), (-30.0, 80.0), (-r, r))
    ax.set_xlim(*limits_mm[0])
    # The display's depth axis shows the robot's z reversed, so that the picture is not mirrored
    # ((x, y, z) -> (x, -z, y) is a proper rotation).
    ax.set_ylim(limits_mm[2][1], limits_mm[2][0])
    ax.set_zlim(*limits_mm[1])
    ax.set_box_aspect((limits_mm[0][1] - limits_mm[0][0], limits_mm[2][1] - limits_mm[2][0],
                       limits_mm[1][1] - limits_mm[1][0]))
    ax.set_xlabel("x, mm")
    ax.set_ylabel("z, mm")
    ax.set_zlabel("y, mm")
    text = f"P = ({P[0]:.1f}, {P[1]:.1f}, {P[2]:.1f}) mm"
    ax.set_title(text if title is None else f"{title}\n{text}", fontsize=9)


def _figure(size_in=(6.0, 5.0), dpi: int = 100):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    fig = Figure(figsize=size_in, dpi=dpi)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(projection="3d")
    ax.view_init(elev=25.0, azim=-60.0)
    return fig, ax


def render_pose(tripod, x, u, out, title: str | None = None, dpi: int = 100) -> Path:
    """Write a picture of one pose (PNG, PDF, SVG or JPG by the suffix of ``out``).

    Parameters
    ----------
    tripod : Tripod
        The FEM tripod.
    x : array_like, shape (N, 3)
        Node positions, mm.
    u : array_like, shape (3,)
        Arm angles, rad.
    out : str or Path
        Output file.
    title : str, optional
        Title above the picture.
    dpi : int
        Resolution, dots per inch.

    Returns
    -------
    Path
        The file written.
    """
    out = Path(out)
    if out.suffix.lower() not in PICTURE_SUFFIXES:
        raise ConfigError(f"The 'out' parameter of render_pose must end in one of "
                          f"{', '.join(PICTURE_SUFFIXES)}; got {str(out)!r}")
    fig, ax = _figure(dpi=dpi)
    draw_tripod(ax, tripod, x, u, title=title)
    out.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(out) as tmp:       # an interrupted write never replaces a good picture
        fig.savefig(tmp)
    return out


def animate_poses(tripod, poses, out, fps: float = 20.0, dpi: int = 80,
                  title: str | None = None) -> Path:
    """Write an animation of ``poses`` (GIF with pillow, or MP4 when ffmpeg is installed).

    Parameters
    ----------
    tripod : Tripod
        The FEM tripod.
    poses : sequence of Pose
        Frames, in time order.
    out : str or Path
        Output file, ``.gif`` or ``.mp4``.
    fps : float
        Frames per second of the file.
    dpi : int
        Resolution, dots per inch.
    title : str, optional
        Title prefix; the frame's time (s) is appended.

    Returns
    -------
    Path
        The file written.

    Raises
    ------
    ConfigError
        Unknown suffix, no frames, or MP4 requested without ffmpeg.
    """
    from matplotlib.animation import FFMpegWriter, PillowWriter

    out = Path(out)
    suffix = out.suffix.lower()
    if suffix not in ANIMATION_SUFFIXES:
        raise ConfigError(f"The 'out' parameter of animate_poses must end in .gif or .mp4; "
                          f"got {str(out)!r}")
    poses = list(poses)
    if not poses:
        raise ConfigError("The 'poses' parameter of animate_poses must hold at least one Pose")
    fps = check_positive(fps, "fps", "animate_poses")
    if suffix == ".mp4":
        if shutil.which("ffmpeg") is None:
            raise ConfigError("MP4 output needs ffmpeg on the PATH; write a .gif instead")
        writer = FFMpegWriter(fps=fps)
    else:
        writer = PillowWriter(fps=fps)
    fig, ax = _figure(dpi=dpi)
    out.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(out) as tmp, writer.saving(fig, str(tmp), dpi):
        for pose in poses:
            label = f"t = {pose.t:.2f} s" if title is None else f"{title}, t = {pose.t:.2f} s"
            draw_tripod(ax, tripod, pose.x, pose.u, title=label)
            writer.grab_frame()
    return out


def replay_angles(plant, t, u, fps: float = 20.0) -> list[Pose]:
    """Drive ``plant`` through servo angles ``u`` at times ``t`` and collect poses at ``fps``.

    The plant is reset at rest under ``u[0]``; between rows the angles move linearly (the plant's
    own interpolation), so a logged run is replayed open loop.

    Parameters
    ----------
    plant : FemTripodPlant
        The FEM plant (reset here).
    t : array_like, shape (n,)
        Increasing times, s.
    u : array_like, shape (n, 3)
        Arm angles at those times, rad.
    fps : float
        Frames per second to collect.

    Returns
    -------
    list of Pose
        Poses at t[0], t[0] + 1/fps, ... (each taken at the first row at or after that time).
    """
    owner = "replay_angles"
    t = as_array(t, "t", owner, (None,))
    u = as_array(u, "u", owner, (t.size, 3))
    if t.size < 2 or np.any(np.diff(t) <= 0):
        raise ShapeError(f"The 't' parameter of {owner} must hold >= 2 increasing times")
    period = 1.0 / check_positive(fps, "fps", owner)
    plant.reset(u[0])
    poses = [Pose(float(t[0]), plant.snapshot(), u[0].copy())]
    next_frame = t[0] + period
    for k in range(1, t.size):
        plant.step(u[k], float(t[k] - t[k - 1]))
        if t[k] >= next_frame - 1e-9:
            poses.append(Pose(float(t[k]), plant.snapshot(), u[k].copy()))
            next_frame += period * max(1.0, np.floor((t[k] - next_frame) / period) + 1.0)
    return poses
