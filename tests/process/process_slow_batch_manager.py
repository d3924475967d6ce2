"""A manager whose decisions take 30 ms per call, batched or not: while it decides, the events
of other simulators pile up, so a batched agent must hand them over together. Loaded by import
path (``--manager process_slow_batch_manager:SlowBatchManager``, PYTHONPATH = this folder)."""

from __future__ import annotations

import time

from manager_agent.managers import Decision, Manager


class SlowBatchManager(Manager):
    name = "slow-batch"

    def __init__(self, seed: int = 0) -> None:
        self.calls = 0

    def decide_batch(self, decisions: list[Decision]) -> list[str]:
        time.sleep(0.03)
        self.calls += 1
        return [d.drivers[d.event.seq % len(d.drivers)] for d in decisions]

    def decide(self, decision: Decision) -> str:
        return self.decide_batch([decision])[0]
