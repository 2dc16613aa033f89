"""The FEM tripod's working (rest) pose against SOFA's deformed tripod mesh (docs/fem.md).

    python benchmarks/validate_working_pose.py --vtu tripodDeformed.vtu --gidmsh tripod_mid.gidmsh
    python benchmarks/validate_working_pose.py --sofa-repo PATH   # a clone (or bare git dir) of
                                                                  # SofaDefrost/SoftRobots

Prints SOFA's measures as the ``SOFA_DEFORMED`` constant of :mod:`softtripod.fem.validation`,
the clamp motions it recovers from SOFA's file, and the comparison table: the package's rest pose
(u = 0) on each mesh level, and the same meshes with their clamps put where SOFA's file
has them (from the file, or from the stored constant without it).
Units: mm, rad.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

from softtripod.fem.tripod import Tripod
from softtripod.fem.validation import (SOFA_DEFORMED, clamp_motions_of, comparison_rows,
                                       fit_clamp_motions,
                                       pose_with_clamp_motions, sofa_deformed_from_files,
                                       summarize_pose)

SOFA_DIR = "examples/tutorials/Tripod/details/data/mesh"


def _from_git(repo: Path, tmp: Path) -> tuple[Path, Path]:
    out = []
    for name in ("tripodDeformed.vtu", "tripod_mid.gidmsh"):
        path = tmp / name
        data = subprocess.run(["git", "-C", str(repo), "show", f"HEAD:{SOFA_DIR}/{name}"],
                              check=True, capture_output=True).stdout
        path.write_bytes(data)
        out.append(path)
    return out[0], out[1]


def _table(columns: dict[str, object]) -> str:
    names = list(columns)
    rows = {name: comparison_rows(summary, SOFA_DEFORMED) for name, summary in columns.items()}
    lines = ["| quantity, mm | " + " | ".join(names) + " | SOFA tripodDeformed.vtu |",
             "|---" * (len(names) + 2) + "|"]
    for i, (quantity, _, sofa) in enumerate(rows[names[0]]):
        lines.append(f"| {quantity} | " + " | ".join(rows[n][i][1] for n in names) + f" | {sofa} |")
    return "\n".join(lines)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--vtu", type=Path, help="SOFA's tripodDeformed.vtu")
    p.add_argument("--gidmsh", type=Path, help="SOFA's tripod_mid.gidmsh")
    p.add_argument("--sofa-repo", type=Path, help="git directory of SofaDefrost/SoftRobots")
    p.add_argument("--levels", nargs="+", default=["coarse", "medium", "fine"])
    args = p.parse_args(argv)

    np.set_printoptions(precision=4, suppress=True)
    sofa_pose = None
    with tempfile.TemporaryDirectory() as tmp:
        vtu, gid = args.vtu, args.gidmsh
        if args.sofa_repo is not None:
            vtu, gid = _from_git(args.sofa_repo, Path(tmp))
        if vtu is not None and gid is not None:
            reference, deformed, _ = sofa_deformed_from_files(vtu, gid)
            sofa_pose = (reference, deformed)
    columns: dict[str, object] = {}
    if sofa_pose is not None:
        reference, deformed = sofa_pose
        measured = summarize_pose(reference, deformed)
        print("SOFA_DEFORMED = PoseSummary(")
        for f in dataclasses.fields(measured):
            v = getattr(measured, f.name)
            text = (f"{v:.6f}" if f.name.endswith("rad") else f"{v:.4f}") if isinstance(v, float) \
                else "(" + ", ".join(f"{e:.4f}" for e in v) + ")"
            print(f"    {f.name}={text},")
        print(")")
        motions = fit_clamp_motions(reference, deformed)
        for k, m in enumerate(motions):
            print(f"SOFA clamp of motor {k + 1}: angle {m.angle_rad:.6f} rad "
                  f"({math.degrees(m.angle_rad):.3f} deg), axis off tangential "
                  f"{m.axis_error_rad:.2e} rad, fit residual {m.residual_mm:.1e} mm, "
                  f"centre {m.centre}")
        same = {f.name: np.allclose(getattr(measured, f.name), getattr(SOFA_DEFORMED, f.name),
                                    atol=1e-4, rtol=0) for f in dataclasses.fields(measured)}
        print("stored SOFA_DEFORMED matches the file:", all(same.values()))
    for level in args.levels:
        tripod = Tripod(level=level)
        x = tripod.assembled_pose()
        columns[f"ours, {level}"] = summarize_pose(tripod.rest_positions, x, tripod.geometry)
        print(f"{level}: P0 = {tripod.top_point(x)} mm")
    motions = clamp_motions_of(SOFA_DEFORMED) if sofa_pose is None else motions
    for level in args.levels:
        tripod = Tripod(level=level)
        x = pose_with_clamp_motions(tripod, motions)
        columns[f"ours, {level}, SOFA's clamps"] = summarize_pose(tripod.rest_positions, x)
        print(f"{level} with SOFA's clamps: P = {tripod.top_point(x)} mm")
    print(_table(columns))
    return 0


if __name__ == "__main__":
    sys.exit(main())
