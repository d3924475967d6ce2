"""A driver = a perception context + a policy. Only this module joins the two."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol

from sim_server.cars.car import Car
from sim_server.cars.interaction import Meeting
from sim_server.parameters import DrivingParams
from sim_server.perception import CarView, detects


@dataclass(frozen=True, slots=True)
class Neighbour:
    """Another car as a policy sees it: the car, where its path meets ours, whether it gives way
    to us (background cars ignore the team car, so the team must always give way to them), and
    whether we only follow it (a background car avoids the team car only when following it)."""

    car: Car
    meetings: tuple[Meeting, ...]
    gives_way: bool
    follow_only: bool = False


class Policy(Protocol):
    def act(self, me: Car, neighbours: list[Neighbour], params: DrivingParams) -> float: ...


@dataclass(frozen=True, slots=True)
class Driver:
    """``uid`` identifies the driver in the detection draws (not the car it drives), so the same
    seed, step, driver and observed car give the same draw whoever is in control."""

    name: str
    uid: int
    context: Any  # a perception context (sim_server.perception)
    policy: Policy
    glance_steps: int = 1

    def sees(self, me: CarView, other: CarView, seed: int, step: int) -> bool:
        p = self.context.detection_probability(me, other)
        if p >= 1.0:  # certain either way: no draw (as in detects, without the call)
            return True
        if p <= 0.0:
            return False
        return detects(p, seed, step, self.uid, other.id, self.glance_steps)
