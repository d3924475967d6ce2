"""A researcher's own context in a file of its own: registered on import, named in a team file."""

from __future__ import annotations

import math
from dataclasses import dataclass

from sim_server.perception import CarView, Context, register_context


@register_context("test_rain")
@dataclass(frozen=True, kw_only=True)
class RainContext(Context):
    """Detection falls linearly to zero at ``visibility`` metres."""

    visibility: float = 30.0

    def detection_probability(self, observer: CarView, target: CarView) -> float:
        d = math.hypot(target.x - observer.x, target.y - observer.y)
        return max(0.0, 1.0 - d / self.visibility) if d <= self.sensing_radius else 0.0
