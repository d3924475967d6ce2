"""The manager of ``hybrid-bench managed_episodes``: a uniform random driver whose every draw is
a function of the event alone (the manager's seed, the episode's seed and task, the event's
seq). A simulator that runs several episodes at once asks in another order than one that runs
them one at a time; with this manager the same seed still plays the same episode, so every arm
of the benchmark plays identical episodes (and the benchmark checks it). Imports only
``manager_agent``: ``manager-agent`` loads it by import path."""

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
