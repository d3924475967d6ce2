"""The reference the Zenoh benchmarks divide by: a round trip with the protocol's shape, bare.

The same Zenoh calls, entities and key shapes as the protocol (an event put on a simulator's
event key, heard by a subscriber on the wildcard of every simulator's events, as a manager's;
the answer put on that simulator's delegation key; the requester waiting on a lock with a
timeout, the wait ``SimulatorLink.request`` uses), with no encoding, validation or link logic.
Each benchmark runs it in the same processes and the same run as what it measures.
"""

from __future__ import annotations

import threading
from collections.abc import Callable

import zenoh

from protocol.keys import KeySpace

SIM_ID = "bench-sim"
_BLOCK = zenoh.CongestionControl.BLOCK


def declare_echo(
    session: zenoh.Session, keys: KeySpace, answer: bytes | Callable[[zenoh.Sample], bytes]
) -> None:
    """The responder: every event on ``keys`` is answered with ``answer`` (fixed bytes, or
    bytes computed from the sample, for a reference that does some work)."""
    pub = session.declare_publisher(
        keys.delegation(SIM_ID), congestion_control=_BLOCK, express=True
    )
    if isinstance(answer, bytes):
        session.declare_subscriber(keys.all_events, lambda _sample: pub.put(answer))
    else:
        session.declare_subscriber(keys.all_events, lambda sample: pub.put(answer(sample)))


class BareRequester:
    """The requester: put, then wait for the answer on a lock (``read`` runs on the answer)."""

    def __init__(
        self,
        session: zenoh.Session,
        keys: KeySpace,
        read: Callable[[zenoh.Sample], object] | None = None,
    ) -> None:
        self._wake = threading.Lock()
        self._wake.acquire()
        self._read = read
        self._pub = session.declare_publisher(
            keys.event(SIM_ID), congestion_control=_BLOCK, express=True
        )
        self._sub = session.declare_subscriber(keys.delegation(SIM_ID), self._on_answer)

    def _on_answer(self, sample: zenoh.Sample) -> None:
        if self._read is not None:
            self._read(sample)
        self._wake.release()

    def request(self, payload: bytes, timeout_s: float) -> bool:
        """True when the answer came within ``timeout_s``."""
        self._pub.put(payload)
        return self._wake.acquire(timeout=timeout_s)
