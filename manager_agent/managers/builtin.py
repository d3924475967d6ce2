"""The baseline managers of the paper: random choice, and a solo driver always chosen; and a
random choice that depends on the event alone."""

from __future__ import annotations

import random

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


class EventRandomManager(Manager):
    """Uniform choice whose every draw is a function of the event alone (the manager's seed,
    the episode's seed and task, the event's seq). ``random`` draws from one stream in the
    order it is asked, so a simulator that runs several episodes at once (``sim-server
    --concurrent``) gets other draws per episode than one that runs them one at a time; with
    this one the same seed plays the same episode whatever the order."""

    name = "event-random"

    def __init__(self, seed: int = 0) -> None:
        self.seed = seed

    def decide(self, decision: Decision) -> str:
        e = decision.event
        rng = random.Random(f"{self.seed}/{e.seed}/{e.task}/{e.seq}")
        return decision.drivers[rng.randrange(len(decision.drivers))]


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
