"""A car's state. Cars follow their path exactly, so the state is the arc length `s` along the
path and the speed `v`; the pose is derived from the path when needed.
"""

from __future__ import annotations

from dataclasses import dataclass

from sim_server.roads import Route


@dataclass(slots=True)
class Car:
    id: int  # vehicle number: drivers act in increasing id; ties in priority go to the lower id
    path: Route
    s: float  # m along the path
    v: float  # m/s, never negative
    color: tuple[int, int, int]
    is_team: bool = False
    length: float = 4.5
    width: float = 1.8

    def pose(self) -> tuple[float, float, float]:
        return self.path.pose(self.s)

    def advance(self, accel: float, dt: float, v_cap: float = float("inf")) -> None:
        """Integrate one step: speed first (kept in [0, v_cap]), then position with that speed.
        Semi-implicit Euler keeps a braking car from creeping backwards."""
        v = self.v + accel * dt
        self.v = 0.0 if v < 0.0 else (v_cap if v > v_cap else v)
        self.s += self.v * dt
