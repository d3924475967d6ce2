"""The grid is a real grid: the team's path crosses several junctions, and background traffic
meets it at each of them, not only at the focus (the `grid` scenario, and grids of other sizes
and foci). Seeds are calibration seeds (900000 and up), never test seeds."""

from __future__ import annotations

import pytest

from sim_server.cars.interaction import closest_contact
from sim_server.episodes import Episode, Scenario, load_scenario
from sim_server.episodes.scenario import free_flow_time
from sim_server.roads import Edge, build_map
from sim_server.teams import load_team

SEEDS = range(900_000, 900_012)
GRID = Scenario(load_scenario("grid"))


def _junction_of(scenario: Scenario, task: str, car) -> tuple[int, int]:
    """The traffic junction a background car was timed to (where its path meets the team's)."""
    for index, options in scenario.junction_candidates[task]:
        if any(option[1] is car.path for option in options):
            return index
    raise AssertionError(f"{car.path.name} is no candidate of task {task}")


def test_the_grid_map_paths_through_any_junction_go_straight_across_the_others():
    world = build_map("grid_junction", columns=3, rows=3, focus=[1, 1])
    assert sorted(world.traffic_junctions) == [(i, j) for i in range(3) for j in range(3)]
    assert world.intersection_path("S", "left") is world.intersection_path("S", "left", (1, 1))
    other = world.intersection_path("W", "left", (1, 0))  # east along row 0, north at (1, 0)
    assert other.name == "W-left@1,0"
    assert other.cells == ((-1, 0), (0, 0), (1, 0), (1, 1), (1, 2), (1, 3))
    team = world.intersection_path("S", "left")
    assert world.junctions_crossed(team) == (((1, 0), Edge.S), ((1, 1), Edge.S), ((0, 1), Edge.E))
    with pytest.raises(ValueError, match=r"traffic junction \(5, 5\) is not a junction cell"):
        type(world)(world.cells.values(), world.junction, 1, traffic_junctions=[(5, 5)])
    # one junction maps keep one traffic junction
    assert build_map("four_way").traffic_junctions == ((0, 0),)


@pytest.mark.parametrize("task", GRID.tasks)
def test_every_task_crosses_three_junctions_with_candidates_at_each(task):
    groups = GRID.junction_candidates[task]
    assert GRID.crosses_junctions(task)
    assert groups[0][0] == (1, 1)  # the focus first
    assert len(groups) == 3 and all(options for _, options in groups)
    team = GRID.paths[("S", task)]
    for index, options in groups:
        cell = GRID.road_map.cells[index]
        for _entry, _path, s_team, _s_other in options:  # they meet the team inside it
            x, y, _ = team.pose(s_team)
            assert abs(x - cell.centre[0]) <= 20.0 and abs(y - cell.centre[1]) <= 20.0


@pytest.mark.parametrize("task", GRID.tasks)
def test_every_junction_the_team_crosses_gets_its_share_of_the_cars(task):
    for seed in SEEDS:
        lay = GRID.layout(task, seed)
        assert len(lay.cars) == 1 + GRID.config.n_background
        per = {}
        for car in lay.cars[1:]:
            j = _junction_of(GRID, task, car)
            per[j] = per.get(j, 0) + 1
        assert sorted(per.values()) == [2, 2, 2], (seed, per)
        starts = {(car.path.start_pose[0], car.path.start_pose[1]) for car in lay.cars}
        assert len(starts) == len(lay.cars)  # distinct entries


def test_late_junctions_get_cars_that_enter_the_map_later():
    """A car timed for the team's last junction would arrive early from the map's boundary:
    it starts behind its entry (s < 0). Without that, traffic there misses the team."""
    late = 0
    for seed in SEEDS:
        lay = GRID.layout("left", seed)
        for car in lay.cars[1:]:
            if _junction_of(GRID, "left", car) == (0, 1):
                late += car.s < 0.0
    assert late >= len(SEEDS)  # most of the 2 per layout


def test_the_first_junction_s_cars_keep_the_paper_s_timing():
    """At the first junction the team crosses, each car reaches its meeting with the team
    within the arrival window of the team's free-flow arrival there."""
    c, p = GRID.config, GRID.params
    for task in GRID.tasks:
        team_path = GRID.paths[("S", task)]
        first = GRID.road_map.junctions_crossed(team_path)[0][0]
        options = dict(GRID.junction_candidates[task])[first]
        for seed in SEEDS:
            lay = GRID.layout(task, seed)
            team = lay.cars[0]
            for car in lay.cars[1:]:
                match = [o for o in options if o[1] is car.path]
                if not match:
                    continue
                _entry, _path, s_team, s_car = match[0]
                t_team = free_flow_time(team_path, team.s, team.v, s_team, p)
                t_car = free_flow_time(car.path, car.s, car.v, s_car, p)
                lo, hi = c.arrival_offset
                assert lo - 0.2 <= t_car - t_team <= hi + 0.2 or t_team + lo < 0.0


def _interactions(scenario, team, task, seed, within=15.0) -> set:
    """The junctions where a background car came within ``within`` m (interaction distance)
    of the team car, an error-free solo driver, in one episode."""
    ep = Episode(scenario, team, task, seed)
    near: set = set()

    def on_step(e, _cues):
        for car in e.cars[1:]:
            if e.is_active(car.id):
                meetings = e.meetings[(0, car.id)]
                c = closest_contact(meetings, e.team_car.s, car.s, e.params.clear_distance)
                if c is not None and c.distance < within:
                    near.add(_junction_of(scenario, task, car))

    ep.on_step = on_step
    ep.run(lambda _p: "ai")
    return near


@pytest.mark.parametrize("task", GRID.tasks)
def test_background_cars_meet_the_team_at_more_than_one_junction(task):
    team = load_team("distracted_none")
    junctions = [_interactions(GRID, team, task, seed) for seed in SEEDS]
    assert sum(len(j) >= 2 for j in junctions) >= len(SEEDS) // 2, junctions
    assert len(set().union(*junctions)) == 3  # every junction the team crosses, somewhere


def test_the_grid_is_not_a_four_way_with_long_arms():
    """The team's path is the same as on a four-way junction with two straight cells per arm
    (200 m); the episodes are not."""
    long_arms = Scenario(load_scenario({"arm_cells": 2, "n_background": 6}))
    team = load_team("night1_colorblind1")
    differ = 0
    for task in GRID.tasks:
        assert GRID.paths[("S", task)].length == pytest.approx(long_arms.paths[("S", task)].length)
        for seed in SEEDS[:4]:
            a = Episode(GRID, team, task, seed).run(lambda _p: "ai")
            b = Episode(long_arms, team, task, seed).run(lambda _p: "ai")
            differ += (a.steps, a.onset_counts) != (b.steps, b.onset_counts)
    assert differ >= 10


def test_error_free_solo_reaches_the_goal_and_background_cars_rarely_touch():
    team = load_team("distracted_none")
    goals = touched = 0
    runs = [(task, seed) for task in GRID.tasks for seed in SEEDS]
    for task, seed in runs:
        r = Episode(GRID, team, task, seed).run(lambda _p: "ai")
        goals += r.outcome == "goal"
        touched += r.background_collisions > 0
    assert goals >= 0.9 * len(runs)
    assert touched <= 0.15 * len(runs)


@pytest.mark.parametrize(
    ("options", "team_arm", "junctions"),
    [
        ({"columns": 4, "rows": 2, "focus": [2, 0]}, "W", {"left": 4, "right": 3, "straight": 4}),
        ({"columns": 2, "rows": 3, "focus": [0, 2]}, "S", {"left": 3, "right": 4, "straight": 3}),
    ],
)
def test_any_grid_and_focus_times_traffic_to_the_junctions_crossed(options, team_arm, junctions):
    scenario = Scenario(
        load_scenario(
            {
                "map": "grid_junction",
                "map_options": options,
                "team_arm": team_arm,
                "n_background": 4,
            }
        )
    )
    assert {t: len(scenario.junction_candidates[t]) for t in scenario.tasks} == junctions
    team = load_team("night1_colorblind1")
    for task in scenario.tasks:
        lay = scenario.layout(task, 900_000)
        assert len({_junction_of(scenario, task, car) for car in lay.cars[1:]}) == min(
            4, junctions[task]
        )
        result = Episode(scenario, team, task, 900_000).run(lambda _p: "ai")
        assert result.outcome in ("goal", "collision", "timeout")
