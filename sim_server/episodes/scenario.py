"""The experiment's scenario: a team car with a task at one junction and background cars
whose routes cross or merge with the team's, placed so that they meet it (on a grid: at every
traffic junction the team's path crosses, see :meth:`Scenario.layout`).

The junction is a registered map (``ScenarioConfig.map``: the paper's ``four_way`` by default,
``t_junction``, or one of your own, see :mod:`sim_server.roads.maps`); the tasks are the
maneuvers its team arm offers. A scenario file is TOML with ScenarioConfig's keys, read by
:func:`~sim_server.episodes.scenario_config.load_scenario`.

Everything random here is drawn once, at reset, from the episode seed (a numpy Generator is fine
for a handful of draws); per-step randomness lives in the counter-based detection draws.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from sim_server.cars.car import Car
from sim_server.cars.interaction import meetings_between
from sim_server.config import import_plugins
from sim_server.drivers.driver import Neighbour
from sim_server.drivers.rule_based import RuleBasedPolicy, speed_keeping_action
from sim_server.drivers.speed_plan import speed_plan
from sim_server.episodes.scenario_config import ScenarioConfig
from sim_server.parameters import DrivingParams
from sim_server.perception import CarView, make_context
from sim_server.roads import Route, build_map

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

_POLICY = RuleBasedPolicy()  # the error-free rule-based driver of the timing reference


@dataclass
class Layout:
    """One episode's initial condition: everything the reset drew."""

    task: str
    cars: list[Car]
    s_goal: float
    max_steps: int
    meetings: dict[tuple[int, int], tuple] = field(default_factory=dict)


def free_flow_time(path: Route, s0: float, v0: float, s_target: float, p: DrivingParams) -> float:
    """Seconds a car alone needs from (s0, v0) to s_target under the speed-keeping rule.

    The definition; the layout runs :meth:`SpeedPlan.free_flow_time
    <sim_server.drivers.speed_plan.SpeedPlan.free_flow_time>`, the same loop on precomputed
    section changes, bit-identical (tests/sim/test_speed_plan.py)."""
    s, v, t = s0, v0, 0.0
    limit = 10_000
    while s < s_target and limit:
        a = speed_keeping_action(path, s, v, p)
        v = max(0.0, v + a * p.dt)
        s += v * p.dt
        t += p.dt
        limit -= 1
    return t


def _start_for_arrival(
    path: Route, s_conflict: float, v0: float, target_t: float, p, late_entry: bool = False
) -> float:
    """Start position from which a free-flowing car reaches s_conflict after target_t seconds
    (bisection: the arrival time falls monotonically with the start position). One that would
    arrive early from its path's start starts there, or with ``late_entry`` behind it (s < 0:
    on the road beyond the map's boundary, entering the map later)."""
    lo, hi = 0.0, max(0.0, s_conflict - 1.0)
    flow = speed_plan(path, p).free_flow_time
    if flow(lo, v0, s_conflict) <= target_t:
        if not late_entry:
            return lo
        lo, hi = min(0.0, s_conflict - max(v0, p.v_max_straight) * target_t - 1.0), 0.0
    for _ in range(12):
        mid = 0.5 * (lo + hi)
        if flow(mid, v0, s_conflict) > target_t:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


def _team_arrivals(team: Car, others: list[Car], goals: list[float], p) -> list[float]:
    """Seconds until the team car, driven error-free among ``others`` (who give way to each
    other and follow it, as in an episode), reaches each of ``goals`` on its path."""
    cars = [replace(team)] + [replace(o) for o in others]
    meetings = {
        (a.id, b.id): meetings_between(a.path, b.path) for a in cars for b in cars if a is not b
    }
    sight = make_context({"kind": "none"})
    arrivals: dict[float, float] = {}
    for step in range(1, 10_000):
        views = {x.id: CarView(*x.path.pose(x.s), x.length, x.width, x.color, x.id) for x in cars}
        actions = []
        for me in cars:
            bg = not me.is_team  # the team gives way to all; background cars follow it only
            nbs = [
                Neighbour(o, meetings[(me.id, o.id)], bg and not o.is_team, bg and o.is_team)
                for o in cars
                if o is not me and sight.detection_probability(views[me.id], views[o.id]) > 0.0
            ]
            actions.append(_POLICY.act(me, nbs, p))
        for me, a in zip(cars, actions, strict=True):
            me.advance(a, p.dt)
        cars = [x for x in cars if x.is_team or x.s < x.path.length]
        for g in goals:
            if g not in arrivals and cars[0].s >= g:
                arrivals[g] = step * p.dt
        if len(arrivals) == len(set(goals)):
            break
    flow = speed_plan(team.path, p).free_flow_time
    return [arrivals.get(g, flow(team.s, team.v, g)) for g in goals]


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
        # Where the team's path crosses several traffic junctions (a grid): candidates per
        # junction it crosses, the focus first, then in the order the team meets them: routes
        # through that junction from its other arms (straight across every other junction)
        # that cross or merge with the team's path inside it. One junction: the ones above.
        self.junction_candidates: dict[str, tuple[tuple[Any, list], ...]] = {}
        for task in self.tasks:
            team = self.paths[(c.team_arm, task)]
            road_map = self.road_map
            if len(getattr(road_map, "traffic_junctions", ())) <= 1:
                groups = [(road_map.junction.index, self.candidates[task])]
            else:
                crossed = dict(road_map.junctions_crossed(team))
                focus = road_map.junction.index
                order = sorted(crossed, key=lambda j, f=focus: j != f)  # the focus first
                groups = [(j, road_map.routes_meeting(team, j, crossed[j])) for j in order]
            self.junction_candidates[task] = tuple(groups)

    def crosses_junctions(self, task: str) -> bool:
        """True when the team's path for ``task`` crosses several traffic junctions (a grid):
        background cars are then timed to each, and may enter the map after the start."""
        return len(self.junction_candidates[task]) > 1

    def layout(
        self,
        task: str,
        seed: int,
        highlight: tuple[tuple[int, int, int], ...] = (),
        highlighted_cars: int | None = None,
    ) -> Layout:
        """One episode's start; ``highlight``: colours to paint ``highlighted_cars`` background
        cars each in (default: the config's ``highlighted_cars``). Where the team's path
        crosses several traffic junctions (a grid), the ``n_background`` cars are shared out
        over them and timed to each, and the time limit counts the error-free time through
        that traffic when longer than the free-flow time."""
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
        junctions = self.junction_candidates[task]
        groups = [options for _index, options in junctions]
        late_entry = len(groups) > 1
        n = min(c.n_background, sum(map(len, groups)))
        # Distinct entries (arms of the one junction), so background cars never start on one
        # another. Over several junctions each gets an even share: the focus takes its share
        # first (its question is the paper's), then the others one car at a time.
        orders = [list(rng.permutation(len(options))) for options in groups]
        share = -(-n // len(groups)) if groups else 0
        counts = [0] * len(groups)
        chosen: list[tuple[Any, Route, float, float]] = []
        where: list[int] = []  # the junction (group) of each chosen car
        used = {self.road_map.arm_entry(c.team_arm)} if late_entry else set()

        def take(k: int) -> bool:
            while orders[k] and len(chosen) < n and counts[k] < share:
                option = groups[k][orders[k].pop(0)]
                if option[0] not in used:
                    used.add(option[0])
                    chosen.append(option)
                    where.append(k)
                    counts[k] += 1
                    return True
            return False

        while groups and take(0):
            pass
        while any([take(k) for k in range(1, len(groups))]):
            pass
        # Colours from a stream of their own, so that a team with a blindness colour meets the
        # same layout (positions, speeds, routes) as any other team on the same seed.
        paint = np.random.default_rng([seed, 1])
        many = len(chosen) > len(PALETTE)  # more cars than colours: some share one
        colors = [
            PALETTE[int(i)] for i in paint.choice(len(PALETTE), size=len(chosen), replace=many)
        ]
        slots = paint.permutation(len(chosen))
        per = c.highlighted_cars if highlighted_cars is None else highlighted_cars
        for k, hl in enumerate(highlight):
            for slot in slots[k * per : (k + 1) * per]:
                jitter = paint.integers(-c.color_jitter, c.color_jitter + 1, size=3)
                colors[int(slot)] = tuple(
                    int(min(255, max(0, ch + j))) for ch, j in zip(hl, jitter, strict=True)
                )
        # Each car reaches its first meeting with the team within arrival_offset of the team's
        # arrival there: its free-flow arrival at the first junction it crosses (the paper's
        # rule), at a later one its arrival as an error-free driver among the cars of the
        # junctions before (the same for every team: the layout is the seed's alone).
        draws = [
            (float(rng.uniform(*c.background_speed)), float(rng.uniform(*c.arrival_offset)))
            for _ in chosen
        ]
        placed: dict[int, Car] = {}
        seen = sorted(range(len(groups)), key=lambda k: team_path.cells.index(junctions[k][0]))
        seen = seen if late_entry else [0]
        for rank, k in enumerate(seen):
            mine = [i for i in range(len(chosen)) if where[i] == k]
            goals = [chosen[i][2] for i in mine]
            if rank == 0:
                flow = speed_plan(team_path, p).free_flow_time
                arrivals = [flow(team.s, team.v, g) for g in goals]
            else:
                arrivals = _team_arrivals(team, list(placed.values()), goals, p)
            for i, t_team in zip(mine, arrivals, strict=True):
                _entry, path, _s_team_conf, s_bg_conf = chosen[i]
                v0, offset = draws[i]
                target = max(0.0, t_team + offset)
                s0 = _start_for_arrival(path, s_bg_conf, v0, target, p, late_entry)
                car = Car(i + 1, path, s0, v0, colors[i], False, p.car_length, p.car_width)
                placed[car.id] = car
        cars = [team] + [placed[i] for i in sorted(placed)]
        t_free = speed_plan(team_path, p).free_flow_time(team.s, team.v, s_goal)
        if late_entry:  # several junctions to wait at: the error-free time through them
            t_free = max(t_free, _team_arrivals(team, cars[1:], [s_goal], p)[0])
        max_steps = math.ceil(c.time_limit_factor * t_free / p.dt)
        pairs = [(a, b) for a in cars for b in cars if a.id != b.id]
        meetings = {(a.id, b.id): meetings_between(a.path, b.path) for a, b in pairs}
        return Layout(task, cars, s_goal, max_steps, meetings)
