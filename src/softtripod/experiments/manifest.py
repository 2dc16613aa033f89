"""The reproduction manifest: which scenario file each experiment of Section VII runs, and with which controllers.

The shipped ``paper/reproduce.toml`` (:mod:`softtripod.scenarios`) lists the experiments (each one
a scenario file beside it), the controller variants (each one a ``[controller]`` table that
replaces the scenario's, and the starting point of its tuning), the identification run, the tuning
of every controller, the evaluation seeds, and the overrides of the full and the ``--quick`` runs.
It is loaded strictly with :func:`softtripod.config.from_dict`: unknown keys, wrong types and bad
values raise :class:`~softtripod.errors.ConfigError` naming the dotted key.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Any

from .. import scenarios
from ..config import from_dict, load_config
from ..errors import ConfigError, ParameterError

__all__ = ["EXPERIMENTS", "CONTROLLERS", "METRICS", "IdentificationSpec", "TuningSpec", "ModeSpec",
           "EvaluationSpec", "ExperimentSpec", "Manifest", "load_manifest", "DEFAULT_MANIFEST"]

#: The experiments of ``metrics.json``, in the paper's order.
EXPERIMENTS = ("step_y", "zone1", "zone2", "zone3", "push", "mass", "tracking")
#: The controllers of ``metrics.json``.
CONTROLLERS = ("proposed", "proposed_no_compensation", "pid", "adrc", "smc", "proposed_high_gain",
               "proposed_homd", "proposed_hosm")
#: The metrics of ``metrics.json`` (true P against the reference; None where one does not apply).
METRICS = ("settling_time_s", "overshoot_mm", "itae_mm_s2", "rms_error_mm", "max_error_mm",
           "recovery_time_s", "steady_state_error_mm", "saturated_fraction", "limited_fraction",
           "chatter_deg", "limit_cycle")

#: The manifest shipped with the package (package data, :mod:`softtripod.scenarios`).
DEFAULT_MANIFEST = scenarios.ROOT / "paper" / "reproduce.toml"


@dataclasses.dataclass(frozen=True)
class IdentificationSpec:
    """The excitation run and the least squares (Section VII-B-1).

    Parameters
    ----------
    scenario : str
        Scenario file whose plant, servo, sensor and run timing the excitation run uses.
    excitation : str
        A name of :data:`softtripod.identification.EXCITATIONS`.
    method : str
        Differentiator of the least squares ("homd" as the paper).
    skip_s, holdout_fraction : float
        See :func:`softtripod.identification.identify`.
    controller_model : str
        The nominal model given to every controller: "identified" (as the paper), "paper" or
        "fem-condensed".
    compare_excitations : list of str
        Other excitations identified the same way for the report's comparison only (default the
        paper's input as printed).
    """

    scenario: str
    excitation: str = "kit"
    method: str = "homd"
    skip_s: float = 0.5
    holdout_fraction: float = 0.3
    controller_model: str = "identified"
    compare_excitations: list[str] = dataclasses.field(default_factory=lambda: ["paper"])

    def __post_init__(self):
        from ..identification import DERIVATIVE_METHODS, EXCITATIONS

        for name in (self.excitation, *self.compare_excitations):
            if name not in EXCITATIONS:
                raise ParameterError(f"'excitation' must be one of {', '.join(EXCITATIONS)}; got "
                                     f"{name!r}")
        if self.method not in DERIVATIVE_METHODS:
            raise ParameterError(f"'method' must be one of {', '.join(DERIVATIVE_METHODS)}; got "
                                 f"{self.method!r}")
        if self.controller_model not in ("identified", "paper", "fem-condensed"):
            raise ParameterError("'controller_model' must be one of 'identified', 'paper', "
                                 "'fem-condensed'; "
                                 f"got {self.controller_model!r}")


@dataclasses.dataclass(frozen=True)
class TuningSpec:
    """The tuning of every controller variant (:mod:`softtripod.experiments.tuning`).

    Parameters
    ----------
    experiment : str
        The experiment whose scenario is the tuning case (the step of Fig. 4).
    cases : list of str
        Further experiments every trial also runs (e.g. the push: a disturbance case), its cost
        being the mean over all cases and seeds.
    sampler_seeds : list of int, optional
        Repeat the whole tuning with each of these sampler seeds (its own spread; the best per
        variant is kept); default: ``[sampler_seed]``.
    budget : int
        Trials per controller (the same for all; >= 2).
    seeds : list of int
        Noise seeds of each trial's runs (>= 2, none of them an evaluation seed).
    sampler_seed : int
        Seed of the TPE sampler.
    batch_size : int
        Trials asked per controller and round.
    weights : dict
        Fields of :class:`~softtripod.experiments.tuning.CostWeights` (mm s^2 per unit of each term).
    """

    experiment: str = "step_y"
    cases: list[str] = dataclasses.field(default_factory=list)
    sampler_seeds: list[int] | None = None
    budget: int = 8
    seeds: list[int] = dataclasses.field(default_factory=lambda: [11, 12])
    sampler_seed: int = 0
    batch_size: int = 4
    weights: dict[str, float] = dataclasses.field(default_factory=dict)

    def __post_init__(self):
        from .tuning import CostWeights

        if self.experiment not in EXPERIMENTS:
            raise ParameterError(f"'experiment' must be one of {', '.join(EXPERIMENTS)}; got {self.experiment!r}")
        bad = [c for c in self.cases if c not in EXPERIMENTS or c == self.experiment]
        if bad:
            raise ParameterError(f"'cases' must name other experiments of {', '.join(EXPERIMENTS)}; "
                                 f"got {bad[0]!r}")
        if self.sampler_seeds is not None and (not self.sampler_seeds or min(self.sampler_seeds) < 0
                                               or len(set(self.sampler_seeds)) != len(self.sampler_seeds)):
            raise ParameterError(f"'sampler_seeds' must hold distinct seeds >= 0; got {self.sampler_seeds!r}")
        if self.budget < 2:
            raise ParameterError(f"'budget' must be >= 2; got {self.budget!r}")
        if len(set(self.seeds)) < 2 or min(self.seeds) < 0:
            raise ParameterError(f"'seeds' must hold >= 2 distinct seeds >= 0; got {self.seeds!r}")
        if self.batch_size < 1 or self.sampler_seed < 0:
            raise ParameterError("'batch_size' must be >= 1 and 'sampler_seed' >= 0; got "
                             f"{self.batch_size!r} and {self.sampler_seed!r}")
        allowed = [f.name for f in dataclasses.fields(CostWeights)]
        unknown = sorted(set(self.weights) - set(allowed))
        if unknown:
            raise ParameterError(f"unknown cost weight 'weights.{unknown[0]}' (allowed: {', '.join(allowed)})")
        CostWeights(**self.weights)


@dataclasses.dataclass(frozen=True)
class ModeSpec:
    """Overrides of one mode (``[full]`` or ``[quick]``).

    Parameters
    ----------
    plant : dict
        Keys merged into every scenario's [plant] table (e.g. ``mesh = "coarse"``).
    durations_s : dict of str to float
        experiment -> run.duration_s.
    controllers : dict of str to list of str
        experiment -> controllers to run (default: the experiment's list).
    excitation_duration_s : float, optional
        Length of the excitation run, s (default: the signal's).
    budget : int, optional
        Trials per controller of the tuning (default: [tuning]'s).
    tuned : str, optional
        A tuned-parameters file (relative to the manifest) whose tables are used instead of
        tuning (:mod:`softtripod.tuned`).
    evaluation_seeds : list of int, optional
        Noise seeds of the evaluation runs (default: [evaluation]'s).
    """

    plant: dict[str, Any] = dataclasses.field(default_factory=dict)
    durations_s: dict[str, float] = dataclasses.field(default_factory=dict)
    controllers: dict[str, list[str]] = dataclasses.field(default_factory=dict)
    excitation_duration_s: float | None = None
    budget: int | None = None
    tuned: str | None = None
    evaluation_seeds: list[int] | None = None

    def __post_init__(self):
        for key in (*self.durations_s, *self.controllers):
            if key not in EXPERIMENTS:
                raise ParameterError(f"unknown experiment {key!r} (allowed: "
                                     f"{', '.join(EXPERIMENTS)})")
        for key, value in self.durations_s.items():
            if not value > 0:
                raise ParameterError(f"'durations_s.{key}' must be > 0; got {value!r}")
        for key, names in self.controllers.items():
            bad = [n for n in names if n not in CONTROLLERS]
            if bad:
                raise ParameterError(f"'controllers.{key}' names unknown controller {bad[0]!r}")
        if self.excitation_duration_s is not None and not self.excitation_duration_s > 0:
            raise ParameterError(f"'excitation_duration_s' must be > 0; got {self.excitation_duration_s!r}")
        if self.budget is not None and self.budget < 2:
            raise ParameterError(f"'budget' must be >= 2; got {self.budget!r}")
        if self.budget is not None and self.tuned is not None:
            raise ParameterError("give 'budget' (tune) or 'tuned' (use a tuned file), not both")
        if self.evaluation_seeds is not None:
            EvaluationSpec(self.evaluation_seeds)


@dataclasses.dataclass(frozen=True)
class EvaluationSpec:
    """How the tuned controllers are scored.

    Parameters
    ----------
    seeds : list of int
        Noise seeds: every experiment runs once per seed and controller (>= 1 distinct seeds >= 0,
        none of them a tuning seed); the report gives each metric's mean and 95 % interval.
    """

    seeds: list[int] = dataclasses.field(default_factory=lambda: [1, 2, 3, 4])

    def __post_init__(self):
        if not self.seeds or len(set(self.seeds)) != len(self.seeds) or min(self.seeds) < 0:
            raise ParameterError(f"'seeds' must hold distinct seeds >= 0; got {self.seeds!r}")


@dataclasses.dataclass(frozen=True)
class ExperimentSpec:
    """One experiment: a scenario file and the controllers run on it.

    Parameters
    ----------
    scenario : str
        Scenario file (relative to the manifest).
    controllers : list of str
        Names of ``[controllers]`` tables.
    figure : str
        What it reproduces ("Fig. 4", ...), for the report.
    targets_mm : list of [x, y, z], optional
        Set-points of a step experiment (mm, relative to P at rest), one per evaluation seed in
        turn (seed i of the mode's list gets target i modulo their number): the claim is then
        about a target drawn from the zone, not about one point. Each is checked against the
        static workspace in the report.
    vary : dict of str to list, optional
        Dotted keys of the scenario table (list items by index: ``"disturbance.0.start_s"``,
        ``"reference.steps.0.time_s"``) -> values, one per evaluation seed in turn like
        ``targets_mm``: the timing of a disturbance or of a step relative to the capture frames
        (the grid phase) varies over the seeds instead of being one fixed draw.
    """

    scenario: str
    controllers: list[str]
    figure: str = ""
    targets_mm: list[list[float]] | None = None
    vary: dict[str, list[float]] | None = None

    def __post_init__(self):
        for key, values in (self.vary or {}).items():
            if not (isinstance(values, list) and values and all(
                    isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
                    for v in values)):
                raise ParameterError(f"'vary.{key}' must be a non-empty list of numbers; got {values!r}")
        if self.targets_mm is not None:
            ok = bool(self.targets_mm) and all(
                isinstance(p, (list, tuple)) and len(p) == 3 and all(
                    isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
                    for v in p) for p in self.targets_mm)
            if not ok:
                raise ParameterError(f"'targets_mm' must be a non-empty list of [x, y, z] in mm; "
                                     f"got {self.targets_mm!r}")
        bad = [n for n in self.controllers if n not in CONTROLLERS]
        if bad:
            raise ParameterError(f"'controllers' names unknown controller {bad[0]!r} "
                                 f"(allowed: {', '.join(CONTROLLERS)})")
        if not self.controllers:
            raise ParameterError("'controllers' must name at least one controller")


@dataclasses.dataclass
class Manifest:
    """The whole reproduction plan (see the module docstring).

    Parameters
    ----------
    identification : IdentificationSpec
        The excitation run.
    experiments : dict of str to ExperimentSpec
        One entry per name of :data:`EXPERIMENTS`.
    controllers : dict of str to dict
        Controller variant -> its ``[controller]`` table (kind and settings).
    tuning : TuningSpec
        How every controller is tuned.
    evaluation : EvaluationSpec
        The noise seeds of the scored runs.
    full, quick : ModeSpec
        Overrides of the two modes.
    description : str
        Free text.
    """

    identification: IdentificationSpec
    experiments: dict[str, ExperimentSpec]
    controllers: dict[str, dict[str, Any]]
    tuning: TuningSpec = dataclasses.field(default_factory=TuningSpec)
    evaluation: EvaluationSpec = dataclasses.field(default_factory=EvaluationSpec)
    full: ModeSpec = dataclasses.field(default_factory=ModeSpec)
    quick: ModeSpec = dataclasses.field(default_factory=ModeSpec)
    description: str = ""
    base_dir: Path | None = dataclasses.field(default=None, init=False, repr=False)

    def __post_init__(self):
        unknown = sorted(set(self.experiments) - set(EXPERIMENTS))
        if unknown:
            raise ParameterError(f"unknown experiment {unknown[0]!r} (allowed: "
                                 f"{', '.join(EXPERIMENTS)})")
        missing = [e for e in EXPERIMENTS if e not in self.experiments]
        if missing:
            raise ParameterError(f"missing experiment {missing[0]!r}")
        names = set(self.controllers)
        for exp, spec in self.experiments.items():
            for name in spec.controllers:
                if name not in names:
                    raise ParameterError(f"experiments.{exp} uses controller {name!r}, which has "
                                         "no "
                                         f"[controllers.{name}] table")
        for name, table in self.controllers.items():
            if name not in CONTROLLERS:
                raise ParameterError(f"unknown controller {name!r} (allowed: "
                                     f"{', '.join(CONTROLLERS)})")
            if not isinstance(table, dict) or "kind" not in table:
                raise ParameterError(f"[controllers.{name}] needs a 'kind'")
        for mode in (self.full, self.quick):
            shared = sorted(set(self.evaluation_seeds(mode is self.quick)) & set(self.tuning.seeds))
            if shared:
                raise ParameterError(f"seed {shared[0]} is both a tuning and an evaluation seed (no "
                                 "controller may be scored on the runs it was tuned on)")

    def path(self, relative: str) -> Path:
        """A file named in the manifest, resolved from the manifest's directory."""
        p = Path(relative)
        return p if p.is_absolute() or self.base_dir is None else self.base_dir / p

    def mode(self, quick: bool) -> ModeSpec:
        """The overrides of the quick or the full mode."""
        return self.quick if quick else self.full

    def evaluation_seeds(self, quick: bool) -> list[int]:
        """Noise seeds of the evaluation runs in this mode."""
        seeds = self.mode(quick).evaluation_seeds
        return list(self.evaluation.seeds if seeds is None else seeds)

    def controllers_for(self, experiment: str, quick: bool) -> list[str]:
        """Controllers run on ``experiment`` in this mode."""
        chosen = self.mode(quick).controllers.get(experiment)
        return list(self.experiments[experiment].controllers if chosen is None else chosen)


def load_manifest(path: str | Path = DEFAULT_MANIFEST) -> Manifest:
    """Read and check a reproduction manifest (file names inside are relative to it).

    Parameters
    ----------
    path : str or Path
        The manifest TOML (default: :data:`DEFAULT_MANIFEST`, the shipped ``paper/reproduce.toml``).

    Raises
    ------
    ConfigError
        Missing file, invalid TOML, a bad key (named), or a scenario file that does not exist.
    """
    path = Path(path)

    def build(data: dict) -> Manifest:
        manifest = from_dict(Manifest, data)
        manifest.base_dir = path.parent
        files = {f"experiments.{exp}.scenario": spec.scenario
                 for exp, spec in manifest.experiments.items()}
        files["identification.scenario"] = manifest.identification.scenario
        for name in ("full", "quick"):
            tuned = getattr(manifest, name).tuned
            if tuned is not None:
                files[f"{name}.tuned"] = tuned
        for key, file in files.items():
            if not manifest.path(file).exists():
                raise ConfigError(f"'{key}': no file {file!r}")
        return manifest

    return load_config(path, build)
