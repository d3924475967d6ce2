"""The manager's observation at a decision point, as a fixed-size vector with a name and a unit
for every entry (sent once in the protocol's hello).

It is the manager's own error-free view (docs/design.md, "What the manager observes"): the team car, every
other car with its colour and how its path meets the team's, the estimate of how each driver
perceives (context kind and severity; zeros when switched off, the ablation), the cues that
fired and the current driver. Never the drivers' actions; their detections only with
``observe_detections``, an option beyond the paper's external-observation assumption: for
each driver and car, whether that driver detects it at this step (its draw, held for its
glance, which a causal manager otherwise cannot know).
Scales keep entries near [-1, 1]: distances over ``DIST`` m, times over ``TIME`` s, speeds over
the straight-section limit ``v_max_straight`` (9.5 m/s by default). Every unit string says its
scale before the first ": " and what the entry is after it (protocol/README.md, "obs").
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

from protocol import CUES
from protocol.perception import ZEROED_UNIT
from sim_server.cars.interaction import CROSS, closest_contact
from sim_server.episodes.scenario import TASKS
from sim_server.perception import CONTEXT_FEATURE_NAMES, context_features
from sim_server.perception.features import CONTEXT_FEATURE_UNITS
from sim_server.roads.geometry import Section

if TYPE_CHECKING:
    from sim_server.episodes.episode import Episode
    from sim_server.episodes.scenario import Scenario
    from sim_server.teams import Team

DIST = 50.0  # m, the scale of every distance (the default sensing radius's length)
TIME = 10.0  # s, the scale of arrival times
SECTIONS = tuple(s.name.lower() for s in Section)  # in Section's order: a one-hot's index
SECTION_KINDS = {"straight": "no turn", "left": "a left turn", "right": "a right turn"}
#: Each other car's entries: (name, unit). A unit string is the unit or scale before the first
#: ": " (``bool`` 0/1, ``1`` a plain number, ``m/50`` metres over 50, ...), then what it is.
#: ``{v}`` is the speed scale, v_max_straight in m/s.
_CAR_FIELDS = (
    ("present", "bool: 1 while car k drives on the map (0: gone or none, and so is every entry)"),
    ("rel_x", f"m/{DIST:g}: car's position ahead of the team car (team frame), clipped to [-1, 1]"),
    ("rel_y", f"m/{DIST:g}: car's position left of the team car (team frame), clipped to [-1, 1]"),
    ("rel_heading_cos", "1: cosine of the car's heading minus the team car's"),
    ("rel_heading_sin", "1: sine of the car's heading minus the team car's"),
    ("speed", "(m/s)/{v}: the car's speed over v_max_straight"),
    ("color_r", "1/255: red component of the car's colour"),
    ("color_g", "1/255: green component of the car's colour"),
    ("color_b", "1/255: blue component of the car's colour"),
    ("crosses", "bool: 1 when the car's path crosses or merges into the team's ahead"),
    ("shares", "bool: 1 when the car is on a lane it shares with the team car"),
    ("distance", f"m/{DIST:g}: the pair's interaction distance, clipped to [0, 1] (1 = none)"),
    (
        "team_to_conflict",
        f"m/{DIST:g}: team car's distance to the conflict point, clipped to [-1, 1] "
        "(< 0: past it; 1 = none)",
    ),
    (
        "car_to_conflict",
        f"m/{DIST:g}: car's distance to the conflict point, clipped to [-1, 1] "
        "(< 0: past it; 1 = none)",
    ),
    (
        "team_eta",
        f"s/{TIME:g}: team car's time to the conflict point at its speed, clipped to [0, 1] "
        "(0 = there or past; 1 = never or none)",
    ),
    (
        "car_eta",
        f"s/{TIME:g}: car's time to the conflict point at its speed, clipped to [0, 1] "
        "(0 = there or past; 1 = never or none)",
    ),
)


#: The one-hot entries, made once: a section's and a task's.
_SECTION_HOT = tuple(
    tuple(1.0 if section == i else 0.0 for i in range(len(SECTIONS)))
    for section in range(len(SECTIONS))
)
_TASK_HOT = {task: tuple(1.0 if task == t else 0.0 for t in TASKS) for task in TASKS}


def _clip(x: float, lo: float = -1.0, hi: float = 1.0) -> float:
    return lo if x < lo else (hi if x > hi else x)


def _eta(ahead: float, v: float) -> float:
    if ahead <= 0.0:
        return 0.0
    return _clip(ahead / v / TIME, 0.0, 1.0) if v > 0.05 else 1.0


class ObservationBuilder:
    """The manager's observation of one team in one scenario: its layout (``names``, ``units``,
    what the hello declares) and ``observe(episode, fired)``, the vector at a decision point."""

    def __init__(
        self,
        scenario: Scenario,
        team: Team,
        observe_contexts: bool = True,
        observe_detections: bool = False,
    ) -> None:
        self.scenario, self.team, self.observe_contexts = scenario, team, observe_contexts
        self.observe_detections = observe_detections
        self.n_others = scenario.config.n_background
        v = f"{scenario.params.v_max_straight:g}"  # the speed scale, m/s
        names: list[tuple[str, str]] = [
            ("team.progress", "fraction: of the route from the start to the goal covered"),
            ("team.speed", f"(m/s)/{v}: the team car's speed over v_max_straight"),
            (
                "team.speed_limit",
                f"(m/s)/{v}: the current section's speed limit over v_max_straight",
            ),
            ("team.heading_cos", "1: cosine of the team car's heading (world frame)"),
            ("team.heading_sin", "1: sine of the team car's heading (world frame)"),
            (
                "team.next_turn",
                f"m/{DIST:g}: distance along the route to the next section change, "
                "clipped to [0, 1] (1 = none)",
            ),
            ("team.time", "fraction: of the episode's time limit elapsed (step / max steps)"),
        ]
        names += [
            (
                f"team.section.{s}",
                f"bool: 1 when the team car is on a {s} section ({SECTION_KINDS[s]})",
            )
            for s in SECTIONS
        ]
        names += [(f"team.task.{t}", f"bool: 1 when the episode's task is {t!r}") for t in TASKS]
        for k in range(1, self.n_others + 1):
            names += [
                (f"car{k}.{f}", u.replace("{v}", v).replace("car k", f"car {k}"))
                for f, u in _CAR_FIELDS
            ]
        for d in team.drivers:
            names += [
                (
                    f"context.{d.name}.{f}",
                    CONTEXT_FEATURE_UNITS[f] if observe_contexts else ZEROED_UNIT,
                )
                for f in CONTEXT_FEATURE_NAMES
            ]
        names += [
            (
                f"cue.{c}",
                f"bool: 1 when cue {c!r} fires at this point, as the event's cues say (an aborted "
                "terminal event keeps the flags of the event left unanswered)",
            )
            for c in CUES
        ]
        names += [
            (f"driver.{d.name}", f"bool: 1 when {d.name!r} is in control (all 0 at the start)")
            for d in team.drivers
        ]
        if observe_detections:
            names += [
                (
                    f"detects.{d.name}.car{k}",
                    f"bool: 1 when {d.name!r} detects car {k} now (0: car {k} absent)",
                )
                for d in team.drivers
                for k in range(1, self.n_others + 1)
            ]
        self.names = tuple(n for n, _ in names)
        self.units = tuple(u for _, u in names)
        ctx: list[float] = []
        for d in team.drivers:
            feats = context_features(d.context)
            ctx += feats if observe_contexts else [0.0] * len(feats)
        self._context = tuple(float(x) for x in ctx)
        n = len(team.drivers)
        self._driver_hot: dict[int | None, tuple[float, ...]] = {
            i: tuple(1.0 if i == k else 0.0 for k in range(n)) for i in range(n)
        }
        self._driver_hot[None] = (0.0,) * n

    def observe(self, ep: Episode, fired: set[str]) -> tuple[float, ...]:
        p = ep.params
        vmax = p.v_max_straight
        team = ep.team_car
        x0, y0, h0 = team.path.pose(team.s)
        ch, sh = math.cos(h0), math.sin(h0)
        section = team.path.section(team.s)
        nxt = team.path.next_change(team.s)
        out = [
            _clip(team.s / ep.s_goal, 0.0, 1.0),
            team.v / vmax,
            p.limit(section) / vmax,
            ch,
            sh,
            1.0 if nxt is None else _clip((nxt[0] - team.s) / DIST, 0.0, 1.0),
            ep.step_count / ep.max_steps,
        ]
        out += _SECTION_HOT[section]  # [1.0 if section == i else 0.0 for i in ...]
        hot = _TASK_HOT.get(ep.task)
        out += hot if hot is not None else [0.0] * len(TASKS)  # 1.0 at ep.task == t
        for car in ep.cars[1 : 1 + self.n_others]:
            if not ep.is_active(car.id):
                out += [0.0] * len(_CAR_FIELDS)
                continue
            x, y, h = car.path.pose(car.s)
            dx, dy = x - x0, y - y0
            c = closest_contact(ep.meetings[(0, car.id)], team.s, car.s, p.clear_distance)
            out += [
                1.0,
                _clip((dx * ch + dy * sh) / DIST),
                _clip((-dx * sh + dy * ch) / DIST),
                math.cos(h - h0),
                math.sin(h - h0),
                car.v / vmax,
                car.color[0] / 255.0,
                car.color[1] / 255.0,
                car.color[2] / 255.0,
            ]
            if c is None:
                out += [0.0, 0.0, 1.0, 1.0, 1.0, 1.0, 1.0]
            else:
                out += [
                    1.0 if c.kind == CROSS else 0.0,
                    0.0 if c.kind == CROSS else 1.0,
                    _clip(c.distance / DIST, 0.0, 1.0),
                    _clip(c.ahead_i / DIST),
                    _clip(c.ahead_j / DIST),
                    _eta(c.ahead_i, team.v),
                    _eta(c.ahead_j, car.v),
                ]
        out += [0.0] * (len(_CAR_FIELDS) * (self.n_others - (len(ep.cars) - 1)))
        out += self._context
        out += [1.0 if c in fired else 0.0 for c in CUES]
        out += self._driver_hot[ep.controller_index]  # 1.0 at ctrl == i, none at the start
        if self.observe_detections:
            out += ep.detections(self.n_others)
        return tuple(out)


_BUILDERS: dict[tuple, tuple[Scenario, Team, ObservationBuilder]] = {}


def observation_builder(
    scenario: Scenario, team: Team, observe_contexts: bool = True, observe_detections: bool = False
) -> ObservationBuilder:
    """The builder of (scenario, team, flags), made once and shared by their episodes (it
    does not change once made; an episode made it anew before, a fifth of its start-up)."""
    key = (id(scenario), id(team), observe_contexts, observe_detections)
    hit = _BUILDERS.get(key)
    if hit is not None and hit[0] is scenario and hit[1] is team:
        return hit[2]
    if len(_BUILDERS) >= 64:
        _BUILDERS.clear()
    builder = ObservationBuilder(scenario, team, observe_contexts, observe_detections)
    _BUILDERS[key] = (scenario, team, builder)
    return builder
