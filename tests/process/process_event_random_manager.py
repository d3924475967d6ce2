"""A random manager whose every draw is a function of the event alone (its seed, task and seq,
and the manager's seed): the same seed plays the same episode however the simulator orders
its episodes, so a run of K episodes at once can be compared with one at a time episode by
episode. Loaded by import path (``--manager process_event_random_manager:EventRandomManager``,
PYTHONPATH = this folder)."""

from __future__ import annotations

import random

from manager_agent.managers import Decision, Manager


class EventRandomManager(Manager):
    name = "event-random"

    def __init__(self, seed: int = 0) -> None:
        self.seed = seed

    def decide(self, decision: Decision) -> str:
        e = decision.event
        rng = random.Random(f"{self.seed}/{e.seed}/{e.task}/{e.seq}")
        return decision.drivers[rng.randrange(len(decision.drivers))]
