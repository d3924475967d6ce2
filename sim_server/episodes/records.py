"""What an episode hands out and what it keeps: the decision point (the protocol's
intervention event, before encoding), the record of a finished episode, and the mutable state
that a snapshot copies."""

from __future__ import annotations

from dataclasses import dataclass, field, fields

from sim_server.constraints import CueTracker


@dataclass(frozen=True, slots=True)
class DecisionPoint:
    """A state where β = 1: what the manager is told (the protocol's intervention event)."""

    seq: int
    step: int
    t: float
    cues: tuple[str, ...]
    onsets: dict[str, int]  # cue onsets since the previous point
    driver: str | None  # in control until now; None at the start
    obs: tuple[float, ...]
    terminal: bool
    outcome: str | None  # "goal" | "collision" | "timeout" when terminal


@dataclass
class EpisodeResult:
    seed: int
    task: str
    team: str
    outcome: str
    steps: int
    decisions: list[str]  # the driver chosen at each non-terminal point
    points: int  # points where β = 1, terminal included
    onset_counts: dict[str, int]
    driver_steps: dict[str, int]
    switches: int
    background_collisions: int = 0
    cue_steps: dict[str, int] = field(default_factory=dict)  # steps each violation lasted
    # where each switch of driver happened: step, task progress, the nearest interacting car's
    # interaction distance (m; None: no car interacts) and the cues of its decision point
    switch_points: list[dict] = field(default_factory=list)


@dataclass
class State:
    """Everything that changes during an episode: what a snapshot copies."""

    s: list[float]
    v: list[float]
    active: list[bool]
    step: int = 0
    ctrl: int | None = None
    seq: int = 0
    awaiting: bool = False  # a non-terminal point was returned and awaits its delegation
    done: bool = False
    outcome: str | None = None
    contacts: tuple[tuple[int, int], ...] = ()
    onsets_since: dict[str, int] = field(default_factory=dict)
    decisions: list[str] = field(default_factory=list)
    driver_steps: list[int] = field(default_factory=list)
    switches: int = 0
    bg_collisions: int = 0
    cue_steps: dict[str, int] = field(default_factory=dict)
    draw_seed: int | None = None  # the seed of the detection draws, once re-keyed (None: own)
    rekey_step: int = 0  # the step the re-keying took effect
    keep_glance: bool = False  # a glance in progress at the re-keying keeps its own draw
    point_cues: tuple[str, ...] = ()  # the cues of the point that awaits its delegation
    switch_points: list[dict] = field(default_factory=list)

    def copy(self) -> State:
        """Every list and dict anew (their items are immutable), so a branch cannot alter the
        snapshot it came from; a field added later is copied without being listed here."""
        return State(**{f.name: _fresh(getattr(self, f.name)) for f in fields(self)})


def _fresh(value):
    if isinstance(value, list):
        return list(value)
    if isinstance(value, dict):
        return dict(value)
    return value


@dataclass(frozen=True)
class Snapshot:
    state: State
    tracker: CueTracker
