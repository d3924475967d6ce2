"""One request's rendezvous between the simulator's thread and Zenoh's callback threads."""

from __future__ import annotations

import threading

from protocol.messages import Delegation


class Exchange:
    """One request's rendezvous between the simulator's thread and Zenoh's callback threads.

    Exactly one party settles it: the delegation callback (a valid answer), the liveliness
    callback or ``close`` (an abort), or the waiter itself when its timeout passes. ``_claim``
    is a non-blocking lock acquire, atomic without any mutex, so the hot path takes no lock
    but the one it waits on. A fresh exchange per request means that a late signal can only
    touch a finished exchange, never the next one.
    """

    __slots__ = ("_claim", "_done", "aborted", "deadline", "key", "result")

    def __init__(self, key: tuple[int, int], deadline: float = 0.0) -> None:
        self.key = key
        self.deadline = deadline  # time.monotonic() when the simulator stops waiting
        self.result: Delegation | None = None
        self.aborted: str | None = None
        self._claim = threading.Lock()
        self._done = threading.Lock()
        self._done.acquire()

    def settle(self, result: Delegation | None, aborted: str | None = None) -> bool:
        """Settle with an answer or an abort reason; False if somebody settled first."""
        if not self._claim.acquire(False):
            return False
        self.result = result
        self.aborted = aborted
        self._done.release()  # last: the waiter needs the GIL as soon as it wakes
        return True

    def wait(self, timeout_s: float) -> None:
        """Return once settled, settling as a timeout (result None) when it runs out."""
        if not self._done.acquire(timeout=timeout_s) and not self.settle(None):
            # Settled in the instant the timeout ran out: its fields are set before the
            # release, which is imminent.
            self._done.acquire(timeout=5.0)


__all__ = ["Exchange"]
