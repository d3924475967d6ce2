"""Where a simulator's delegations wait until they are read: a Zenoh FIFO, drained by the
simulator's own thread, and by a helper thread only while that thread is blocked waiting.

Why not a Zenoh callback: zenoh-python runs a Python callback on a thread of its own, which
must take the GIL from the thread that steps the episodes for every reply. With several
episodes in flight (``sim-server --concurrent K``) the reply of one episode almost always
arrives while another steps, so each reply cost a GIL hand-off (the stepping thread stopped in
its next ``put`` until the callback ran) on top of the callback's own work. Here the stepping
thread reads the replies waiting in the FIFO itself, in arrival order, at each ``wait``
(``try_recv``: no other thread, no hand-off); only when it must block (nothing answered its
exchange yet, the usual case with one episode at a time) does it let the helper thread block in
the FIFO's ``recv`` and settle the exchange as the callback did, so that the wait stays a lock
wait with a timeout. The helper also reads the FIFO every ``PERIOD_S`` while nobody waits, so
that replies nobody asked for (stray, forged, a flood) are counted and never fill the FIFO:
a full FIFO would stop Zenoh's reception from that peer, liveliness included.
"""

from __future__ import annotations

import contextlib
import threading
from collections.abc import Callable
from typing import Final

import zenoh

from protocol.exchange import Exchange
from protocol.link import log

#: Delegations that may wait in the FIFO (zenoh-python's default channel, which its callbacks
#: ran on before, holds as many).
CAPACITY: Final = 256
#: How often the helper reads the FIFO while the simulator's thread does not wait.
PERIOD_S: Final = 0.05


class ReplyQueue:
    """The delegation subscriber of one simulator link and who reads it (module docstring).

    ``take(sample)`` is the link's handling of one delegation; it runs under a lock of this
    queue, on the simulator's thread or the helper thread, one sample at a time, in the order
    each thread took them from the FIFO.
    """

    def __init__(
        self, session: zenoh.Session, key: str, take: Callable[[zenoh.Sample], None], name: str
    ) -> None:
        self._session = session
        self._sub = session.declare_subscriber(key, zenoh.handlers.FifoChannel(CAPACITY))
        self._take = take
        self._taking = threading.Lock()  # one sample handled at a time, whoever took it
        self._waiting = False  # the simulator's thread is blocked in wait(): the helper reads
        self._go = threading.Lock()  # released by the simulator's thread to wake the helper
        self._go.acquire()
        self._closed = False
        # Not a daemon: at exit the interpreter would stop it inside Zenoh's Rust code, which
        # aborts the process. It ends with the link or with the session (as Zenoh's own
        # callback threads do).
        self._helper = threading.Thread(target=self._serve, name=f"{name}-replies")
        self._helper.start()

    def wait(self, ex: Exchange, timeout_s: float) -> None:
        """Return once ``ex`` is settled (or settled as timed out after ``timeout_s``): the
        replies waiting now are read first, on this thread; the helper reads the rest."""
        self.drain()
        if ex.settled():
            ex.wait(0.0)
            return
        self._waiting = True
        if self._go.locked():  # only this thread releases it: no race with another release
            self._go.release()
        try:
            ex.wait(timeout_s)
        finally:
            self._waiting = False

    def drain(self) -> None:
        """Handle every delegation waiting in the FIFO now, in arrival order."""
        try_recv, take, taking = self._sub.try_recv, self._take, self._taking
        while (sample := try_recv()) is not None:
            with taking:
                take(sample)

    def undeclare(self) -> None:
        """Undeclare the subscriber (the helper's ``recv`` then ends) and let the helper go
        (named like a Zenoh entity's, so a link undeclares it with its other entities)."""
        self._closed = True
        if self._go.locked():
            self._go.release()
        with contextlib.suppress(Exception):  # already gone with a closed session
            self._sub.undeclare()
        if threading.current_thread() is not self._helper:
            self._helper.join(timeout=1.0)

    def _serve(self) -> None:
        """The helper thread: blocks in the FIFO while the simulator's thread waits; reads
        it every ``PERIOD_S`` otherwise."""
        recv, take, taking = self._sub.recv, self._take, self._taking
        try:
            while not self._closed:
                if not self._go.acquire(timeout=PERIOD_S):
                    if self._session.is_closed():  # closed under the link: nothing will come
                        return
                    self.drain()
                    continue
                while self._waiting and not self._closed:
                    sample = recv()
                    with taking:
                        take(sample)
        except zenoh.ZError:
            pass  # the subscriber was undeclared: the link is closing
        except Exception:
            if not self._closed:
                log.exception("unexpected error reading delegations")


__all__ = ["CAPACITY", "PERIOD_S", "ReplyQueue"]
