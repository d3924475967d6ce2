"""The baseline managers of the paper: random choice, and a solo driver always chosen."""

from __future__ import annotations

import numpy as np

from manager_agent.managers.base import Decision, Manager


class RandomManager(Manager):
    """Uniform choice among the team's drivers at every decision, from its own seeded stream."""

    name = "random"

    def __init__(self, seed: int = 0) -> None:
        self._rng = np.random.default_rng(seed)

    def decide(self, decision: Decision) -> str:
        drivers = decision.drivers
        return drivers[int(self._rng.integers(len(drivers)))]


class AlwaysManager(Manager):
    """Always the same driver: the solo baselines run as managed episodes."""

    def __init__(self, driver: str) -> None:
        self.driver = driver
        self.name = f"always-{driver}"

    def decide(self, decision: Decision) -> str:
        if self.driver not in decision.drivers:
            raise ValueError(
                f"{self.name}: the team has no driver {self.driver!r}; drivers: {list(decision.drivers)}"
            )
        return self.driver
