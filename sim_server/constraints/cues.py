"""How the simulator detects each cue of the vocabulary (``protocol/vocabulary.py``), as pure
functions of one step's :class:`Situation`, so they are tested alone on constructed states.

The cue's name, kind and reward cost are declared once in the vocabulary; here is only its
detector. :data:`VIOLATIONS` and :data:`TERMINALS` must cover the vocabulary's violation and
terminal cues exactly (checked at import), so a cue cannot be declared and never raised. The
first terminal cue that fires, in the vocabulary's order, is the episode's outcome.

The proximity cue uses the drivers' own interaction distance (``sim_server.cars.interaction``):
a driver that keeps clear of what it sees does not fire it.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass

from protocol import TERMINAL_CUES, VIOLATION_CUES
from sim_server.cars.car import Car
from sim_server.cars.interaction import Meeting, closest_contact
from sim_server.parameters import DrivingParams


@dataclass(slots=True)
class Situation:
    """What the cues are judged on at one step of an episode (a value, built once a step:
    not frozen, which would cost a call per field)."""

    team: Car
    others: Sequence[tuple[Car, tuple[Meeting, ...]]]  # active cars, where they meet the team
    team_contact: bool  # the team car touched another car this step
    s_goal: float  # the goal's arc length on the team's path
    step: int
    max_steps: int
    params: DrivingParams


def speed_violation(v: float, limit: float, tolerance: float) -> bool:
    """Above the current section's maximum by more than the tolerance."""
    return v > limit + tolerance


def proximity_violation(
    team: Car, others: Iterable[tuple[Car, tuple[Meeting, ...]]], d_safe: float, clear: float
) -> bool:
    """Closer than the safe distance to a car that shares or crosses the team's path."""
    for car, meetings in others:
        c = closest_contact(meetings, team.s, car.s, clear)
        if c is not None and c.distance < d_safe:
            return True
    return False


def goal_reached(s: float, s_goal: float, threshold: float) -> bool:
    """Within the threshold of the goal along the path; a car that overshoots in one step
    (0.95 m at 9.5 m/s) still counts."""
    return s >= s_goal - threshold


def _speed(x: Situation) -> bool:
    p = x.params
    return speed_violation(x.team.v, p.limit(x.team.path.section(x.team.s)), p.speed_tolerance)


def _proximity(x: Situation) -> bool:
    p = x.params
    return proximity_violation(x.team, x.others, p.min_safe_distance, p.clear_distance)


Detector = Callable[[Situation], bool]

#: The constraints whose violation makes β ask the manager.
VIOLATIONS: dict[str, Detector] = {"speed": _speed, "proximity": _proximity}
#: What ends an episode, in the vocabulary's order (the first that fires is the outcome).
TERMINALS: dict[str, Detector] = {
    "collision": lambda x: x.team_contact,
    "goal": lambda x: goal_reached(x.team.s, x.s_goal, x.params.goal_threshold),
    "timeout": lambda x: x.step >= x.max_steps,
}

if tuple(VIOLATIONS) != VIOLATION_CUES or tuple(TERMINALS) != TERMINAL_CUES:
    raise ImportError(
        f"cue detectors {list(VIOLATIONS)} + {list(TERMINALS)} do not match the vocabulary's "
        f"{list(VIOLATION_CUES)} + {list(TERMINAL_CUES)} (protocol/vocabulary.py)"
    )


_NO_CUES: frozenset[str] = frozenset()


def violations_of(x: Situation) -> frozenset[str]:
    """The violation cues that fire at this step."""
    fired = [cue for cue, fires in VIOLATIONS.items() if fires(x)]
    return frozenset(fired) if fired else _NO_CUES


def outcome_of(x: Situation) -> str | None:
    """The terminal cue that ends the episode at this step, if any."""
    for cue, fires in TERMINALS.items():
        if fires(x):
            return cue
    return None
