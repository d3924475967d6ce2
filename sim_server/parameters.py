"""The driving parameters of the paper's Table 1, plus the defaults this project chose where the
paper is silent. One frozen dataclass so a scenario, the drivers and the β cues read the same
numbers; override fields with `dataclasses.replace` or a config table.
"""

from __future__ import annotations

from dataclasses import dataclass, fields, replace
from typing import Any


@dataclass(frozen=True, slots=True)
class DrivingParams:
    # --- paper, Table 1 ---
    min_safe_distance: float = 10.0  # m: the proximity cue and the drivers' interaction test
    goal_threshold: float = 1.0  # m along the team's path
    v_max_straight: float = 9.5  # m/s
    v_max_left: float = 3.5  # m/s
    v_max_right: float = 2.5  # m/s
    dt: float = 0.1  # s between actions
    accel: float = 1.0  # m/s^2, the "accelerate" action
    decel: float = -1.8  # m/s^2, the "decelerate" action
    # --- ours, where the paper is silent (docs/simulator.md) ---
    speed_tolerance: float = 0.05  # m/s above the limit before the speed cue fires
    brake_plan_decel: float = (
        1.5  # m/s^2 a driver plans with when braking ahead of a turn (< |decel|: margin)
    )
    horizon: float = 5.0  # s of constant-speed interaction prediction
    clear_distance: float = (
        4.5  # m past a conflict point after which a car has cleared it (one car length)
    )
    car_length: float = 4.5  # m
    car_width: float = 1.8  # m

    @property
    def actions(self) -> tuple[float, float, float]:
        """The three driver actions, in the order accelerate, no-op, decelerate."""
        return (self.accel, 0.0, self.decel)

    def limit(self, section: int) -> float:
        """Maximum speed of a road section (``roads.geometry.Section``: 0 straight, 1 left
        turn, 2 right turn; these fields in that order)."""
        return (self.v_max_straight, self.v_max_left, self.v_max_right)[section]

    @classmethod
    def from_mapping(cls, values: dict[str, Any]) -> DrivingParams:
        """Build from a config table; an unknown key is an error, not a silent no-op."""
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(values) - known)
        if unknown:
            raise ValueError(f"unknown driving parameter(s) {unknown}; known: {sorted(known)}")
        return replace(cls(), **{k: float(v) for k, v in values.items()})
