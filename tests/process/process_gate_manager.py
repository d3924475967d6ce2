"""A manager for the fault tests: it stalls once in the middle of an episode, on cue.

Loaded by import path in a real ``manager-agent`` (``--manager process_gate_manager:GateManager``,
with this directory on PYTHONPATH), so that a test can kill one side at a moment it *knows* is
mid-episode instead of guessing with a timer: at the first decision with ``seq >= hold_at_seq``
it writes the event's coordinates to ``marker`` (atomically) and sleeps ``hold_s`` before
answering. It always chooses the simulator's first driver, so a test can tell its answers
from another manager's.
"""

from __future__ import annotations

import json
import os
import time

from manager_agent.managers import Decision, Manager


class GateManager(Manager):
    """drivers[0] always; one stall of ``hold_s`` seconds at the first decision ``seq >= hold_at_seq``."""

    name = "gate"

    def __init__(self, marker: str, hold_s: float = 30.0, hold_at_seq: int = 2) -> None:
        self.marker = marker
        self.hold_s = hold_s
        self.hold_at_seq = hold_at_seq
        self._held = False

    def decide(self, decision: Decision) -> str:
        event = decision.event
        if not self._held and event.seq >= self.hold_at_seq:
            self._held = True
            where = {
                "sim_id": event.sim_id,
                "episode": event.episode,
                "seed": event.seed,
                "task": event.task,
                "seq": event.seq,
            }
            tmp = f"{self.marker}.tmp"
            with open(tmp, "w", encoding="utf-8") as f:
                json.dump(where, f)
            os.replace(tmp, self.marker)  # the test never reads half a file
            time.sleep(self.hold_s)
        return decision.drivers[0]
