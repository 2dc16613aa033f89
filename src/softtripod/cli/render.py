"""``softtripod render``: a picture of the deformed FEM tripod, or an animation of a run.

Examples::

    softtripod render --out tripod.png                                # the kit's rest pose, u = 0
    softtripod render --angles-deg 20 5 5 --out tripod.png            # static pose
    softtripod render --angles-deg 20 5 5 --time 0.1 --out t.png      # 0.1 s after a step
    softtripod render --log run/log.csv --out run.gif                 # replay a run's angles
    softtripod render --out pose.vtu                                  # the rest pose's mesh, for ParaView

Angles u are in degrees from the kit's rest pose (arm horizontal, pointing outwards), positive when
the arm tip turns up and P rises (``softtripod.model.angles``; range -30.14 to +84.28 deg).

With ``--log`` the servo angles of the log (columns ``u_applied_*`` or ``u_*``, rad, or ``*_deg``)
drive the FEM plant open loop; a ``.gif`` (or ``.mp4`` with ffmpeg) gets the whole run, a picture
the pose at ``--time`` (default: the end).

A ``.vtu`` output is the deformed mesh of the pose a picture would show, for ParaView
(:func:`softtripod.viz.export.write_vtu`: tetrahedra, node positions in mm, cell data ``region``,
point data ``displacement_mm`` from the construction pose) instead of a drawing.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from .._io import check_output_file
from ..errors import ConfigError

__all__ = ["add_parser", "run", "REST_POSE_DEG", "MAX_SIMULATED_S", "MAX_FPS", "MAX_FRAMES"]

#: Default servo angles of a picture, deg: the kit's rest pose (``softtripod.model.angles``).
REST_POSE_DEG = (0.0, 0.0, 0.0)
#: Longest simulated time of a picture after a step (--time) or of a step's animation
#: (--duration), s: the FEM tripod takes about a second of CPU per simulated second.
MAX_SIMULATED_S = 60.0
#: Highest --fps: a screen shows no more, and every frame is a FEM pose drawn.
MAX_FPS = 120.0
#: Most frames of an animation (about 10 minutes of drawing on a 2-core machine).
MAX_FRAMES = 3000


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Register ``render`` on ``subparsers`` (an argparse sub-parsers action)."""
    p = subparsers.add_parser("render", help="draw the FEM tripod (PNG) or animate a run (GIF)",
                              description=__doc__.split("\n\n")[0])
    src = p.add_mutually_exclusive_group()
    src.add_argument("--angles-deg", nargs=3, type=float, metavar=("U1", "U2", "U3"),
                     default=list(REST_POSE_DEG),
                     help="servo angles from the kit's rest pose (arm horizontal), degrees, "
                          "positive = arm tip up, P rises (default the rest pose, "
                          + " ".join(f"{a:g}" for a in REST_POSE_DEG) + ")")
    src.add_argument("--log", type=Path, help="CSV log of a run whose servo angles are replayed")
    p.add_argument("--out", type=Path, required=True,
                   help="output file: .png/.pdf/.svg/.jpg (picture), .gif/.mp4 (animation) or "
                        ".vtu (the deformed mesh of a picture's pose, for ParaView)")
    p.add_argument("--time", type=float, default=None,
                   help="time of the picture, s: after a step from rest to --angles-deg, or "
                        "into the --log replay (default: static pose, or end of the log)")
    p.add_argument("--mesh", choices=("coarse", "medium", "fine"), default="coarse",
                   help="FEM mesh level (default coarse)")
    p.add_argument("--fps", type=float, default=20.0, help="animation frames per second (20)")
    p.add_argument("--duration", type=float, default=1.0,
                   help="length of the animation of a step to --angles-deg, s (1.0)")
    p.set_defaults(func=run)
    return p


def run(args: argparse.Namespace) -> int:
    """Execute ``softtripod render`` with the parsed ``args``; returns 0 (errors raise SofttripodError)."""
    from ..simulation.fem_plant import FemPlantConfig, FemTripodPlant
    from ..viz.render import (ANIMATION_SUFFIXES, PICTURE_SUFFIXES, Pose, animate_poses,
                              render_pose, replay_angles)

    from ..viz.export import VTU_SUFFIX, write_vtu

    suffix = args.out.suffix.lower()
    outputs = PICTURE_SUFFIXES + ANIMATION_SUFFIXES + (VTU_SUFFIX,)
    if suffix not in outputs:
        raise ConfigError(f"--out must end in one of {', '.join(outputs)}; got {str(args.out)!r}")
    if suffix == VTU_SUFFIX:  # the mesh of the pose a picture would show, not a drawing
        render_pose = _vtu_writer(write_vtu)
    _check_timing(args, suffix in ANIMATION_SUFFIXES)
    if args.angles_deg is not None and args.log is None:
        _check_angles(args.angles_deg)
    # before the FEM plant is built (seconds) and the log read; the file is written atomically
    check_output_file(args.out, create_parent=True)
    log = None
    if args.log is not None:
        from ..identification.logs import read_log
        log = read_log(args.log)
    plant = FemTripodPlant(FemPlantConfig(mesh=args.mesh))
    tripod = plant.tripod
    animate = suffix in ANIMATION_SUFFIXES

    if log is not None:
        t, u = log.t, log.u
        frames = (t[-1] - t[0]) * args.fps if t.size else 0.0
        if animate and frames > MAX_FRAMES:
            raise ConfigError(f"--log {args.log}: {t[-1] - t[0]:.3g} s at --fps {args.fps:g} "
                              f"would be {frames:.3g} frames (at most {MAX_FRAMES}); lower "
                              f"--fps or cut the log")
        if not animate and args.time is not None:
            keep = t <= t[0] + args.time + 1e-12
            t, u = t[keep], u[keep]
        poses = replay_angles(plant, t, u, fps=args.fps)
        if animate:
            animate_poses(tripod, poses, args.out, fps=args.fps, title=args.log.name)
        else:
            render_pose(tripod, plant.snapshot(), plant.angles, args.out,
                        title=f"{args.log.name}, t = {plant.time + t[0]:.2f} s")
    else:
        angles = np.radians(args.angles_deg if args.angles_deg is not None else REST_POSE_DEG)
        label = "u = ({:.0f}, {:.0f}, {:.0f}) deg".format(*np.degrees(angles))
        if animate or args.time is not None:
            horizon = args.duration if animate else args.time
            plant.reset(np.zeros(3))
            poses = [Pose(0.0, plant.snapshot(), np.zeros(3))]
            n = max(1, int(round(horizon * args.fps)))
            for k in range(n):
                plant.step(angles, horizon / n)
                poses.append(Pose(plant.time, plant.snapshot(), angles))
            if animate:
                animate_poses(tripod, poses, args.out, fps=args.fps, title=f"step to {label}")
            else:
                render_pose(tripod, poses[-1].x, angles, args.out,
                            title=f"{label}, t = {plant.time:.2f} s after the step")
        else:
            plant.reset(angles)
            render_pose(tripod, plant.snapshot(), angles, args.out, title=f"static, {label}")
    print(f"wrote {args.out}")
    return 0


def _check_timing(args, animate: bool) -> None:
    """--time, --duration and --fps: finite, positive, and within the limits above."""
    if not (np.isfinite(args.fps) and 0 < args.fps <= MAX_FPS):
        raise ConfigError(f"--fps must be > 0 and at most {MAX_FPS:g} frames per second; "
                          f"got {args.fps!r}")
    if args.time is not None:
        if not (np.isfinite(args.time) and args.time >= 0):
            raise ConfigError(f"--time must be >= 0 s; got {args.time!r}")
        if args.log is None and args.time > MAX_SIMULATED_S:
            raise ConfigError(f"--time must be at most {MAX_SIMULATED_S:g} s after the step "
                              f"(the FEM tripod is simulated up to it); got {args.time!r}")
    if not (np.isfinite(args.duration) and 0 < args.duration <= MAX_SIMULATED_S):
        raise ConfigError(f"--duration must be > 0 and at most {MAX_SIMULATED_S:g} s; got "
                          f"{args.duration!r}")
    if animate and args.log is None and args.duration * args.fps > MAX_FRAMES:
        raise ConfigError(f"--duration {args.duration:g} s at --fps {args.fps:g} would be "
                          f"{args.duration * args.fps:.0f} frames (at most {MAX_FRAMES})")


def _check_angles(angles_deg) -> None:
    """--angles-deg: finite and within the servo range of softtripod.model.angles."""
    from ..model.angles import U_MAX_RAD, U_MIN_RAD

    lo, hi = np.degrees(U_MIN_RAD), np.degrees(U_MAX_RAD)
    shown = " ".join(f"{a:g}" for a in angles_deg)
    if not np.all(np.isfinite(angles_deg)):
        raise ConfigError(f"--angles-deg must be three finite angles in degrees; got {shown}")
    bad = [a for a in angles_deg if not lo <= a <= hi]
    if bad:
        raise ConfigError(f"--angles-deg {shown}: every angle must lie in the servo range "
                          f"{lo:.2f} to {hi:+.2f} deg (from the rest pose); got {bad[0]:g}")


def _vtu_writer(write_vtu):
    """A stand-in for ``render_pose`` that writes the pose's mesh (``.vtu``) instead of a picture."""
    def write(tripod, x, u, out, title=None):
        return write_vtu(out, tripod, x)
    return write
