"""β on constructed cue sequences, and the cue predicates alone."""

import pytest

from sim_server.constraints import CueTracker, goal_reached, speed_violation

S = frozenset({"speed"})
P = frozenset({"proximity"})
SP = S | P
NONE = frozenset()


def run(rule, seq):
    tr = CueTracker(rule)
    return [tr.update(f) for f in seq], tr


def test_every_step_asks_at_each_violating_step_but_counts_onsets_once():
    out, tr = run("every_step", [NONE, P, P, P, NONE, P])
    assert [ask for _, ask in out] == [False, True, True, True, False, True]
    assert tr.onset_counts == {"proximity": 2}


def test_on_onset_asks_only_when_a_violation_begins():
    out, tr = run("on_onset", [NONE, P, P, SP, SP, S, NONE])
    assert [ask for _, ask in out] == [False, True, False, True, False, False, False]
    assert [set(o) for o, _ in out][3] == {"speed"}
    assert tr.onset_counts == {"proximity": 1, "speed": 1}


def test_periodic_asks_at_every_violating_step_and_once_a_period():
    from sim_server.constraints.beta import ASK_PERIOD_STEPS as K

    tr = CueTracker("periodic")
    seq = [NONE] * (2 * K + 1)
    seq[3] = P
    asks = [step for step, f in enumerate(seq) if tr.update(f, step)[1]]
    assert asks == [0, 3, K, 2 * K]
    assert tr.onset_counts == {"proximity": 1}


def test_periodic_points_carry_no_cue_and_episodes_ask_more():
    from sim_server.episodes import Episode, Scenario
    from sim_server.teams import load_team

    sc, team = Scenario(), load_team("night1_colorblind1")
    plain = Episode(sc, team, "left", 3).run(lambda _p: "ai")
    seen = []

    def decide(p):
        seen.append(p)
        return "ai"

    periodic = Episode(sc, team, "left", 3, asking_rule="periodic").run(decide)
    assert periodic.outcome == plain.outcome and periodic.steps == plain.steps
    assert periodic.onset_counts == plain.onset_counts  # asking more changes no onset
    assert periodic.points > plain.points
    assert any(p.cues == () and p.step % 10 == 0 for p in seen)


def test_unknown_rule_is_a_clear_error():
    with pytest.raises(ValueError, match="asking rule"):
        CueTracker("sometimes")


def test_copy_is_independent():
    tr = CueTracker()
    tr.update(P)
    cp = tr.copy()
    cp.update(NONE)
    cp.update(P)
    assert tr.onset_counts == {"proximity": 1} and cp.onset_counts == {"proximity": 2}


def test_speed_and_goal_predicates():
    assert not speed_violation(3.5, 3.5, 0.05)
    assert speed_violation(3.56, 3.5, 0.05)
    assert goal_reached(99.0, 100.0, 1.0) and not goal_reached(98.9, 100.0, 1.0)
    assert goal_reached(101.0, 100.0, 1.0)  # overshooting within a step still counts
