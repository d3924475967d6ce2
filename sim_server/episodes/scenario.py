"""The experiment's scenario: a team car with a task at one junction and background cars
whose routes cross or merge with the team's, placed so that they meet it.

The junction is a registered map (``ScenarioConfig.map``: the paper's ``four_way`` by default,
``t_junction``, or one of your own, see :mod:`sim_server.roads.maps`); the tasks are the
maneuvers its team arm offers. A scenario file is TOML with ScenarioConfig's keys (and
``plugins``, the modules that register maps of your own), read by :func:`load_scenario`.

Everything random here is drawn once, at reset, from the episode seed (a numpy Generator is fine
for a handful of draws); per-step randomness lives in the counter-based detection draws.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path as FilePath
from typing import Any

import numpy as np

from sim_server.cars.car import Car
from sim_server.cars.interaction import meetings_between
from sim_server.config import import_plugins, is_int, is_number, read_toml
from sim_server.drivers.rule_based import speed_keeping_action
from sim_server.parameters import DrivingParams
from sim_server.roads import Route, build_map
from sim_server.scenarios import builtin_scenario_files

TASKS = ("left", "right", "straight")
ARMS = ("N", "E", "S", "W")
TEAM_COLOR = (30, 90, 200)
PALETTE = (
    (200, 30, 30),  # red
    (230, 200, 40),  # yellow
    (40, 160, 60),  # green
    (235, 235, 235),  # white
    (110, 110, 110),  # grey
    (150, 60, 200),  # purple
)


@dataclass(frozen=True)
class ScenarioConfig:
    """Defaults documented in docs/simulator.md. Ranges are uniform draws per episode."""

    plugins: tuple[str, ...] = ()  # modules imported first (maps of your own register there)
    map: str = "four_way"  # a registered junction map (sim_server.roads.maps)
    map_options: Mapping[str, Any] = field(default_factory=dict)  # e.g. {closed = "N"}
    cell_size: float = 40.0
    arm_cells: int = 1
    team_arm: str = "S"
    n_background: int = 2
    team_start: tuple[float, float] = (0.0, 10.0)  # m along the team's path
    team_speed: tuple[float, float] = (6.0, 9.5)  # m/s at the start
    background_speed: tuple[float, float] = (6.0, 9.5)
    arrival_offset: tuple[float, float] = (-2.0, 2.0)  # s: a background car's arrival at its
    # conflict point with the team, relative to the team's free-flow arrival there
    goal_before_end: float = 5.0  # m: the goal lies this far before the end of the team's path
    time_limit_factor: float = 2.0  # x the team's free-flow time from start to goal
    color_jitter: int = 12  # per channel, for cars given a highlighted colour
    highlighted_cars: int = 2  # background cars painted each highlighted (blindness) colour

    def __post_init__(self) -> None:
        """Check every field by the kind of its default, so that a bad scenario file is one
        clear error here rather than a TypeError deep in a layout draw."""
        for f in fields(self):
            value = getattr(self, f.name)
            default = ScenarioConfig.__dataclass_fields__[f.name].default
            problem = _field_problem(f.name, value, default)
            if problem:
                raise ValueError(f"{f.name} {problem}, got {value!r}")
            if isinstance(value, list):  # a range or plugins given as a list: keep it frozen
                object.__setattr__(self, f.name, tuple(value))

    @classmethod
    def from_mapping(cls, values: Mapping[str, Any]) -> ScenarioConfig:
        known = set(cls.__dataclass_fields__)
        unknown = sorted(set(values) - known)
        if unknown:
            raise ValueError(f"unknown scenario parameter(s) {unknown}; known: {sorted(known)}")
        return cls(**values)

    def to_mapping(self) -> dict[str, Any]:
        """Plain JSON data (lists, not tuples), so it compares equal to the same scenario read
        back from a results file; ``from_mapping`` reads it back."""
        return json.loads(json.dumps({**asdict(self), "map_options": dict(self.map_options)}))


def _field_problem(name: str, value: object, default: object) -> str | None:
    """What is wrong with ``value`` for a field whose default is ``default`` (None: nothing)."""
    if name == "plugins":
        ok = isinstance(value, tuple | list) and all(isinstance(m, str) for m in value)
        return None if ok else "must be a list of module names"
    if name == "map_options":
        return None if isinstance(value, Mapping) else "must be a table of the map's parameters"
    if name == "time_limit_factor":
        return None if is_number(value) and value > 0 else "must be a number > 0"
    if isinstance(default, str):
        return None if isinstance(value, str) and value else "must be a non-empty string"
    if isinstance(default, bool):
        return None if isinstance(value, bool) else "must be true or false"
    if isinstance(default, int):
        return None if is_int(value) else "must be an integer >= 0"
    if isinstance(default, float):
        return None if is_number(value) and value >= 0 else "must be a number >= 0"
    if isinstance(default, tuple):  # a range [lo, hi]
        ok = (
            isinstance(value, tuple | list)
            and len(value) == 2
            and all(is_number(x) for x in value)
            and value[0] <= value[1]
        )
        return None if ok else "must be a range [lo, hi] of two numbers, lo <= hi"
    return None


def load_scenario(source: str | FilePath | Mapping[str, Any] | None) -> ScenarioConfig:
    """A scenario by built-in name (``sim_server/scenarios``), from a TOML file's path, from a
    mapping of its keys, or the default (None).

    ``plugins = ["my_project.maps"]`` in either is imported here, so a map it registers can be
    named. Every error is a one-line ValueError naming the file."""
    if source is None:
        return ScenarioConfig()
    where = "scenario"
    if isinstance(source, Mapping):
        values = dict(source)
    else:
        builtin = builtin_scenario_files()
        if str(source) in builtin:
            source = builtin[str(source)]
        elif not str(source).endswith(".toml") and not FilePath(source).exists():
            raise ValueError(
                f"unknown scenario {source!r}; built-in scenarios: {sorted(builtin)} "
                "(or pass a .toml path)"
            )
        where = f"scenario file {source}"
        values = read_toml(source, "scenario file")
    try:
        config = ScenarioConfig.from_mapping(values)
        import_plugins(config.plugins)
        return config
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{where}: {exc}") from None


@dataclass
class Layout:
    """One episode's initial condition: everything the reset drew."""

    task: str
    cars: list[Car]
    s_goal: float
    max_steps: int
    meetings: dict[tuple[int, int], tuple] = field(default_factory=dict)


def free_flow_time(path: Route, s0: float, v0: float, s_target: float, p: DrivingParams) -> float:
    """Seconds a car alone needs from (s0, v0) to s_target under the speed-keeping rule."""
    s, v, t = s0, v0, 0.0
    limit = 10_000
    while s < s_target and limit:
        a = speed_keeping_action(path, s, v, p)
        v = max(0.0, v + a * p.dt)
        s += v * p.dt
        t += p.dt
        limit -= 1
    return t


def _start_for_arrival(path: Route, s_conflict: float, v0: float, target_t: float, p) -> float:
    """Start position from which a free-flowing car reaches s_conflict after target_t seconds
    (bisection: the arrival time falls monotonically with the start position)."""
    lo, hi = 0.0, max(0.0, s_conflict - 1.0)
    if free_flow_time(path, lo, v0, s_conflict, p) <= target_t:
        return lo
    for _ in range(12):
        mid = 0.5 * (lo + hi)
        if free_flow_time(path, mid, v0, s_conflict, p) > target_t:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


class Scenario:
    """Builds the map once; ``layout(task, seed, highlight)`` draws one episode's start.

    ``tasks`` are the maneuvers the map offers from the team's arm, in TASKS order (all three
    on the four-way junction)."""

    def __init__(self, config: ScenarioConfig | None = None, params: DrivingParams | None = None):
        self.config = config or ScenarioConfig()
        self.params = params or DrivingParams()
        c = self.config
        import_plugins(c.plugins)  # recorded with the scenario: a replay imports them too
        self.road_map = build_map(
            c.map, cell_size=c.cell_size, arm_cells=c.arm_cells, **dict(c.map_options)
        )
        arms = self.road_map.arms
        if c.team_arm not in arms:
            raise ValueError(f"team_arm must be one of the map's arms {arms}, got {c.team_arm!r}")
        offered = self.road_map.intersection_paths
        # In ARMS x TASKS order: the background draws below depend on this order.
        self.paths: dict[tuple[str, str], Route] = {
            (arm, m): offered[(arm, m)] for arm in ARMS for m in TASKS if (arm, m) in offered
        }
        self.tasks: tuple[str, ...] = tuple(t for t in TASKS if (c.team_arm, t) in self.paths)
        for task in self.tasks:  # the team must start before its goal, whatever the draw
            goal = self.paths[(c.team_arm, task)].length - c.goal_before_end
            if c.team_start[1] >= goal:
                raise ValueError(
                    f"the {task} path from arm {c.team_arm} puts the goal at {goal:.1f} m, not "
                    f"beyond team_start {list(c.team_start)}: shorten goal_before_end or "
                    "team_start, or lengthen the arms"
                )
        # Background candidates per task: routes from the other arms that cross or merge with
        # the team's path ahead of its start.
        self.candidates: dict[str, list[tuple[str, Route, float, float]]] = {}
        for task in self.tasks:
            team = self.paths[(c.team_arm, task)]
            options = []
            for (arm, _maneuver), path in self.paths.items():
                if arm == c.team_arm:
                    continue
                meetings = meetings_between(team, path)
                if meetings:
                    first = meetings[0]
                    options.append((arm, path, first.a0, first.b0))
            self.candidates[task] = options

    def layout(
        self,
        task: str,
        seed: int,
        highlight: tuple[tuple[int, int, int], ...] = (),
        highlighted_cars: int | None = None,
    ) -> Layout:
        """One episode's start; ``highlight``: colours to paint ``highlighted_cars`` background
        cars each in (default: the config's ``highlighted_cars``)."""
        if task not in self.tasks:
            raise ValueError(
                f"task {task!r} is not offered from arm {self.config.team_arm} of map "
                f"{self.config.map!r}; tasks: {list(self.tasks)}"
            )
        c, p = self.config, self.params
        rng = np.random.default_rng(seed)
        team_path = self.paths[(c.team_arm, task)]
        s_goal = team_path.length - c.goal_before_end
        team = Car(
            id=0,
            path=team_path,
            s=float(rng.uniform(*c.team_start)),
            v=float(rng.uniform(*c.team_speed)),
            color=TEAM_COLOR,
            is_team=True,
            length=p.car_length,
            width=p.car_width,
        )
        options = self.candidates[task]
        n = min(c.n_background, len(options))
        # Distinct entry arms, so background cars never start on one another.
        order = rng.permutation(len(options))
        chosen, arms = [], set()
        for k in order:
            arm = options[k][0]
            if arm in arms:
                continue
            arms.add(arm)
            chosen.append(options[k])
            if len(chosen) == n:
                break
        # Colours from a stream of their own, so that a team with a blindness colour meets the
        # same layout (positions, speeds, routes) as any other team on the same seed.
        paint = np.random.default_rng([seed, 1])
        colors = [
            PALETTE[int(i)] for i in paint.choice(len(PALETTE), size=len(chosen), replace=False)
        ]
        slots = paint.permutation(len(chosen))
        per = c.highlighted_cars if highlighted_cars is None else highlighted_cars
        for k, hl in enumerate(highlight):
            for slot in slots[k * per : (k + 1) * per]:
                jitter = paint.integers(-c.color_jitter, c.color_jitter + 1, size=3)
                colors[int(slot)] = tuple(
                    int(min(255, max(0, ch + j))) for ch, j in zip(hl, jitter, strict=True)
                )
        cars = [team]
        for i, (_arm, path, s_team_conf, s_bg_conf) in enumerate(chosen, start=1):
            v0 = float(rng.uniform(*c.background_speed))
            t_team = free_flow_time(team_path, team.s, team.v, s_team_conf, p)
            target = max(0.0, t_team + float(rng.uniform(*c.arrival_offset)))
            s0 = _start_for_arrival(path, s_bg_conf, v0, target, p)
            cars.append(Car(i, path, s0, v0, colors[i - 1], False, p.car_length, p.car_width))
        t_free = free_flow_time(team_path, team.s, team.v, s_goal, p)
        max_steps = math.ceil(c.time_limit_factor * t_free / p.dt)
        meetings = {
            (a.id, b.id): meetings_between(a.path, b.path)
            for a in cars
            for b in cars
            if a.id != b.id
        }
        return Layout(task, cars, s_goal, max_steps, meetings)
