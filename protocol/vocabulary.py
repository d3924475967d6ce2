"""The words of protocol version 1: cues, outcomes, asking rules. Written once, here.

Everything else reads these tables: the message schema (which values a field may take), the
simulator (which cues it detects, in which order an event lists them, the observation's cue
flags), the manager's reward (the cost of each cue's onset) and the suite's tables. Adding a
cue is a line in :data:`CUE_SPECS` and, for a violation cue, its detector in
``sim_server/constraints/cues.py``; it changes the protocol's version (README.md,
"Versioning").
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Final, Literal, TypeAlias

CueKind: TypeAlias = Literal["start", "violation", "terminal"]


@dataclass(frozen=True)
class CueSpec:
    """One cue: its wire name, its kind and what it costs the manager.

    ``kind``: ``start`` marks an episode's first point; a ``violation`` cue is a constraint
    whose violation makes β ask the manager; a ``terminal`` cue ends the episode (its event
    needs no reply). ``cost``: c_x of the paper's reward (Table 3), what one onset of the cue
    costs, 0 for a cue the reward does not count.
    """

    name: str
    kind: CueKind
    cost: float
    meaning: str


#: Every cue of version 1, in the order of the hello's ``cues`` and of the observation's
#: ``cue.*`` flags.
CUE_SPECS: Final = (
    CueSpec("speed", "violation", 5.0, "above the road section's speed limit (plus tolerance)"),
    CueSpec(
        "proximity",
        "violation",
        20.0,
        "closer than the minimum safe distance to a car that shares or crosses the team's path",
    ),
    CueSpec("collision", "terminal", 75.0, "the team car touched another car"),
    CueSpec("start", "start", 0.0, "the episode's first point (seq 0)"),
    CueSpec("goal", "terminal", 0.0, "the team car reached its goal"),
    CueSpec("timeout", "terminal", 0.0, "the episode's time limit passed"),
)

CUES: Final = tuple(c.name for c in CUE_SPECS)
VIOLATION_CUES: Final = tuple(c.name for c in CUE_SPECS if c.kind == "violation")
TERMINAL_CUES: Final = tuple(c.name for c in CUE_SPECS if c.kind == "terminal")
#: The order in which an event lists the cues that fire: the start, violations, terminal ones.
EVENT_CUE_ORDER: Final = tuple(
    c.name for kind in ("start", "violation", "terminal") for c in CUE_SPECS if c.kind == kind
)
#: The paper's reward costs c_x: the cues whose onsets the reward counts.
CUE_COSTS: Final = {c.name: c.cost for c in CUE_SPECS if c.cost}

#: How an episode can end: a terminal cue's name, or ``aborted`` (stopped by the simulator:
#: no manager left, no delegation in time).
OUTCOMES: Final = (*TERMINAL_CUES, "aborted")

#: When the simulator asks: at every step a violation lasts (the paper's literal β), only when a
#: violation starts, or at every violating step and also once a simulated second ("periodic",
#: beyond the paper; a point it adds carries no cue).
ASKING_RULES: Final = ("every_step", "on_onset", "periodic")

# Literal types of the schema, built from the tables (a type checker sees ``str``).
Cue: TypeAlias = Literal[CUES]  # type: ignore[valid-type]
Outcome: TypeAlias = Literal[OUTCOMES]  # type: ignore[valid-type]
AskingRule: TypeAlias = Literal[ASKING_RULES]  # type: ignore[valid-type]

__all__ = [
    "ASKING_RULES",
    "CUES",
    "CUE_COSTS",
    "CUE_SPECS",
    "EVENT_CUE_ORDER",
    "OUTCOMES",
    "TERMINAL_CUES",
    "VIOLATION_CUES",
    "AskingRule",
    "Cue",
    "CueKind",
    "CueSpec",
    "Outcome",
]
