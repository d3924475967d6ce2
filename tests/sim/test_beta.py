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
