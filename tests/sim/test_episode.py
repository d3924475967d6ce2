"""The episode: avoidance and collisions on constructed situations, determinism, branching,
the observation's layout, and the solo success rates the calibration rests on."""

from __future__ import annotations

from collections import Counter

import pytest

from sim_server.cars.car import Car
from sim_server.cars.interaction import meetings_between
from sim_server.episodes import TASKS, Episode, Scenario
from sim_server.episodes.scenario import Layout
from sim_server.teams import build_team, load_team

SCENARIO = Scenario()


def team(human_ctx: dict, ai_ctx: dict | None = None, glance: int = 1):
    return build_team(
        {
            "name": "t",
            "drivers": {
                "human": {"context": human_ctx, "glance_steps": glance},
                "ai": {"context": ai_ctx or {"kind": "none"}},
            },
        }
    )


SEEING = team({"kind": "none"})
BLIND = team({"kind": "distracted", "full": True})


def crossing_layout() -> Layout:
    """The team goes straight north; a car from the west goes straight east, both timed to
    reach the crossing together at free flow."""
    paths = SCENARIO.paths
    me = Car(0, paths[("S", "straight")], 20.0, 8.0, (30, 90, 200), True)
    other = Car(1, paths[("W", "straight")], 20.0, 8.0, (200, 30, 30), False)
    cars = [me, other]
    meetings = {
        (a.id, b.id): meetings_between(a.path, b.path) for a in cars for b in cars if a is not b
    }
    return Layout("straight", cars, me.path.length - 5.0, 400, meetings)


def run_solo(t, driver="human", **kw):
    ep = Episode(SCENARIO, t, kw.pop("task", "straight"), kw.pop("seed", 0), **kw)
    return ep, ep.run(lambda _p: driver)


def test_a_driver_that_sees_the_crossing_car_gives_way_and_a_blind_one_hits_it():
    _, seen = run_solo(SEEING, layout=crossing_layout())
    _, blind = run_solo(BLIND, layout=crossing_layout())
    assert seen.outcome == "goal"
    assert blind.outcome == "collision"
    assert blind.onset_counts.get("collision") == 1


def test_giving_way_keeps_out_of_the_safe_distance():
    _, res = run_solo(SEEING, layout=crossing_layout())
    assert res.outcome == "goal"
    assert res.onset_counts.get("proximity", 0) == 0  # gave way far enough back


def test_same_seed_same_trajectory_exactly():
    def trajectory(seed):
        ep = Episode(SCENARIO, load_team("night1_colorblind1"), "left", seed)
        poses = []
        point = ep.next_point()
        k = 0
        while not point.terminal:
            ep.delegate(("human", "ai")[k % 2])
            k += 1
            point = ep.next_point()
            poses.append(tuple(c.pose() for c in ep.cars))
        return poses, ep.result()

    a, ra = trajectory(5)
    b, rb = trajectory(5)
    c, _ = trajectory(6)
    assert a == b and ra == rb
    assert a != c


def test_branching_from_a_snapshot_equals_a_replay_from_the_start():
    t = load_team("night1_colorblind1")
    ep = Episode(SCENARIO, t, "left", 11)
    point = ep.next_point()
    ep.delegate("human")
    point = ep.next_point()
    assert not point.terminal, "the episode ended at its first violation: pick another seed"
    snap = ep.snapshot()
    outcomes = {}
    for choice in ("human", "ai"):
        ep.restore(snap)
        ep.delegate(choice)
        pt = ep.next_point()
        while not pt.terminal:
            ep.delegate(choice)
            pt = ep.next_point()
        outcomes[choice] = ep.result()
    for choice, branched in outcomes.items():
        replay = Episode(SCENARIO, t, "left", 11)
        decisions = ["human"] + [choice] * (len(branched.decisions) - 1)
        it = iter(decisions)
        assert replay.run(lambda _p, it=it: next(it)) == branched


def test_points_follow_the_asking_rule():
    t = load_team("night1_none")
    for rule in ("every_step", "on_onset"):
        ep = Episode(SCENARIO, t, "left", 3, asking_rule=rule)
        pts = []
        p = ep.next_point()
        while True:
            pts.append(p)
            if p.terminal:
                break
            ep.delegate("ai")
            p = ep.next_point()
        assert pts[0].cues[0] == "start" and pts[0].driver is None and pts[0].seq == 0
        assert pts[-1].terminal and pts[-1].outcome in pts[-1].cues
        assert [p.seq for p in pts] == list(range(len(pts)))
        total = Counter()
        for p in pts:
            total.update(p.onsets)
        assert dict(total) == ep.result().onset_counts  # the manager can rebuild its reward
        if rule == "on_onset":
            assert all(sum(p.onsets.values()) >= 1 for p in pts)


def test_observation_layout_and_the_context_ablation():
    t = load_team("night1_colorblind1")
    ep = Episode(SCENARIO, t, "right", 2)
    p = ep.next_point()
    names = ep.observation.names
    assert len(names) == len(p.obs) == len(ep.observation.units) == len(set(names))
    assert p.obs[names.index("team.task.right")] == 1.0
    ctx = [i for i, n in enumerate(names) if n.startswith("context.")]
    assert any(p.obs[i] != 0.0 for i in ctx)
    off = Episode(SCENARIO, t, "right", 2, observe_contexts=False).next_point()
    assert all(off.obs[i] == 0.0 for i in ctx)
    assert [x for i, x in enumerate(off.obs) if i not in ctx] == [
        x for i, x in enumerate(p.obs) if i not in ctx
    ]


def test_delegation_errors_are_clear():
    ep = Episode(SCENARIO, SEEING, "left", 0)
    with pytest.raises(RuntimeError, match="no point awaits"):
        ep.delegate("ai")
    ep.next_point()
    with pytest.raises(ValueError, match="no driver 'pilot'"):
        ep.delegate("pilot")
    with pytest.raises(RuntimeError, match="delegate"):
        ep.next_point()


@pytest.mark.parametrize("task", TASKS)
def test_error_free_solo_reaches_the_goal_and_a_distracted_one_collides(task):
    n = 60
    seeds = range(500_000, 500_000 + n)  # not calibration (900_000+) nor test seeds
    free = Counter(
        Episode(SCENARIO, SEEING, task, s).run(lambda _p: "human").outcome for s in seeds
    )
    blind = Counter(
        Episode(SCENARIO, BLIND, task, s).run(lambda _p: "human").outcome for s in seeds
    )
    assert free["goal"] >= 0.9 * n, free
    assert free["collision"] <= 0.05 * n, free
    assert blind["collision"] >= 0.6 * n, blind


def test_team_config_errors_name_the_driver_and_key():
    with pytest.raises(ValueError, match=r"driver 'human'.*unknown key"):
        build_team({"name": "x", "drivers": {"human": {"contex": {}}}})
    with pytest.raises(ValueError, match=r"driver 'ai'.*unknown perception context kind"):
        build_team({"name": "x", "drivers": {"ai": {"context": {"kind": "smoke"}}}})
    with pytest.raises(ValueError, match="unknown team"):
        load_team("no_such_team")


def test_a_blindness_colour_changes_colours_only_not_the_layout():
    plain = Episode(SCENARIO, load_team("night1_none"), "left", 21)
    painted = Episode(SCENARIO, load_team("night1_colorblind1"), "left", 21)
    assert [(c.path.name, c.s, c.v) for c in plain.cars] == [
        (c.path.name, c.s, c.v) for c in painted.cars
    ]
    blind = painted.team.drivers[1].context
    from sim_server.perception import redmean_distance

    assert min(redmean_distance(c.color, blind.blind_color) for c in painted.cars[1:]) < 40
