"""The manager's constraints: how the simulator detects each cue, and when β asks the manager."""

from sim_server.constraints.beta import CueTracker
from sim_server.constraints.cues import (
    TERMINALS,
    VIOLATIONS,
    Situation,
    goal_reached,
    outcome_of,
    proximity_violation,
    speed_violation,
    violations_of,
)
from sim_server.constraints.quiet import QuietTest

__all__ = [
    "TERMINALS",
    "VIOLATIONS",
    "CueTracker",
    "QuietTest",
    "Situation",
    "goal_reached",
    "outcome_of",
    "proximity_violation",
    "speed_violation",
    "violations_of",
]
