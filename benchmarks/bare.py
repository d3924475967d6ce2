"""The reference the Zenoh benchmarks divide by: a round trip with the protocol's shape, bare.

The same Zenoh calls, entities and key shapes as the protocol, with no encoding, validation
or link logic: an event put on a simulator's event key, heard by a subscriber on the wildcard
of every simulator's events (as a manager's); the responder reads what any receiver of that
subscription must (the sample's key, which says which simulator sent the event: the
protocol's manager checks it against the event's sim id, this responder routes its answer by
it; and the payload's bytes) and puts the answer on that simulator's delegation key; the
requester reads the answer's bytes and wakes, waiting on a lock with a timeout as
``SimulatorLink.request`` does. Each benchmark runs it in the same processes and the same run
as what it measures.

``reads=False`` gives the earlier reference, which never looked at what it received (it
replied to a fixed key): kept so that a run can show both ratios.
"""

from __future__ import annotations

import threading
from collections.abc import Callable

import zenoh

from protocol.keys import KeySpace

SIM_ID = "bench-sim"
_BLOCK = zenoh.CongestionControl.BLOCK


def declare_echo(
    session: zenoh.Session,
    keys: KeySpace,
    answer: bytes | Callable[[bytes], bytes],
    *,
    reads: bool = True,
) -> None:
    """The responder: every event on ``keys`` is answered with ``answer`` (fixed bytes, or
    bytes computed from the event's, for a reference that does some work)."""
    pub = session.declare_publisher(
        keys.delegation(SIM_ID), congestion_control=_BLOCK, express=True
    )
    if not reads:
        assert isinstance(answer, bytes)
        session.declare_subscriber(keys.all_events, lambda _sample: pub.put(answer))
        return
    publishers = {keys.event(SIM_ID): pub}  # by event key: where each simulator's answer goes

    def on_event(sample: zenoh.Sample) -> None:
        to = publishers[str(sample.key_expr)]
        data = sample.payload.to_bytes()
        to.put(answer if isinstance(answer, bytes) else answer(data))

    session.declare_subscriber(keys.all_events, on_event)


class BareRequester:
    """The requester: put, then wait for the answer on a lock (``read`` runs on its bytes)."""

    def __init__(
        self,
        session: zenoh.Session,
        keys: KeySpace,
        read: Callable[[bytes], object] | None = None,
        *,
        reads: bool = True,
    ) -> None:
        self._wake = threading.Lock()
        self._wake.acquire()
        self._read = read
        self._reads = reads
        self._pub = session.declare_publisher(
            keys.event(SIM_ID), congestion_control=_BLOCK, express=True
        )
        self._sub = session.declare_subscriber(keys.delegation(SIM_ID), self._on_answer)

    def _on_answer(self, sample: zenoh.Sample) -> None:
        if self._reads:
            data = sample.payload.to_bytes()
            if self._read is not None:
                self._read(data)
        self._wake.release()

    def request(self, payload: bytes, timeout_s: float) -> bool:
        """True when the answer came within ``timeout_s``."""
        self._pub.put(payload)
        return self._wake.acquire(timeout=timeout_s)
