"""The episode's shortcut for a step where no cue fires (``QuietTest``, ``CueTracker.quiet``)
against the definitions it stands for: the cue detectors on a Situation and the tracker's
update. Exact: the shortcut must answer True only when the detectors all answer False and the
update would change nothing, or an episode would change (docs/benchmarks.md)."""

from __future__ import annotations

from dataclasses import replace

from hypothesis import given, settings
from hypothesis import strategies as st

from sim_server.cars.car import Car
from sim_server.cars.interaction import meetings_between
from sim_server.constraints import CueTracker, QuietTest, Situation, outcome_of, violations_of
from sim_server.constraints.beta import ASK_PERIOD_STEPS
from sim_server.episodes import Episode, Scenario, load_scenario
from sim_server.parameters import DrivingParams
from sim_server.teams import load_team

MAPS = {
    name: list(Scenario(load_scenario(name)).paths.values())
    for name in ("four_way", "t_junction", "grid")
}
PARAMS = (DrivingParams(), replace(DrivingParams(), min_safe_distance=4.0, clear_distance=2.0))


@st.composite
def situations(draw: st.DrawFn) -> tuple[Situation, QuietTest]:
    paths = MAPS[draw(st.sampled_from(sorted(MAPS)))]
    p = draw(st.sampled_from(PARAMS))
    team_path = draw(st.sampled_from(paths))
    changes, _ = team_path.section_changes()
    # on the limits: exactly at a change, the speed limit plus tolerance, the goal threshold
    s_goal = draw(st.floats(10.0, team_path.length))
    near_s = [c + d for c in changes for d in (-1e-6, 0.0, 1e-6)] + [s_goal - p.goal_threshold]
    s = draw(st.one_of(st.floats(-5.0, team_path.length + 5.0), st.sampled_from(near_s)))
    limits = [p.limit(k) + p.speed_tolerance for k in range(3)]
    v = draw(st.one_of(st.floats(0.0, 12.0), st.sampled_from(limits)))
    team = Car(0, team_path, s, v, (0, 0, 0), True)
    others = []
    for k in range(draw(st.integers(0, 3))):
        path = draw(st.sampled_from(paths))
        meetings = meetings_between(team_path, path)
        # near a meeting, so that distances near the safe distance (and exactly at it) occur
        d_safe = p.min_safe_distance
        at = [
            base + d
            for m in meetings
            for base in (m.b0, m.b0 + (s - m.a0))  # at the point; level with the team (shared)
            for d in (-d_safe, -1.0, 0.0, 3.0, d_safe)
        ]
        s_j = draw(st.one_of(st.floats(-5.0, path.length + 5.0), st.sampled_from(at or [0.0])))
        others.append((Car(k + 1, path, s_j, 5.0, (1, 1, 1)), meetings))
    max_steps = draw(st.integers(1, 400))
    x = Situation(
        team, others, draw(st.booleans()), s_goal, draw(st.integers(0, 400)), max_steps, p
    )
    return x, QuietTest(team, s_goal, max_steps, p)


@settings(max_examples=3000, deadline=None)
@given(situations())
def test_quiet_is_no_detector_firing(case: tuple[Situation, QuietTest]) -> None:
    x, quiet = case
    fires = bool(violations_of(x)) or outcome_of(x) is not None
    assert quiet.quiet(x.others, x.team_contact, x.step) is not fires


def test_some_drawn_steps_are_quiet_and_some_are_not() -> None:
    """The property above is not vacuous: both answers occur on an episode's own states."""
    answers = set()

    def check(ep: Episode, _cues: tuple[str, ...]) -> None:
        x = ep._situation()
        quiet = ep._quiet.quiet(x.others, x.team_contact, x.step)
        assert quiet is not (bool(violations_of(x)) or outcome_of(x) is not None)
        answers.add(quiet)

    scenario = Scenario()
    for seed in range(6):
        Episode(scenario, load_team("night1_none"), "left", seed, on_step=check).run(lambda _p: 0)
    assert answers == {True, False}


def test_the_trackers_quiet_is_an_update_that_changes_nothing() -> None:
    for rule in ("every_step", "on_onset", "periodic"):
        for active in (frozenset(), frozenset({"speed"})):
            for step in range(2 * ASK_PERIOD_STEPS + 1):
                t = CueTracker(rule, active, {"speed": 1})
                quiet = t.quiet(step)
                before = (t.active, dict(t.onset_counts))
                onsets, ask = t.update(frozenset(), step)
                unchanged = not onsets and not ask and (t.active, t.onset_counts) == before
                assert quiet is unchanged, (rule, active, step)
