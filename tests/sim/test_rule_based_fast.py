"""The rule-based policy's ``act`` (its fast path) against its definition
(``rule_based_action``), bit for bit, on random states of every path pair of the three maps:
crossings, merges, shared lanes, neighbours met at two places, followed-only and give-way
neighbours, positions on the contact rules' own limits (docs/benchmarks.md)."""

from __future__ import annotations

from dataclasses import replace

from hypothesis import given, settings
from hypothesis import strategies as st

from sim_server.cars.car import Car
from sim_server.cars.interaction import meetings_between
from sim_server.drivers import Neighbour, RuleBasedPolicy
from sim_server.drivers.rule_based import rule_based_action
from sim_server.episodes import Scenario, load_scenario
from sim_server.parameters import DrivingParams

MAPS = {
    name: list(Scenario(load_scenario(name)).paths.values())
    for name in ("four_way", "t_junction", "grid")
}
PARAMS = (DrivingParams(), replace(DrivingParams(), clear_distance=2.0, horizon=8.0))
POLICIES = (RuleBasedPolicy(), RuleBasedPolicy(conflict_zone=1.5))


@st.composite
def states(draw: st.DrawFn) -> tuple[Car, list[Neighbour], DrivingParams, RuleBasedPolicy]:
    paths = MAPS[draw(st.sampled_from(sorted(MAPS)))]
    p = draw(st.sampled_from(PARAMS))
    me_path = draw(st.sampled_from(paths))
    s = draw(st.floats(-5.0, me_path.length + 5.0))
    me = Car(draw(st.integers(0, 3)), me_path, s, draw(st.floats(0.0, 12.0)), (0, 0, 0))
    nbs = []
    for k in range(draw(st.integers(0, 3))):
        path = draw(st.sampled_from(paths))
        meetings = meetings_between(me_path, path)
        if draw(st.booleans()):  # no two paths of the maps meet twice: a made-up second place
            extra = meetings_between(me_path, draw(st.sampled_from(paths)))
            meetings = tuple(sorted(meetings + extra, key=lambda m: m.a0))
        # on the rules' limits: at the point, level with me on a shared lane, ends of the lane
        at = [
            base + d
            for m in meetings
            for base in (m.b0, m.b0 + (s - m.a0), m.b0 + (m.a1 - m.a0))
            for d in (-p.clear_distance, -1.0, 0.0, 1e-9, 3.0, p.min_safe_distance)
        ]
        s_j = draw(st.one_of(st.floats(-5.0, path.length + 5.0), st.sampled_from(at or [0.0])))
        other = Car(k + 4, path, s_j, draw(st.floats(0.0, 12.0)), (1, 1, 1))
        nbs.append(Neighbour(other, meetings, draw(st.booleans()), draw(st.booleans())))
    return me, nbs, p, draw(st.sampled_from(POLICIES))


@settings(max_examples=4000, deadline=None)
@given(states())
def test_act_is_the_definition_to_the_bit(case) -> None:
    me, nbs, p, policy = case
    assert policy.act(me, nbs, p) == rule_based_action(me, nbs, p, policy.conflict_zone)


def test_the_maps_have_every_kind_of_meeting_the_fast_path_takes_apart() -> None:
    """Crossings, shared lanes and paths that never meet occur on the maps (two meetings of
    one pair do not: the draws make them up)."""
    kinds = set()
    for paths in MAPS.values():
        for a in paths:
            for b in paths:
                ms = meetings_between(a, b)
                kinds.add(min(len(ms), 2))
                kinds.update(("kind", m.kind) for m in ms)
    assert {0, 1, ("kind", 0), ("kind", 1)} <= kinds
