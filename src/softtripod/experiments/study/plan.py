"""Study files (shipped: ``studies/*.toml`` of :mod:`softtripod.scenarios`) and their runs.

A study crosses scenarios x controllers x design points x seeds. The design points are drawn from
the ``[factors]`` (:mod:`.factors`): every combination of the listed levels (``method = "grid"``),
or ``points`` points of a Latin hypercube (``method = "lhs"``, :class:`scipy.stats.qmc.LatinHypercube`
with a fixed seed) in which a range ``{ min, max }`` is sampled continuously and a list of levels
is stratified over its levels. Every design point runs with every scenario, every controller and
every seed, so that controllers are compared on the same plants, sensors and noise draws.

Each run is identified by a hash of everything it depends on (its factors, seed, scenario and
controller tables, and the content of every file its table names: a model TOML, a reduced model):
the results of a study that is run again are found by that id and skipped, and a file that
changed gives new runs.
"""

from __future__ import annotations

import copy
import dataclasses
import hashlib
import itertools
import json
import math
from pathlib import Path
from typing import Any, Literal

from ...config import from_dict, load_toml
from ...errors import ConfigError, ParameterError
from ..reproduce import _merge
from .factors import FACTORS, MODEL_FACTOR, SCENARIO_MODEL, apply_factors, nominal_factors

__all__ = ["Sampling", "QuickOverrides", "Study", "StudyRun", "load_study", "plan_runs",
           "design_points", "controller_tables", "run_id", "count_runs", "file_digests",
           "FEM_CONDENSED"]

#: The ``[models]`` value computed by the sweep: the FEM tripod condensed at the run's u0.
FEM_CONDENSED = "fem-condensed"


@dataclasses.dataclass(frozen=True)
class Sampling:
    """The ``[sampling]`` table.

    Parameters
    ----------
    method : {"grid", "lhs"}
        Every combination of levels, or a Latin hypercube.
    points : int, optional
        lhs: number of design points (>= 1).
    seed : int
        lhs: seed of the design (>= 0).
    seeds : list of int
        Noise seeds (``run.seed`` and ``sensor.seed``); every design point runs once per seed.
    """

    method: Literal["grid", "lhs"] = "grid"
    points: int | None = None
    seed: int = 0
    seeds: list[int] = dataclasses.field(default_factory=lambda: [0])

    def __post_init__(self):
        if self.method == "lhs" and (self.points is None or self.points < 1):
            raise ParameterError("method = \"lhs\" needs 'points' >= 1")
        if self.method == "grid" and self.points is not None:
            raise ParameterError("'points' applies only to method = \"lhs\"")
        if not self.seeds or any(isinstance(s, bool) or not isinstance(s, int) or s < 0
                                 for s in self.seeds) or len(set(self.seeds)) != len(self.seeds):
            raise ParameterError(f"'seeds' must be distinct integers >= 0; got {self.seeds!r}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise ParameterError(f"'seed' (of the design) must be an integer >= 0; got "
                                 f"{self.seed!r}")
        if self.points is not None and (isinstance(self.points, bool)
                                        or not isinstance(self.points, int)):
            raise ParameterError(f"'points' must be an integer; got {self.points!r}")


@dataclasses.dataclass(frozen=True)
class QuickOverrides:
    """The ``[quick]`` table: what ``--quick`` replaces.

    Parameters
    ----------
    points : int, optional
        lhs design points.
    seeds : list of int, optional
        Noise seeds.
    duration_s : float, optional
        Simulated time of every run, s.
    factors : dict, optional
        Factors whose levels replace the study's (others keep theirs).
    controllers : list of str, optional
        Run only these controllers.
    """

    points: int | None = None
    seeds: list[int] | None = None
    duration_s: float | None = None
    factors: dict[str, Any] = dataclasses.field(default_factory=dict)
    controllers: list[str] | None = None


@dataclasses.dataclass
class Study:
    """A study file (see the module notes and docs/experiments.md, "Robustness studies").

    Parameters
    ----------
    scenarios : list of str
        Scenario files, relative to the study file.
    name, description : str
        Labels.
    duration_s : float, optional
        Simulated time of every run, s (default: each scenario's).
    tuned : str, optional
        A tuned-parameters TOML (``[controllers.<name>]`` tables of keyword parameters, merged
        over the study's controller tables of the same name; its other tables and variants are
        ignored).
    controllers : dict
        Name -> ``[controller]`` table (replacing the scenario's); empty = the scenario's own,
        named "scenario".
    models : dict
        Name -> ``[model].source`` for the ``model`` factor ("paper", "synthetic", a model TOML
        relative to the study file, or "fem-condensed").
    factors : dict
        Factor -> list of levels or ``{ min, max }`` (lhs only).
    sampling : Sampling
        The design.
    compare : list of 2 str, optional
        The (10) and PID controllers of the verdicts (default: the first of kind "proposed" and
        the first of kind "pid").
    quick : QuickOverrides
        What ``--quick`` replaces.
    """

    scenarios: list[str]
    name: str = ""
    description: str = ""
    duration_s: float | None = None
    tuned: str | None = None
    controllers: dict[str, dict[str, Any]] = dataclasses.field(default_factory=dict)
    models: dict[str, str] = dataclasses.field(default_factory=dict)
    factors: dict[str, Any] = dataclasses.field(default_factory=dict)
    sampling: Sampling = dataclasses.field(default_factory=Sampling)
    compare: list[str] | None = None
    quick: QuickOverrides = dataclasses.field(default_factory=QuickOverrides)
    base_dir: Path = dataclasses.field(default=Path("."), init=False, repr=False)

    def path(self, relative: str) -> Path:
        """A path of the study file, resolved from its directory."""
        p = Path(relative)
        return p if p.is_absolute() else (self.base_dir / p).resolve()

    def with_quick(self) -> "Study":
        """The study with the ``[quick]`` overrides applied."""
        q = self.quick
        sampling = dataclasses.replace(
            self.sampling, points=q.points if q.points is not None else self.sampling.points,
            seeds=q.seeds if q.seeds is not None else self.sampling.seeds)
        controllers = self.controllers
        if q.controllers is not None:
            controllers = {name: self.controllers[name] for name in q.controllers}
        out = dataclasses.replace(self, sampling=sampling, controllers=controllers,
                                  duration_s=q.duration_s or self.duration_s,
                                  factors={**self.factors, **q.factors})
        out.base_dir = self.base_dir
        out.check()
        return out

    def check(self) -> None:
        """Check what the dataclass types cannot (raises ConfigError naming the key)."""
        if not self.scenarios:
            raise ConfigError("'scenarios' must name at least one scenario file")
        for key, levels in self.factors.items():
            if key not in FACTORS:
                raise ConfigError(f"'factors.{key}' is not a factor; the factors are "
                                  f"{', '.join(FACTORS)}")
            _levels_of(key, levels, self.sampling.method)
        for level in _as_list(self.factors.get(MODEL_FACTOR, [])):
            if level != SCENARIO_MODEL and level not in self.models:
                raise ConfigError(f"'factors.model': {level!r} is not in [models] "
                                  f"({', '.join(sorted(self.models)) or 'empty'})")
        if self.duration_s is not None and not self.duration_s > 0:
            raise ConfigError(f"'duration_s' must be > 0; got {self.duration_s!r}")
        if self.quick.controllers is not None:
            bad = [c for c in self.quick.controllers if c not in self.controllers]
            if bad:
                raise ConfigError(f"'quick.controllers': {bad[0]!r} is not in [controllers]")
        if self.compare is not None:
            if len(self.compare) != 2 or any(c not in self.controller_names() for c in self.compare):
                raise ConfigError(f"'compare' must name two controllers of [controllers]; "
                                  f"got {self.compare!r}")

    def controller_names(self) -> list[str]:
        """The controllers' names ("scenario" when the study has no [controllers])."""
        return list(self.controllers) or ["scenario"]

    def compared(self) -> tuple[str, str] | None:
        """(controller (10), PID) of the verdicts, or None when the study has not both."""
        if self.compare is not None:
            return self.compare[0], self.compare[1]
        kinds = {name: table.get("kind") for name, table in self.controllers.items()}
        first = [next((n for n, k in kinds.items() if k == kind), None) for kind in ("proposed", "pid")]
        return None if None in first else (first[0], first[1])


def _as_list(levels) -> list:
    return levels if isinstance(levels, list) else []


def _levels_of(key: str, levels, method: str):
    """A list of levels, or a (min, max) range for lhs; ConfigError naming the key otherwise."""
    path = f"factors.{key}"
    factor = FACTORS[key]
    lower, upper = factor.lower, factor.upper
    span = f"in [{lower:g}, {upper:g}] {factor.unit}" if lower is not None else ""
    if isinstance(levels, dict):
        if set(levels) != {"min", "max"}:
            raise ConfigError(f"'{path}' must be a list of levels or {{ min, max }}; got {levels!r}")
        if method != "lhs":
            raise ConfigError(f"'{path}': a range {{ min, max }} needs sampling.method = \"lhs\" "
                              f"(a grid needs a list of levels)")
        if lower is None:
            raise ConfigError(f"'{path}' must list model names (a range applies to numbers); "
                              f"got {levels!r}")
        if not all(_is_number(levels[k]) for k in ("min", "max")):
            raise ConfigError(f"'{path}': min and max must be numbers; got {levels!r}")
        lo, hi = (float(levels["min"]), float(levels["max"]))
        if not (lower <= lo < hi <= upper):
            raise ConfigError(f"'{path}' must have {lower:g} <= min < max <= {upper:g} "
                              f"({factor.unit}); got {levels!r}")
        return (lo, hi)
    if not isinstance(levels, list) or not levels:
        raise ConfigError(f"'{path}' must be a non-empty list of levels or {{ min, max }}; "
                          f"got {levels!r}")
    if lower is None:
        if not all(isinstance(v, str) for v in levels):
            raise ConfigError(f"'{path}' must list model names; got {levels!r}")
        return list(levels)
    bad = next((v for v in levels if not (_is_number(v) and lower <= v <= upper)), None)
    if bad is not None:
        raise ConfigError(f"'{path}' must list numbers {span} (a physical range: see "
                          f"docs/experiments.md); got {bad!r}")
    return [float(v) for v in levels]


def _is_number(value) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def load_study(path: str | Path) -> Study:
    """Read and check a study file.

    Parameters
    ----------
    path : str or Path
        The study TOML.

    Raises
    ------
    ConfigError
        Missing file, invalid TOML, an unknown key or a bad value (named with its dotted key).
    """
    path = Path(path)
    data = load_toml(path)
    data.setdefault("name", path.stem)
    try:
        study = from_dict(Study, data)
        study.base_dir = path.resolve().parent
        study.check()
    except ConfigError as exc:
        raise ConfigError(f"{path}: {exc}") from exc
    return study


@dataclasses.dataclass(frozen=True)
class StudyRun:
    """One closed-loop run of a study (small and picklable: workers rebuild the plant from it).

    Parameters
    ----------
    run_id : str
        Hash of everything the run depends on.
    scenario, controller : str
        Names.
    seed : int
        Noise seed.
    factors : dict
        Every factor's value (the study's or the scenario's nominal one).
    data : dict
        The complete scenario table.
    base_dir : str
        Directory the table's relative paths start from.
    """

    run_id: str
    scenario: str
    controller: str
    seed: int
    factors: dict
    data: dict
    base_dir: str


def controller_tables(study: Study) -> dict[str, dict | None]:
    """Name -> [controller] table with the tuned parameters applied (None = the scenario's own).

    Parameters
    ----------
    study : Study
        The study.
    """
    if not study.controllers:
        return {"scenario": None}
    tuned = {}
    if study.tuned is not None:
        data = load_toml(study.path(study.tuned))
        tuned = data.get("controllers")
        if not isinstance(tuned, dict) or not all(isinstance(t, dict) for t in tuned.values()):
            raise ConfigError(f"'tuned': {study.tuned} must hold [controllers.<name>] tables of "
                              f"keyword parameters")
        # A reproduction's tuned file holds every variant: the study takes those it compares.
        if not set(tuned) & set(study.controllers):
            raise ConfigError(f"'tuned': {study.tuned} tunes none of the study's [controllers] "
                              f"({', '.join(study.controllers)}; it has {', '.join(tuned)})")
    return {name: _merge(table, tuned.get(name, {})) for name, table in study.controllers.items()}


def design_points(study: Study) -> list[dict]:
    """The design: a list of {factor: value} (levels of a grid, or an LHS of ``points`` points).

    Parameters
    ----------
    study : Study
        The study.
    """
    method = study.sampling.method
    names = list(study.factors)
    levels = [_levels_of(n, study.factors[n], method) for n in names]
    if not names:
        return [{}]
    if method == "grid":
        return [dict(zip(names, combo)) for combo in itertools.product(*levels)]
    from scipy.stats import qmc

    unit = qmc.LatinHypercube(d=len(names), seed=study.sampling.seed).random(study.sampling.points)
    points = []
    for row in unit:
        point = {}
        for name, lv, x in zip(names, levels, row):
            if isinstance(lv, tuple):
                point[name] = float(lv[0] + x * (lv[1] - lv[0]))
            else:
                point[name] = lv[min(int(x * len(lv)), len(lv) - 1)]
        points.append(point)
    return points


def run_id(payload: dict) -> str:
    """A 16-hex-digit hash of a JSON-ready ``payload`` (keys sorted)."""
    text = json.dumps(payload, sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def count_runs(study: Study) -> int:
    """How many runs :func:`plan_runs` would give (computed without planning them).

    Parameters
    ----------
    study : Study
        The study.
    """
    if study.sampling.method == "lhs":
        points = study.sampling.points
    else:
        points = math.prod(len(_levels_of(n, v, "grid")) for n, v in study.factors.items())
    return (points * len(study.scenarios) * len(study.controller_names())
            * len(study.sampling.seeds))


def file_digests(data, base_dir: Path, _cache: dict | None = None) -> dict[str, str]:
    """Path -> SHA-256 (16 hex digits) of every existing file a scenario table names.

    Every string value of the (nested) table that names an existing file, relative to
    ``base_dir`` or absolute, counts: model TOMLs, reduced models, tuned files. A run's id
    includes them, so that a changed file gives new runs (and its old results are not reused).

    Parameters
    ----------
    data : dict
        A scenario table.
    base_dir : Path
        Directory relative paths start from.
    """
    cache = {} if _cache is None else _cache
    out = {}

    def visit(value):
        if isinstance(value, dict):
            for v in value.values():
                visit(v)
        elif isinstance(value, list):
            for v in value:
                visit(v)
        elif isinstance(value, str) and value and len(value) < 4096 and ("." in value
                                                                          or "/" in value):
            path = Path(value)
            path = path if path.is_absolute() else Path(base_dir) / path
            key = str(path)
            if key not in cache:
                try:
                    cache[key] = (hashlib.sha256(path.read_bytes()).hexdigest()[:16]
                                  if path.is_file() else None)
                except OSError:
                    cache[key] = None
            if cache[key] is not None:
                out[value] = cache[key]

    visit(data)
    return out


def plan_runs(study: Study, models: dict[str, str]) -> list[StudyRun]:
    """Every run of the study, in a fixed order (scenario, design point, seed, controller).

    Parameters
    ----------
    study : Study
        The study (with ``--quick`` overrides applied if wanted).
    models : dict
        Model name -> resolved ``[model].source`` (absolute paths; "fem-condensed" already computed).
    """
    controllers = controller_tables(study)
    points = design_points(study)
    digests: dict = {}
    runs = []
    for scenario_file in study.scenarios:
        path = study.path(scenario_file)
        base = load_toml(path)
        name = str(base.get("name", path.stem))
        base["name"] = name
        if study.duration_s is not None:
            base.setdefault("run", {})["duration_s"] = study.duration_s
        nominal = nominal_factors(base)
        for point in points:
            table = apply_factors(base, point, models)
            factors = {**nominal, **point}
            for seed in study.sampling.seeds:
                seeded = copy.deepcopy(table)
                seeded.setdefault("run", {})["seed"] = int(seed)
                seeded.setdefault("sensor", {})["seed"] = int(seed)
                for ctrl, ctrl_table in controllers.items():
                    data = copy.deepcopy(seeded)
                    if ctrl_table is not None:
                        data["controller"] = copy.deepcopy(ctrl_table)
                        data.pop("differentiator", None)
                    data["name"] = f"{name}/{ctrl}"
                    rid = run_id({"scenario": name, "controller": ctrl, "seed": int(seed),
                                  "factors": factors, "data": data,
                                  "files": file_digests(data, path.parent, digests)})
                    runs.append(StudyRun(rid, name, ctrl, int(seed), factors, data, str(path.parent)))
    return runs
