"""A manager whose every decision is a function of (sim id, episode, seq), for the hostile-peer
tests: a decision applied to another simulator's or another episode's exchange shows in the
results file as a driver that does not match the key. It logs every episode it ends or drops
(its "learning data"), one JSON line each, to compare with the simulators' results files."""

from __future__ import annotations

import json
import zlib

from manager_agent.managers.base import Decision, Manager
from protocol import Hello, Intervention


def keyed_driver(drivers: tuple[str, ...] | list[str], sim_id: str, episode: int, seq: int) -> str:
    return drivers[zlib.crc32(f"{sim_id}/{episode}/{seq}".encode()) % len(drivers)]


class KeyedManager(Manager):
    name = "keyed"

    def __init__(self, log_path: str) -> None:
        self._log = open(log_path, "a", buffering=1)  # noqa: SIM115
        self._decisions: dict[tuple[str, int], int] = {}

    def decide(self, decision: Decision) -> str:
        ev = decision.event
        key = (ev.sim_id, ev.episode)
        self._decisions[key] = self._decisions.get(key, 0) + 1
        return keyed_driver(decision.drivers, ev.sim_id, ev.episode, ev.seq)

    def episode_end(self, hello: Hello, event: Intervention, reward: float) -> None:
        n = self._decisions.pop((event.sim_id, event.episode), 0)
        self._write(sim_id=event.sim_id, run=event.run, episode=event.episode,
                    seed=event.seed, task=event.task, outcome=event.outcome, decisions=n)  # fmt: skip

    def episode_dropped(self, sim_id: str, episode: int, reason: str) -> None:
        self._decisions.pop((sim_id, episode), None)
        self._write(sim_id=sim_id, episode=episode, dropped=reason)

    def _write(self, **rec: object) -> None:
        self._log.write(json.dumps(rec) + "\n")

    def close(self) -> None:
        self._log.close()
