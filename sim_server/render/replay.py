"""Replaying an episode into frames: the poses, the cues, every driver's detections, the β
points with the driver chosen at each, switches and the outcome. Nothing here draws (no Pillow):
the frames are plain data, and the replay runs the simulator exactly as the recorded run did.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Any

from sim_server.episodes import Episode, Scenario
from sim_server.render.sight import Sight, sights
from sim_server.teams import Team

Pose = tuple[float, float, float]


@dataclass(frozen=True)
class Frame:
    """One simulated step as drawn. The first five fields are the pose data every caller
    gives; the others default to "not recorded", so a frame built by hand still draws.

    ``sights[d][c]``: driver d's perception of background car c (``None``: the car has left);
    ``chosen``: the driver delegated at this step's β point (``None``: no point at this step);
    ``outcome``: how the episode ended, on its last frame."""

    step: int
    driver: str | None
    poses: tuple[Pose, ...]
    active: tuple[bool, ...]
    cues: tuple[str, ...]
    sights: tuple[tuple[Sight | None, ...], ...] | None = None
    chosen: str | None = None
    outcome: str | None = None

    @property
    def acting(self) -> str | None:
        """The driver who acts on this step's detections: the one chosen at its β point if
        there is one (a delegation takes effect at once), else the one in control."""
        return self.chosen or self.driver


@dataclass(frozen=True)
class Event:
    """Something the replay marks where it happened: a β point (``point``, the manager asked
    and chose ``driver``), a ``switch`` (from ``before`` to ``driver``), or the ``collision``."""

    step: int
    kind: str
    x: float
    y: float
    driver: str | None = None
    before: str | None = None


def frame_of(ep: Episode, cues: tuple[str, ...] = ()) -> Frame:
    """The episode's current state as a frame, with every driver's detections."""
    outcome = ep.result().outcome if ep.done else None
    return Frame(
        ep.step_count,
        ep.controller,
        tuple(c.path.pose(c.s) for c in ep.cars),
        tuple(ep.is_active(c.id) for c in ep.cars),
        tuple(cues),
        sights(ep),
        None,
        outcome,
    )


def record(
    scenario: Scenario, team: Team, task: str, seed: int, decisions: Sequence[str], **kw: Any
) -> tuple[Episode, list[Frame]]:
    """Replay an episode from its seed and decisions, keeping a frame per step (the start
    included). A decision list shorter than the episode's points repeats its last entry (a
    solo run is one entry). ``kw`` goes to :class:`Episode` (e.g. ``asking_rule``)."""
    frames: list[Frame] = []

    def keep(ep: Episode, cues: tuple[str, ...]) -> None:
        frames.append(frame_of(ep, cues))

    def decide(_point: object) -> str:
        choice = next(it, last)
        frames[-1] = replace(frames[-1], chosen=choice)  # this step's frame: its β point
        return choice

    ep = Episode(scenario, team, task, seed, on_step=keep, **kw)
    it = iter(decisions)
    last = decisions[-1]
    result = ep.run(decide)
    frames[-1] = replace(frames[-1], outcome=result.outcome)
    return ep, frames


def mismatch(ep: Episode, recorded: dict[str, Any]) -> str | None:
    """How a replay differs from its record (outcome, steps, decisions), or ``None``: a replay
    that does not reproduce its record must not be shown as that episode."""
    got = ep.result()
    want = (recorded.get("outcome"), recorded.get("steps"))
    if (got.outcome, got.steps) != want:
        return (
            f"the replay ends in {got.outcome} at step {got.steps}, the record in "
            f"{want[0]} at step {want[1]} (recorded by another version of the simulator?)"
        )
    if recorded.get("decisions") and got.decisions != list(recorded["decisions"]):
        return "the replay's decisions differ from the record's"
    return None


def nearest_car(frame: Frame) -> int | None:
    """The active background car closest to the team car: the one it collided with."""
    x, y, _ = frame.poses[0]
    best = None
    for i, ((cx, cy, _), on) in enumerate(
        zip(frame.poses[1:], frame.active[1:], strict=True), start=1
    ):
        d = math.hypot(cx - x, cy - y)
        if on and (best is None or d < best[0]):
            best = (d, i)
    return None if best is None else best[1]


def events_of(frames: Sequence[Frame]) -> list[Event]:
    """The β points, switches and the collision among these frames, in order."""
    out: list[Event] = []
    for f in frames:
        x, y, _ = f.poses[0]
        if f.chosen is not None:
            out.append(Event(f.step, "point", x, y, f.chosen, f.driver))
            if f.driver is not None and f.chosen != f.driver:
                out.append(Event(f.step, "switch", x, y, f.chosen, f.driver))
        if f.outcome == "collision" or "collision" in f.cues:
            other = nearest_car(f)
            if other is not None:
                ox, oy, _ = f.poses[other]
                x, y = (x + ox) / 2, (y + oy) / 2
            out.append(Event(f.step, "collision", x, y))
    return out


def pick_frame(frames: Sequence[Frame]) -> tuple[int, str]:
    """The frame a single-image replay shows, and what it is: the last one, which is the
    collision, the goal or the time limit."""
    last = frames[-1]
    what = {"collision": "the collision", "goal": "the goal", "timeout": "the time limit"}
    return len(frames) - 1, what.get(last.outcome or "", "the last frame")
