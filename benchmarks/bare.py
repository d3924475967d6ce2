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

The responders run in a process of their own, as a manager does: :func:`responder_process`
on the requester's side, :func:`serve_until_stopped` on theirs.
"""

from __future__ import annotations

import contextlib
import signal
import subprocess
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path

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


@contextlib.contextmanager
def responder_process(
    cmd: list[str], session: zenoh.Session, stop_key: str, cwd: Path, env: dict[str, str] | None
) -> Iterator[subprocess.Popen[str]]:
    """The responders in a process of their own, the manager's side as in the protocol's
    deployment: ``cmd`` (its side is :func:`serve_until_stopped`) runs until it says it is
    ready; on a normal exit it is told to stop by a put on ``stop_key`` and waited for, and it
    is killed if it has not stopped (or the caller failed)."""
    child = subprocess.Popen(
        cmd, cwd=cwd, env=env, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, text=True
    )
    try:
        assert child.stdout is not None
        child.stdout.readline()  # "ready"
        yield child
        session.put(stop_key, b"")
        child.wait(10)
    finally:
        if child.poll() is None:
            child.kill()
            child.wait()


def serve_until_stopped(
    session: zenoh.Session, stop_key: str, limit_s: float | None = None
) -> None:
    """The responder process's side of :func:`responder_process`, once its responders are
    declared: say so on stdout, then return when a put arrives on ``stop_key``, on SIGINT or
    SIGTERM, or after ``limit_s``. Timed waits: a flag set by a signal handler must end it."""
    stop = threading.Event()
    for signum in (signal.SIGINT, signal.SIGTERM):
        signal.signal(signum, lambda *_: stop.set())
    session.declare_subscriber(stop_key, lambda _sample: stop.set())
    print("ready", flush=True)
    deadline = None if limit_s is None else time.monotonic() + limit_s
    while not stop.wait(0.2):
        if deadline is not None and time.monotonic() >= deadline:
            return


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
