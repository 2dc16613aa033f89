"""``softtripod learn --out policy.zip``: train a policy on the tripod env and score it on the FEM.

Soft Actor-Critic (Stable-Baselines3, ``pip install 'softtripod[rl]'``) on
``softtripod/TripodTrack-v0`` with random references and perturbations, on the element-free plant
with domain randomisation by default; then the policy follows the paper's tracking reference and
a 10 mm step on the scoring plant (the FEM by default) and is scored with the package's metrics.
Writes the policy (.zip) and ``<policy>-score.json`` beside it.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

__all__ = ["add_parser", "run"]


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Register ``learn`` on the ``subparsers`` of the top-level parser.

    Parameters
    ----------
    subparsers : argparse._SubParsersAction
        The top-level parser's subcommand registry.
    """
    parser = subparsers.add_parser("learn", help="train an RL policy on the tripod env and score it",
                                   description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", required=True, type=Path, metavar="POLICY.zip",
                        help="policy file to write")
    parser.add_argument("--steps", type=int, default=100_000,
                        help="training env steps of 8.33 ms (default 100000)")
    parser.add_argument("--plant", choices=("nominal", "surrogate", "reduced", "fem"),
                        default="surrogate", help="training plant (default surrogate)")
    parser.add_argument("--no-randomise", action="store_true", help="no domain randomisation")
    parser.add_argument("--score-plant", choices=("nominal", "surrogate", "reduced", "fem"),
                        default="fem", help="plant of the scoring runs (default fem)")
    parser.add_argument("--mesh", choices=("coarse", "medium", "fine"), default="coarse",
                        help="FEM mesh of the surrogate, reduced and FEM plants (default coarse)")
    parser.add_argument("--seed", type=int, default=0, help="seed of training and scoring")
    parser.set_defaults(func=run)
    return parser


def run(args: argparse.Namespace) -> int:
    """Train, save, score; returns 0.

    Parameters
    ----------
    args : argparse.Namespace
        Parsed arguments of :func:`add_parser`.
    """
    from .._io import check_output_file
    from ..errors import ParameterError
    from ..gym.learn import _sb3, score_policy, train_policy

    if args.steps < 1:
        raise ParameterError(f"--steps must be >= 1; got {args.steps}")
    out = check_output_file(args.out, create_parent=True)
    score_path = check_output_file(out.with_name(f"{out.stem}-score.json"), create_parent=True)
    _sb3()   # before any work: the extra must be there
    trained = train_policy(out, args.steps, args.plant, not args.no_randomise, "random", args.seed)
    print(f"policy: {out} ({args.steps} steps on {args.plant} in {trained['wall_s']:.0f} s, "
          f"{trained['steps_per_s']:.0f} steps/s)")
    scores = score_policy(out, args.score_plant, args.mesh, args.seed)
    from ..simulation.metrics import to_json_value

    record = {"training": {**trained, "plant": args.plant, "randomise": not args.no_randomise,
                           "mesh": args.mesh, "seed": args.seed},
              "score_plant": args.score_plant,
              # a settling time that never came (inf) is written as null
              "scores": {name: {k: (v if isinstance(v, bool) else to_json_value(v))
                                for k, v in s.items()} for name, s in scores.items()}}
    tmp = score_path.with_name(score_path.name + ".partial")
    tmp.write_text(json.dumps(record, indent=2, allow_nan=False) + "\n", encoding="utf-8")
    tmp.replace(score_path)
    for name, s in scores.items():
        print(f"{name} on {args.score_plant}: RMS {s['rms_error_mm']:.2f} mm, max "
              f"{s['max_error_mm']:.2f} mm, settling {s['settling_time_s']:.2f} s")
    return 0
