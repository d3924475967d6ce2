"""The links ``hybrid-bench managed_episodes`` drives sim_server's run loop with: the manager in
this process (``InProcessLink``), or over Zenoh with the timing of each decision
(``TimedLink``), and the bare-Zenoh responder process its references talk to."""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, NamedTuple

from benchmarks.bare import BareRequester, declare_echo, serve_until_stopped
from manager_agent.agent import Agent
from protocol import Delegation, Hello, Intervention, KeySpace, ManagerLink, SimulatorLink
from protocol.transport import TransportConfig, open_session
from sim_server.episodes import EpisodeResult


def _quiet(_msg: str) -> None:
    """The run loop's log: silent here (a line per event would be timed too)."""


# --- the bare responder process ------------------------------------------------------------------


def _serve_reference(prefix: str, connect: str, reply_size: int) -> int:
    """The reference responders, until told to stop: the bare echo (``benchmarks.bare``,
    answering ``reply_size`` bytes) and a protocol-only manager (a ``ManagerLink`` answering
    ``drivers[0]``, no ``manager_agent``) on ``prefix``."""
    reply = b"r" * reply_size
    with open_session(TransportConfig(connect=(connect,))) as session:
        declare_echo(session, KeySpace(f"{prefix}/bare"), reply)
        handler = lambda hello, _event: hello.drivers[0]  # noqa: E731
        with ManagerLink(session, KeySpace(prefix), "bench-protocol-only", handler):
            serve_until_stopped(session, f"{prefix}/bare/stop")
    return 0


# --- the links the run loop talks to ---------------------------------------------------------------


class _Reply(NamedTuple):
    driver: str


class InProcessLink:
    """What ``EpisodeRunner.run_managed`` needs of a link, answered by an ``Agent`` in this process."""

    def __init__(self, hello: Hello, agent: Agent) -> None:
        self.hello = hello
        self.keys = KeySpace("inproc")
        self._agent = agent

    def request(self, event: Intervention, timeout_s: float | None = None) -> _Reply | None:
        driver = self._agent.handle(self.hello, event)
        return None if driver is None else _Reply(driver)

    def publish(self, event: Intervention) -> None:
        self._agent.handle(self.hello, event)  # the terminal event: the agent ends the episode

    def managers_alive(self) -> set[str]:
        return {"inproc"}

    def wait_for_manager(self, timeout_s: float, manager_id: str | None = None) -> bool:
        return True


@dataclass
class References:
    """What the paired pass compares each remote decision with (see the module docstring)."""

    bare: BareRequester
    protocol_only: SimulatorLink
    #: The protocol-only twin lives through every pass, so its episodes are numbered on across
    #: them: a manager drops an event whose (episode, seq) it has seen (a replay).
    twin_episode: int = -1


class _Wrapped:
    """A ``SimulatorLink`` seen through a wrapper: what the runner needs beside the timed
    calls, handed to the link as it is."""

    def __init__(self, link: SimulatorLink) -> None:
        self.link = link
        self.hello = link.hello
        self.keys = link.keys

    def publish(self, event: Intervention) -> None:
        self.link.publish(event)

    def managers_alive(self) -> set[str]:
        return self.link.managers_alive()

    def wait_for_manager(self, timeout_s: float, manager_id: str | None = None) -> bool:
        return self.link.wait_for_manager(timeout_s, manager_id)


class TimedLink(_Wrapped):
    """A ``SimulatorLink`` whose requests are timed; with ``refs``, each one is paired with a
    bare and a protocol-only round trip, in an order rotating from one decision to the next."""

    def __init__(self, link: SimulatorLink, refs: References | None) -> None:
        super().__init__(link)
        self.refs = refs
        self.remote_s: list[float] = []
        self.bare_s: list[float] = []
        self.protocol_s: list[float] = []

    def request(self, event: Intervention, timeout_s: float | None = None) -> Delegation | None:
        if self.refs is None:
            return self._remote(event, timeout_s)
        refs = self.refs
        payload = event.encode()  # built outside every timing
        if event.seq == 0:
            refs.twin_episode += 1
        twin = event.replace(
            sim_id=refs.protocol_only.hello.sim_id,
            episode=refs.twin_episode,
            run=refs.protocol_only.hello.run,
        )
        arms: list[Callable[[], Any]] = [
            lambda: self._timed(self.bare_s, lambda: refs.bare.request(payload, 2.0)),
            lambda: self._timed(self.protocol_s, lambda: refs.protocol_only.request(twin, 2.0)),
        ]
        k = len(self.remote_s) % 3
        reply = None
        for i in range(3):
            j = (i + k) % 3
            if j == 2:
                reply = self._remote(event, timeout_s)
            else:
                arms[j]()
        return reply

    def _remote(self, event: Intervention, timeout_s: float | None) -> Delegation | None:
        t0 = time.perf_counter()
        reply = self.link.request(event, timeout_s)
        self.remote_s.append(time.perf_counter() - t0)
        return reply

    @staticmethod
    def _timed(sink: list[float], fn: Callable[[], Any]) -> None:
        t0 = time.perf_counter()
        ok = fn()
        sink.append(time.perf_counter() - t0)
        if not ok:
            raise RuntimeError("a reference round trip got no reply")


class Played(NamedTuple):
    """What identifies an episode as played: two equal ones are the same episode."""

    seed: int
    task: str
    outcome: str
    steps: int
    decisions: tuple[str, ...]


class EpisodeCollector:
    """Stands in for the results writer: keeps every episode played (aborted ones too)."""

    def __init__(self) -> None:
        self.played: list[Played] = []

    def episode(self, result: EpisodeResult, **_extra: Any) -> None:
        r = result
        self.played.append(Played(r.seed, r.task, r.outcome, r.steps, tuple(r.decisions)))


class WaitTimedLink(_Wrapped):
    """A ``SimulatorLink`` for a run of several episodes at once (``post``/``wait``): it records
    how long the simulator is blocked in each ``wait``, the part of a round trip that the other
    episodes' stepping did not hide."""

    def __init__(self, link: SimulatorLink) -> None:
        super().__init__(link)
        self.wait_s: list[float] = []

    def post(self, event: Intervention) -> None:
        self.link.post(event)

    def wait(self, episode: int, seq: int, timeout_s: float | None = None) -> Delegation | None:
        t0 = time.perf_counter()
        reply = self.link.wait(episode, seq, timeout_s)
        self.wait_s.append(time.perf_counter() - t0)
        return reply

    def request(self, event: Intervention, timeout_s: float | None = None) -> Delegation | None:
        self.post(event)
        return self.wait(event.episode, event.seq, timeout_s)
