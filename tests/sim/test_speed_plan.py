"""The fast paths of a simulator step against their definitions, bit for bit: the speed plan
(speed-keeping action and free-flow time on precomputed section changes), the per-step views
and body placements that skip cars which did not move, and Box2D's contact report when a body
at its pose is not set again. Equality here is ``==`` on floats, never ``approx``: an episode
must not change by one bit (docs/benchmarks.md, "Where a simulator step's time goes")."""

from __future__ import annotations

import math
import random
from dataclasses import replace

import pytest
from Box2D import b2World
from hypothesis import given, settings
from hypothesis import strategies as st

from sim_server.cars.car import Car
from sim_server.cars.physics import CarBodies
from sim_server.drivers.rule_based import speed_keeping_action
from sim_server.drivers.speed_plan import SpeedPlan, speed_plan
from sim_server.episodes import TASKS, Episode, Scenario, load_scenario
from sim_server.episodes.scenario import free_flow_time
from sim_server.parameters import DrivingParams
from sim_server.roads import Line, Route, Section
from sim_server.teams import load_team

PARAMS = (
    DrivingParams(),
    replace(DrivingParams(), dt=0.05, accel=1.3, decel=-2.7, brake_plan_decel=0.9),
    replace(DrivingParams(), v_max_left=5.0, v_max_right=6.0, v_max_straight=4.0),
)
# two section changes closer than the definition's 1e-6 probe past a change
CLOSE = Route(
    [
        Line(0.0, 0.0, 0.0, 30.0),
        Line(30.0, 0.0, 0.0, 4e-7, Section.LEFT),
        Line(30.0 + 4e-7, 0.0, 0.0, 12.0, Section.RIGHT),
        Line(42.0 + 4e-7, 0.0, 0.0, 25.0),
    ],
    "close-changes",
)
_MAPS = {
    id(path): path
    for name in ("four_way", "t_junction", "grid")
    for path in Scenario(load_scenario(name)).paths.values()
}
PATHS = (*_MAPS.values(), CLOSE)

paths = st.sampled_from(PATHS)
params = st.sampled_from(PARAMS)
speeds = st.one_of(st.floats(0.0, 12.0), st.sampled_from([0.0, 2.5, 3.5, 9.5, 9.45, 9.4]))


def _s(path: Route) -> st.SearchStrategy[float]:
    changes, _ = path.section_changes()
    near = [c + d for c in changes for d in (-1.0, -1e-6, 0.0, 1e-7, 1e-6, 0.5)]
    return st.one_of(st.floats(-30.0, path.length + 10.0), st.sampled_from(near or [0.0]))


@settings(max_examples=300, deadline=None)
@given(data=st.data(), path=paths, p=params, v=speeds)
def test_the_plans_action_is_the_speed_keeping_rule(data, path, p, v):
    s = data.draw(_s(path))
    assert SpeedPlan(path, p).action(s, v) == speed_keeping_action(path, s, v, p)


@settings(max_examples=100, deadline=None)
@given(data=st.data(), path=paths, p=params, v0=speeds)
def test_the_plans_free_flow_time_is_the_definitions_to_the_bit(data, path, p, v0):
    s0 = data.draw(_s(path))
    target = data.draw(st.floats(-5.0, path.length + 5.0))
    fast = SpeedPlan(path, p).free_flow_time(s0, v0, target)
    assert fast.hex() == free_flow_time(path, s0, v0, target, p).hex()


def test_the_close_changes_are_two_and_the_probe_skips_both():
    changes, _ = CLOSE.section_changes()
    assert len(changes) == 3 and changes[1] - changes[0] < 1e-6
    plan = SpeedPlan(CLOSE, DrivingParams())
    assert plan._next[0] == 2  # s_change + 1e-6 lands past the second change too
    for v in (9.5, 6.0, 3.0):
        assert plan.action(20.0, v) == speed_keeping_action(CLOSE, 20.0, v, DrivingParams())


def test_the_plan_cache_hands_out_one_plan_per_path_and_params():
    path, p = PATHS[0], DrivingParams()
    assert speed_plan(path, p) is speed_plan(path, p)
    assert speed_plan(path, replace(p)) is not speed_plan(path, p)


def test_views_and_bodies_follow_every_car_through_an_episode_and_a_restore():
    """The views kept from step to step (rebuilt only for a car that moved) and the poses the
    bodies were last given are the definition's (every view afresh) at every step."""
    scenario, team = Scenario(), load_team("night1_colorblind1")
    seen = []

    def check(ep: Episode, _cues) -> None:
        assert ep._views_now == ep._views()
        # Box2D is placed only when asked for contacts (cars near each other)
        assert ep._apart() or ep.bodies._placed == [(v.x, v.y, v.heading) for v in ep._views()]
        seen.append(ep.step_count)

    for seed in (900_001, 900_002, 900_003):
        ep = Episode(scenario, team, "left", seed, on_step=check)
        point, snap = ep.next_point(), None
        while not point.terminal:
            if point.seq == 3:
                snap = ep.snapshot()
            ep.delegate("human")
            point = ep.next_point()
        if snap is not None:
            ep.restore(snap)
            assert ep._views_now == ep._views()  # the bodies follow at the next step's touch
            ep.delegate("ai")
            while not ep.next_point().terminal:
                ep.delegate("ai")
    assert len(seen) > 100


def test_a_body_left_at_its_pose_reports_the_contacts_of_one_set_again():
    """CarBodies skips SetTransform for a body already at its pose; a world whose bodies are
    set at every step reports the same touching pairs, step after step."""
    rng = random.Random(900_017)
    cars = [Car(i, CLOSE, 0.0, 0.0, (0, 0, 0)) for i in range(4)]
    fast = CarBodies(cars)
    world, bodies = _reference_world(cars)
    poses = [(rng.uniform(0, 20), rng.uniform(0, 5), rng.uniform(-3, 3)) for _ in cars]
    touched = 0
    for _ in range(400):
        for k in range(len(cars)):
            if rng.random() < 0.4:  # the others stay where they are
                x, y, h = poses[k]
                poses[k] = (
                    x + rng.uniform(-2, 2),
                    y + rng.uniform(-1, 1),
                    h + rng.uniform(-0.3, 0.3),
                )
        fast.place(list(poses))
        slow = _touching_after_step(world, bodies, poses)
        got = fast.step(0.1)
        assert got == slow
        touched += bool(got)
    assert 20 < touched < 400  # both cases met


def _reference_world(cars: list[Car]) -> tuple[b2World, list]:
    world = b2World(gravity=(0.0, 0.0), doSleep=False)
    bodies = []
    for car in cars:
        body = world.CreateDynamicBody(position=(0.0, 0.0), fixedRotation=True, allowSleep=False)
        body.CreatePolygonFixture(box=(car.length / 2, car.width / 2), density=1.0, isSensor=True)
        body.userData = car.id
        bodies.append(body)
    return world, bodies


def _touching_after_step(world: b2World, bodies: list, poses: list) -> list[tuple[int, int]]:
    """The reference: every body set to its pose, one Box2D step, the touching pairs of car
    ids (sorted)."""
    for body, (x, y, h) in zip(bodies, poses, strict=True):
        body.transform = ((x, y), h)
    world.Step(0.1, 1, 1)
    return sorted(
        tuple(sorted((c.fixtureA.body.userData, c.fixtureB.body.userData)))
        for c in world.contacts
        if c.touching
    )


def test_contacts_with_box2d_left_waiting_while_apart_are_a_world_stepped_every_step():
    """An episode asks Box2D only while two cars are near; a world whose bodies are set and
    stepped at every step reports the same touching pairs at every step (the team's, and the
    count of the others), collisions included."""
    scenario, team = Scenario(), load_team("night2_colorblind2")
    counts = {"apart": 0, "near": 0, "touching": 0}

    for seed in range(40):
        worlds: list = []

        def check(ep: Episode, _cues, worlds=worlds) -> None:
            if not worlds:
                worlds.append(_reference_world(ep.cars))
                worlds.append(ep._state.bg_collisions)
            (world, bodies), before = worlds[0], worlds[1]
            pairs = _touching_after_step(world, bodies, [car.path.pose(car.s) for car in ep.cars])
            st_ = ep._state
            assert list(st_.contacts) == [c for c in pairs if 0 in c]
            assert st_.bg_collisions - before == len(pairs) - len(st_.contacts)
            worlds[1] = st_.bg_collisions
            counts["apart" if ep._apart() else "near"] += 1
            counts["touching"] += bool(pairs)

        Episode(scenario, team, TASKS[seed % 3], seed, on_step=check).run(lambda _p: 0)
    assert min(counts.values()) > 0, counts


@pytest.mark.parametrize("p", PARAMS[:1])
def test_a_layouts_timing_uses_the_plan_and_matches_the_definition(p):
    """The layout's bisection runs the plan's free-flow time; the definition agrees on the
    positions it probes (a check on real draws, beside the random ones above)."""
    scenario = Scenario()
    lay = scenario.layout("straight", 900_005)
    for car in lay.cars:
        plan = speed_plan(car.path, scenario.params)
        for s0 in (car.s, car.s - 3.0, max(0.0, car.s - 10.0)):
            goal = car.path.length * 0.6
            assert plan.free_flow_time(s0, car.v, goal) == free_flow_time(
                car.path, s0, car.v, goal, scenario.params
            )
    assert math.isfinite(lay.max_steps)


@settings(max_examples=400, deadline=None)
@given(st.data(), paths)
def test_a_piece_of_a_path_poses_as_the_path_does(data, path):
    """``Route.piece_at``, which the views follow a car with, gives ``pose`` to the bit on its
    whole stretch, its ends included, and None off the path's inside."""
    s = data.draw(_s(path))
    piece = path.piece_at(s)
    if not 0.0 < s < path.length:
        assert piece is None
        return
    lo, hi, start, pose_at = piece
    assert lo <= s < hi
    xs = [lo, s, math.nextafter(hi, lo), data.draw(st.floats(lo, hi, exclude_max=True))]
    for x in xs:
        if lo <= x < hi:
            assert pose_at(x - start) == path.pose(x)
