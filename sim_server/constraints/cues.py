"""The cues of the intervention function β (paper, "Manager Behavior"), as pure functions of the
state, so they are tested alone on constructed states.

The proximity cue uses the drivers' own interaction distance (``sim_server.cars.interaction``):
a driver that keeps clear of what it sees does not fire it.
"""

from __future__ import annotations

from collections.abc import Iterable

from protocol import CUES as CUES
from sim_server.cars.car import Car
from sim_server.cars.interaction import Link, closest_contact

VIOLATION_CUES = ("speed", "proximity")  # constraints whose violation asks the manager
TERMINAL_CUES = ("collision", "goal", "timeout")  # end the episode; the event needs no reply


def speed_violation(v: float, limit: float, tolerance: float) -> bool:
    """Above the current section's maximum by more than the tolerance."""
    return v > limit + tolerance


def proximity_violation(
    team: Car, others: Iterable[tuple[Car, tuple[Link, ...]]], d_safe: float, clear: float
) -> bool:
    """Closer than the safe distance to a car that shares or crosses the team's path."""
    for car, links in others:
        c = closest_contact(links, team.s, car.s, clear)
        if c is not None and c.distance < d_safe:
            return True
    return False


def goal_reached(s: float, s_goal: float, threshold: float) -> bool:
    """Within the threshold of the goal along the path; a car that overshoots in one step
    (0.95 m at 9.5 m/s) still counts."""
    return s >= s_goal - threshold
