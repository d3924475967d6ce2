"""What an episode runner needs of its link to the managers: :class:`DelegationChannel` (one
exchange at a time) and :class:`ConcurrentChannel` (several in flight), so that a runner can
be driven by any channel (``SimulatorLink`` is both; the benchmark's in-process link is one)."""

from __future__ import annotations

from typing import Protocol

from protocol.keys import KeySpace
from protocol.messages import Delegation, Hello, Intervention


class NoManagerError(RuntimeError):
    """``request`` ended early: no manager is alive (or the accepted one vanished).

    Raised instead of returning None so that the simulator cannot mistake "nobody is there"
    for "the manager was slow"; the recommended reaction is to end the episode with outcome
    ``aborted`` and :meth:`SimulatorLink.wait_for_manager` before the next one.
    """


class DelegationChannel(Protocol):
    """What an episode runner needs from its link to the managers (``SimulatorLink`` is one)."""

    keys: KeySpace
    hello: Hello

    def request(self, event: Intervention, timeout_s: float | None = None) -> Delegation | None:
        """Publish a non-terminal event; the delegation that answers it, or None on timeout."""
        ...

    def publish(self, event: Intervention) -> None:
        """Publish an event nobody answers (a terminal one)."""
        ...

    def managers_alive(self) -> set[str]: ...

    def wait_for_manager(self, timeout_s: float, manager_id: str | None = None) -> bool: ...


class ConcurrentChannel(DelegationChannel, Protocol):
    """A channel with several exchanges in flight, for a runner of concurrent episodes:
    ``post`` publishes an event without waiting, ``wait`` takes the delegation of one posted
    (episode, seq) (``SimulatorLink`` is one)."""

    def post(self, event: Intervention) -> None: ...

    def wait(self, episode: int, seq: int, timeout_s: float | None = None) -> Delegation | None: ...


__all__ = ["ConcurrentChannel", "DelegationChannel", "NoManagerError"]
