"""What each driver of the team perceives at the current step, and why it misses a car.

A replay shows *every* driver's detections, not only the controlling one's: the other driver's
perception is what a switch would have given. The detections come from
:meth:`Episode.detections`, the same counter-based draws the controlling driver acts on, so
reading them never changes the episode (the draws are a hash, not a generator).
"""

from __future__ import annotations

from dataclasses import dataclass

from sim_server.episodes import Episode
from sim_server.perception import CarView

#: Why a driver of this context kind misses a car it could have seen (0 < p < 1, the draw
#: failed): the word the replay prints beside the car and explains in its legend.
MISS_REASONS: dict[str, str] = {
    "color_blind": "colour",
    "night": "dark",
    "fog": "fog",
    "distracted": "masked",
}
#: A car beyond the sensing radius: nobody sees it, not a perception error.
FAR = "far"
#: A car in range that this context can never detect (p = 0: a masked sector, full distraction).
HIDDEN = "masked"
#: What the legend says each reason means.
REASON_TEXT: dict[str, str] = {
    "colour": "colour not recognised",
    "dark": "outside the headlights",
    "fog": "lost in the fog",
    "masked": "in a masked sector",
    FAR: "beyond the sensing radius",
    "chance": "missed by the draw",
}


@dataclass(frozen=True, slots=True)
class Sight:
    """One driver's perception of one background car at one step: detected or not, with the
    detection probability of its context and, for a miss, a reason from ``REASON_TEXT``."""

    detected: bool
    p: float
    why: str = ""

    @property
    def colour_miss(self) -> bool:
        """A colour-blind misrecognition: drawn apart from other misses."""
        return not self.detected and self.why == MISS_REASONS["color_blind"]


def car_views(ep: Episode) -> list[CarView]:
    """The cars as perception sees them at this step (pose, size, colour, id)."""
    return [CarView(*c.path.pose(c.s), c.length, c.width, c.color, c.id) for c in ep.cars]


def miss_reason(context: object, me: CarView, other: CarView, p: float) -> str:
    """Why a driver of ``context`` did not detect ``other`` (which had probability ``p``)."""
    in_range = getattr(context, "in_range", None)
    if in_range is not None and not in_range(me, other):
        return FAR
    if p <= 0.0:
        return HIDDEN
    kind = getattr(context, "kind", "")
    if kind == "night" and context.in_headlights(me, other):  # type: ignore[attr-defined]
        return "chance"
    return MISS_REASONS.get(kind, "chance")


def sights(ep: Episode) -> tuple[tuple[Sight | None, ...], ...]:
    """Per driver of the team, per background car (``None`` once it has left the map), what
    that driver perceives at the episode's current step."""
    n = len(ep.cars) - 1
    flags = ep.detections(n)
    views = car_views(ep)
    me = views[0]
    rows = []
    for i, driver in enumerate(ep.team.drivers):
        row: list[Sight | None] = []
        for j, car in enumerate(ep.cars[1:]):
            if not ep.is_active(car.id):
                row.append(None)
                continue
            p = driver.context.detection_probability(me, views[car.id])
            seen = flags[i * n + j] > 0.5
            row.append(
                Sight(seen, p, "" if seen else miss_reason(driver.context, me, views[car.id], p))
            )
        rows.append(tuple(row))
    return tuple(rows)
