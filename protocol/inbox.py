"""The manager link's pull mode: valid events wait here, with the losses of their simulators in
order, until the manager's own thread takes them (like zenoh-python's queued subscribers)."""

from __future__ import annotations

import threading
import time
from collections import deque
from collections.abc import Callable
from typing import Final, NamedTuple

from protocol.link import LinkClosedError
from protocol.messages import Hello, Intervention

#: Events that may wait; beyond it the oldest is dropped (and counted).
MAX_WAITING: Final = 4096


class Received(NamedTuple):
    """An event taken from a pull-mode link, with its simulator's hello."""

    hello: Hello
    event: Intervention


class Inbox:
    """Events (``Received``) and simulator losses (their id) in arrival order; thread-safe.

    ``take`` returns the events and runs ``on_lost`` for each loss on the taking thread, in
    order with the events, so a manager's state is touched by that thread only.
    """

    def __init__(self) -> None:
        self._items: deque[Received | str] = deque()
        self._arrived = threading.Condition(threading.Lock())
        self.closed = False
        self.dropped = 0

    def put(self, item: Received | str) -> None:
        with self._arrived:
            if len(self._items) >= MAX_WAITING:
                # The oldest *event* goes: a loss must still be told.
                oldest = next(
                    (i for i, x in enumerate(self._items) if not isinstance(x, str)), None
                )
                if oldest is not None:
                    del self._items[oldest]
                    self.dropped += 1
            self._items.append(item)
            self._arrived.notify()

    def __len__(self) -> int:
        return len(self._items)

    def close(self) -> None:
        with self._arrived:
            self.closed = True
            self._arrived.notify_all()

    def take(
        self, timeout_s: float | None, most: int, on_lost: Callable[[str], None]
    ) -> list[Received]:
        """Up to ``most`` events, waiting up to ``timeout_s`` (None: for ever) for the first."""
        deadline = None if timeout_s is None else time.monotonic() + timeout_s
        while True:
            with self._arrived:
                while not self._items:
                    if self.closed:
                        raise LinkClosedError("the manager link is closed")
                    left = None if deadline is None else deadline - time.monotonic()
                    if left is not None and left <= 0:
                        return []
                    # Never an untimed wait: a signal handler must be able to end it.
                    self._arrived.wait(0.5 if left is None else min(left, 0.5))
                head = self._items[0]
                if isinstance(head, str):
                    lost = self._items.popleft()
                else:
                    # Events up to the next loss, which stays for the next call: the manager
                    # must see every event before the loss that follows them.
                    out: list[Received] = []
                    while self._items and len(out) < most and not isinstance(self._items[0], str):
                        out.append(self._items.popleft())  # type: ignore[arg-type]
                    return out
            on_lost(lost)  # outside the lock, on the taking thread


__all__ = ["MAX_WAITING", "Inbox", "Received"]
