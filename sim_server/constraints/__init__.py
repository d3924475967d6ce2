"""The manager's constraints: the cues that make β = 1, and when β asks the manager."""

from sim_server.constraints.beta import ASKING_RULES, CueTracker
from sim_server.constraints.cues import (
    CUES,
    TERMINAL_CUES,
    VIOLATION_CUES,
    goal_reached,
    proximity_violation,
    speed_violation,
)

__all__ = [
    "ASKING_RULES",
    "CUES",
    "TERMINAL_CUES",
    "VIOLATION_CUES",
    "CueTracker",
    "goal_reached",
    "proximity_violation",
    "speed_violation",
]
