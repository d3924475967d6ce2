"""The suite file: which teams, tasks, control cases and seeds; checked whole at load.

A control case is a way of choosing the driver, run on the same test seeds as every other:
``solo`` (each driver alone), ``task-best`` (per-task choice: the better solo driver for each
task, picked on calibration seeds), ``random``, ``sac`` (trained per training seed, evaluated
greedily), ``sac-first`` (the same trained SAC policy frozen after its first decision of each
episode), ``sb3``, and the in-process references ``lookahead`` (causal bound) and ``oracle``
(clairvoyant bound).

Paths in a suite file (team files, a scenario file, the ``*_path`` and ``*_dir`` settings of
the ``[sac]`` table) are relative to the suite file, not to the working directory, so that a
suite runs the same from anywhere.
"""

from __future__ import annotations

import tomllib
from dataclasses import MISSING, dataclass, field
from pathlib import Path
from typing import Any, NoReturn

from experiments.seeds import CALIBRATION_SEEDS, check_training_seeds
from experiments.suite.curves import CURVE_PER_TASK, CURVE_POINTS
from protocol import ASKING_RULES
from protocol.keys import check_id
from sim_server.config import is_int
from sim_server.episodes import Scenario, load_scenario
from sim_server.teams import load_team

CONTROLS = ("solo", "task-best", "random", "sac", "sac-first", "sb3", "lookahead", "oracle")
NON_INFERIORITY = 0.05  # points: "not worse than the error-free solo driver by more than 5"
# The per-task choice's seeds: the first 200 calibration seeds (experiments.seeds), never test seeds.
TASK_BEST_SEEDS = (CALIBRATION_SEEDS.start, CALIBRATION_SEEDS.start + 200)
TRAIN_SEED_STRIDE = 10_000  # training seed k trains from train_seed0 + k * this
PATH_SUFFIXES = ("_path", "_dir")  # the [sac] settings that name files or folders


def check_team_names(teams: list[str]) -> None:
    """Each team loads, and its name can be a folder of ``out/cells/``: key-safe, not hidden
    (no ``..``), and no two teams of a suite share one (their cells would be one folder)."""
    seen: dict[str, str] = {}
    for team in teams:
        name = load_team(team).name
        check_id(name, f"team {team!r}: its name")
        if name.startswith("."):
            raise ValueError(f"team {team!r}: its name {name!r} may not start with '.'")
        if name in seen:
            raise ValueError(f"teams {seen[name]!r} and {team!r} have the same name {name!r}")
        seen[name] = team


def check_sac_table(sac: dict[str, Any]) -> None:
    """The ``[sac]`` table: SACConfig's settings, checked as the manager will check them (so
    torch is imported: a suite with SAC needs it anyway)."""
    try:
        from manager_agent.policies.sac import SACConfig
    except ImportError as exc:
        raise ValueError(f"controls: 'sac' needs torch ({exc})") from None
    try:
        SACConfig.from_dict(sac)
    except ValueError as exc:
        raise ValueError(f"[sac]: {exc}") from None


def check_sim_args(args: list[str]) -> None:
    """``sim_args`` as sim-server will parse them (beside each cell's own arguments)."""
    from sim_server.cli import run_parser

    parser = run_parser("sim_args")

    def error(message: str) -> NoReturn:
        raise ValueError(f"sim_args {args}: {' '.join(message.split())}")

    parser.error = error  # type: ignore[method-assign]
    if parser.parse_args(args).no_context_estimate:
        # The in-process cells (per-task choice, references, learning curves) would show the
        # contexts the simulator cells hide: one run would compare two observations.
        error(
            "--no-context-estimate: the suite's in-process cells cannot follow it; run that "
            "ablation with sim-server and manager-agent directly"
        )


def _against(base: Path, value: object) -> object:
    """A relative path string resolved against ``base``; anything else as it is."""
    if isinstance(value, str) and value and not Path(value).is_absolute():
        return str(base / value)
    return value


def resolve_paths(raw: dict[str, Any], base: Path) -> dict[str, Any]:
    """The suite's keys with every path made relative to ``base`` (the suite file's folder):
    a team or scenario given as a ``.toml`` file (a name stays a name), and the ``[sac]``
    settings named ``*_path`` or ``*_dir``."""
    out = dict(raw)
    teams = out.get("teams")
    if isinstance(teams, list):
        out["teams"] = [
            _against(base, t) if isinstance(t, str) and t.endswith(".toml") else t for t in teams
        ]
    scenario = out.get("scenario")
    if isinstance(scenario, str) and scenario.endswith(".toml"):
        out["scenario"] = _against(base, scenario)
    sac = out.get("sac")
    if isinstance(sac, dict):
        out["sac"] = {
            k: _against(base, v) if k.endswith(PATH_SUFFIXES) else v for k, v in sac.items()
        }
    return out


def _executor_ok(table: object) -> bool:
    if not isinstance(table, dict):
        return False
    kind = table.get("kind", "local")
    allowed = {"local": {"kind", "workers"}, "ray": {"kind", "address"}}.get(kind)
    if allowed is None or not set(table) <= allowed:
        return False
    if kind == "local":
        return is_int(table.get("workers", 0))
    return isinstance(table.get("address", "auto"), str)


@dataclass
class Suite:
    name: str
    teams: list[str]
    tasks: list[str]
    controls: list[str]
    test_seeds: tuple[int, int]
    train_seed0: int
    train_episodes: int
    training_seeds: list[int]
    oracle_budget: int
    sac: dict[str, Any] = field(default_factory=dict)
    asking_rule: str = "every_step"  # the simulator's and the references' (--asking-rule)
    # the drivers' detections in the observation (beyond the paper); the lookahead then knows
    # them too (its glances in progress keep their draws)
    observe_detections: bool = False
    calibration_seeds: tuple[int, int] = TASK_BEST_SEEDS  # [first, end): picks task-best
    lookahead_rollouts: int = 16  # K paired rollouts per driver at a contested point
    lookahead_screen: int = 4  # rollouts first at every point
    lookahead_holds: list[int] = field(default_factory=lambda: [0])  # continuations (steps)
    reference_processes: int = 0  # processes for the in-process references; 0: every core
    sb3_algo: str = "dqn"  # the optional "sb3" control: a Stable-Baselines3 manager
    sb3_timesteps: int = 20_000  # decisions it trains on, in-process through ManagerEnv
    curve_points: int = CURVE_POINTS  # learning-curve snapshots along each SAC training run
    curve_per_task: int = CURVE_PER_TASK  # validation episodes per task and curve point
    # ScenarioConfig keys, a built-in scenario's name ("grid") or a scenario file; {}: the paper's
    scenario: dict[str, Any] | str = field(default_factory=dict)
    # arguments added to every cell's sim-server command line (not recorded by resuming: a
    # setting that changes episodes needs its own --out)
    sim_args: list[str] = field(default_factory=list)
    # how the cells run: kind = "local" (workers = cells at once, 0: every core) or "ray"
    # (address = a Ray cluster's, "auto": the one this machine belongs to)
    executor: dict[str, Any] = field(default_factory=dict)
    source: str = ""

    def __post_init__(self) -> None:
        """Every field's type and range, so that a bad suite file fails at once, in one line."""

        def names(x: object) -> bool:
            return isinstance(x, list) and bool(x) and all(isinstance(v, str) for v in x)

        seeds, cal = self.test_seeds, self.calibration_seeds
        checks = {
            "name": (isinstance(self.name, str) and bool(self.name), "a non-empty string"),
            "teams": (names(self.teams), "a non-empty list of team names or files"),
            "tasks": (names(self.tasks), "a non-empty list of task names"),
            "controls": (
                names(self.controls) and set(self.controls) <= set(CONTROLS),
                f"a non-empty list drawn from {list(CONTROLS)}",
            ),
            "test_seeds": (
                len(seeds) == 2 and all(map(is_int, seeds)) and seeds[0] < seeds[1],
                "[first, end) with 0 <= first < end",
            ),
            "train_seed0": (is_int(self.train_seed0), "an integer >= 0"),
            "train_episodes": (is_int(self.train_episodes, 1), "an integer >= 1"),
            "training_seeds": (
                isinstance(self.training_seeds, list) and all(map(is_int, self.training_seeds)),
                "a list of integers >= 0",
            ),
            "oracle_budget": (is_int(self.oracle_budget, 1), "an integer >= 1"),
            "asking_rule": (self.asking_rule in ASKING_RULES, f"one of {list(ASKING_RULES)}"),
            "observe_detections": (isinstance(self.observe_detections, bool), "true or false"),
            "calibration_seeds": (
                len(cal) == 2
                and all(map(is_int, cal))
                and cal[0] < cal[1]
                and (len(seeds) != 2 or cal[1] <= seeds[0] or cal[0] >= seeds[1]),
                "[first, end) with 0 <= first < end, disjoint from test_seeds",
            ),
            "lookahead_rollouts": (is_int(self.lookahead_rollouts, 1), "an integer >= 1"),
            "lookahead_screen": (
                is_int(self.lookahead_screen, 1)
                and self.lookahead_screen <= self.lookahead_rollouts,
                "an integer in [1, lookahead_rollouts]",
            ),
            "lookahead_holds": (
                isinstance(self.lookahead_holds, list)
                and bool(self.lookahead_holds)
                and all(map(is_int, self.lookahead_holds))
                and len(set(self.lookahead_holds)) == len(self.lookahead_holds),
                "a non-empty list of distinct integers >= 0 (steps)",
            ),
            "reference_processes": (is_int(self.reference_processes), "an integer >= 0"),
            "curve_points": (is_int(self.curve_points, 1), "an integer >= 1"),
            "curve_per_task": (is_int(self.curve_per_task, 1), "an integer >= 1"),
            "sac": (isinstance(self.sac, dict), "a table"),
            "sb3_algo": (isinstance(self.sb3_algo, str), "a string"),
            "sb3_timesteps": (is_int(self.sb3_timesteps, 1), "an integer >= 1"),
            "sim_args": (
                isinstance(self.sim_args, list) and all(isinstance(a, str) for a in self.sim_args),
                "a list of strings (sim-server arguments)",
            ),
            "executor": (
                _executor_ok(self.executor),
                'a table: kind = "local" (workers = N >= 0) or "ray" (address = "auto" or host:port)',
            ),
            "scenario": (
                isinstance(self.scenario, dict | str),
                "a table of ScenarioConfig keys, a built-in scenario's name or a .toml file",
            ),
        }
        for key, (ok, want) in checks.items():
            if not ok:
                raise ValueError(f"{key} must be {want}, got {getattr(self, key)!r}")
        needs = {"task-best": "solo", "sac-first": "sac", "lookahead": "solo"}
        for control, needed in needs.items():
            if control in self.controls and needed not in self.controls:
                raise ValueError(f"controls: {control!r} needs {needed!r}")
        for k in self.training_seeds:  # training never sees a test, calibration or validation seed
            check_training_seeds(self.training_seed_range(k))
        if not set(range(*self.calibration_seeds)) <= set(CALIBRATION_SEEDS):
            cal = CALIBRATION_SEEDS
            raise ValueError(f"calibration_seeds must lie in {cal.start}..{cal.stop - 1}")

    @classmethod
    def load(cls, path: Path) -> Suite:
        try:
            text = path.read_text(encoding="utf-8")
        except UnicodeDecodeError as exc:
            raise ValueError(f"suite {path}: not UTF-8 text ({exc.reason})") from None
        try:
            raw = tomllib.loads(text)
        except tomllib.TOMLDecodeError as exc:
            raise ValueError(f"suite {path}: not valid TOML: {exc}") from None
        known = set(cls.__dataclass_fields__) - {"source"}
        unknown = sorted(set(raw) - known)
        if unknown:
            renamed = (
                " (the references' `workers` is now `reference_processes`)"
                if "workers" in unknown
                else ""
            )
            raise ValueError(
                f"suite {path}: unknown key(s) {unknown}{renamed}; known: {sorted(known)}"
            )
        missing = sorted(
            k
            for k, f in cls.__dataclass_fields__.items()
            if k not in raw and f.default is MISSING and f.default_factory is MISSING
        )
        if missing:
            raise ValueError(f"suite {path}: missing key(s) {missing}")
        pairs = {
            k: tuple(raw[k]) if isinstance(raw[k], list) else ()
            for k in ("test_seeds", "calibration_seeds")
            if k in raw
        }
        raw = resolve_paths(raw, path.parent)
        try:
            suite = cls(**{**raw, **pairs, "source": text})
        except ValueError as exc:
            raise ValueError(f"suite {path}: {exc}") from None
        try:  # fail now, not an hour in
            check_team_names(suite.teams)
            if "sac" in suite.controls:
                check_sac_table(suite.sac)
            check_sim_args(suite.sim_args)
        except ValueError as exc:
            raise ValueError(f"suite {path}: {exc}") from None
        offered = suite.build_scenario().tasks
        missing = [t for t in suite.tasks if t not in offered]
        if missing:
            raise ValueError(f"suite {path}: task(s) {missing} not offered by its map: {offered}")
        return suite

    def build_scenario(self) -> Scenario:
        return Scenario(load_scenario(self.scenario or None))

    @property
    def seeds_arg(self) -> str:
        return f"{self.test_seeds[0]}:{self.test_seeds[1]}"

    @property
    def n_test(self) -> int:
        return (self.test_seeds[1] - self.test_seeds[0]) * len(self.tasks)

    def training_seed_range(self, k: int) -> range:
        """The episode seeds a SAC cell of training seed ``k`` trains on: whole seeds (each
        over every task), ``train_episodes`` at least, from ``train_seed0 + 10,000 k``."""
        first = self.train_seed0 + TRAIN_SEED_STRIDE * k
        return range(first, first + -(-self.train_episodes // len(self.tasks)))

    @property
    def training_episodes(self) -> int:
        """Episodes a SAC cell trains for (whole seeds, each over every task)."""
        return len(self.training_seed_range(0)) * len(self.tasks)
