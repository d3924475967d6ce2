"""Where a manager learns what each simulator is: the hello it hears when the simulator starts,
or the one it asks the simulator's queryable for when it joins late (README.md, "hello").

Nothing here may stall the manager's event thread, and no peer may make a manager believe a
hello its simulator's events do not fit:

* A query runs in the background (Zenoh calls back on its own thread); the events of that
  simulator wait, parked, until it ends, and are then handed on in order.
* A hello put on a simulator's key while a different one is known for it is not believed at
  once (anyone can put on any key); the simulator's own events decide: when one does not fit
  the hello believed, the simulator's queryable is asked again, and the reply that fits wins.
* Everything kept per simulator id is bounded, so a flood of made-up ids costs a bounded amount
  of memory and at most :data:`MAX_QUERIES` queries at a time.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from typing import Final

import zenoh

from protocol.auth import Signer, attachment_of
from protocol.codec import decode_hello
from protocol.errors import AUTH, ProtocolError
from protocol.fit import HelloFit
from protocol.keys import KeySpace
from protocol.link import log
from protocol.messages import MAX_CONCURRENT, Hello, Intervention

#: After a query that got no hello, or that confirmed a hello, the same simulator is not asked
#: again for this long: its events are dropped (or judged by the hello believed) meanwhile.
RETRY_AFTER_S: Final = 1.0
#: Queries in flight at most; beyond, the events of yet another unknown simulator are dropped.
MAX_QUERIES: Final = 16
#: Events parked per simulator while its query runs (a real simulator has one outstanding per
#: episode it runs at once: at most MAX_CONCURRENT).
MAX_PARKED: Final = 2 * MAX_CONCURRENT
#: Simulator ids remembered at most for their retry time.
MAX_TRACKED: Final = 1024

Rejected = list[tuple[str | None, ProtocolError]]
#: Every queryable that matches answers: a mute one declared "complete" by another peer must
#: not hide the simulator's own (Zenoh's default target asks the best matching one only).
_ALL: Final = zenoh.QueryTarget.ALL


def query_hellos(
    session: zenoh.Session,
    keys: KeySpace,
    sim_id: str | None,
    timeout_s: float,
    signer: Signer | None = None,
) -> tuple[dict[str, Hello], Rejected]:
    """Ask the hello queryable of ``sim_id`` (None: of every simulator under the prefix), and
    wait for the replies. Returns the valid hellos by sim id (a hello must come from its own
    sim's key) and the rejected replies with the sim id of their key. Blocks up to
    ``timeout_s``: for a program's start (the remote Gymnasium env), never inside a callback."""
    found: dict[str, Hello] = {}
    bad: Rejected = []
    key = keys.hello(sim_id) if sim_id else keys.all_hellos
    for reply in session.get(key, target=_ALL, timeout=timeout_s):
        hello = _read(keys, reply, bad, signer)
        if hello is not None:
            found[hello.sim_id] = hello
    return found, bad


def _read(keys: KeySpace, reply: zenoh.Reply, bad: Rejected, signer: Signer | None) -> Hello | None:
    if reply.ok is None:
        return None
    key = str(reply.ok.key_expr)
    key_sim = keys.sim_id_of(key)
    data = reply.ok.payload.to_bytes()
    try:
        if signer is not None and not signer.verify(key, data, attachment_of(reply.ok)):
            raise ProtocolError(AUTH, f"a hello on {key!r} without a valid authentication tag")
        hello = decode_hello(data)
    except ProtocolError as exc:
        bad.append((key_sim, exc))
        return None
    return hello if hello.sim_id == key_sim else None


#: ``on_ready(sim_id, hello or None, parked events, rejected replies)``, called when a query ends.
OnReady = Callable[[str, "Hello | None", list[Intervention], Rejected], None]


class HelloBook:
    """The hellos a manager believes, by sim id, and the queries that find them (thread-safe)."""

    def __init__(
        self,
        session: zenoh.Session,
        keys: KeySpace,
        timeout_s: float,
        on_ready: OnReady,
        signer: Signer | None = None,
    ) -> None:
        self._session, self._keys, self._timeout_s = session, keys, timeout_s
        self._signer = signer
        self._on_ready = on_ready
        self._lock = threading.Lock()
        self.known: dict[str, Hello] = {}
        self.queries = 0  # queries sent
        self.conflicts = 0  # hellos heard that disagreed with the one believed
        self._confirmed_at: dict[str, float] = {}  # when a query last gave the believed hello
        self._retry_at: dict[str, float] = {}
        #: The events waiting, per simulator whose query runs (read it, never write it: a
        #: link's hot path checks ``sim_id in book.parked`` to keep the events in order).
        self.parked: dict[str, list[Intervention]] = {}
        self._forgotten: set[str] = set()  # simulators that left while their query ran

    def heard(self, key: str, hello: Hello) -> None:
        """A hello put on ``key``: believed if it names its key's simulator and none other is
        believed for it (a differing one waits for the simulator's events to decide). At most
        MAX_TRACKED simulators are remembered: beyond, a put for a new id is not kept."""
        if self._keys.sim_id_of(key) != hello.sim_id:
            return
        with self._lock:
            old = self.known.get(hello.sim_id)
            if old is None and len(self.known) >= MAX_TRACKED:
                return
            if old is None or old == hello:
                self.known[hello.sim_id] = hello
            else:
                self.conflicts += 1

    def ask(self, event: Intervention) -> bool:
        """Park ``event`` until its simulator's queryable has answered; False when it cannot be
        (asked in vain or confirmed lately, too many queries, too many parked): drop it."""
        sim_id = event.sim_id
        now = time.monotonic()
        with self._lock:
            parked = self.parked.get(sim_id)
            if parked is not None:
                if len(parked) >= MAX_PARKED:
                    return False
                parked.append(event)
                return True
            if (
                self._retry_at.get(sim_id, 0.0) > now
                or self._confirmed_at.get(sim_id, -RETRY_AFTER_S) > now - RETRY_AFTER_S
                or len(self.parked) >= MAX_QUERIES
            ):
                return False
            self.parked[sim_id] = [event]
            self._forgotten.discard(sim_id)
            self.queries += 1
        replies: list[zenoh.Reply] = []
        try:
            self._session.get(
                self._keys.hello(sim_id),
                zenoh.handlers.Callback(replies.append, lambda: self._answered(sim_id, replies)),
                target=_ALL,
                timeout=self._timeout_s,
            )
        except Exception:  # e.g. the session is closing: the query never runs
            with self._lock:
                self.parked.pop(sim_id, None)
            return False
        return True

    def forget(self, sim_id: str) -> None:
        """The simulator left: its next hello starts afresh (a query in flight is void)."""
        with self._lock:
            self.known.pop(sim_id, None)
            self._confirmed_at.pop(sim_id, None)
            self._retry_at.pop(sim_id, None)
            if sim_id in self.parked:
                self._forgotten.add(sim_id)

    def _answered(self, sim_id: str, replies: list[zenoh.Reply]) -> None:
        """The query ended (Zenoh's thread): believe the reply the parked events fit best, then
        hand on the parked events, and any that arrive meanwhile, in order."""
        try:
            self._hand_on(sim_id, replies)
        except Exception:  # never out of Zenoh's thread, never a query slot held for good
            with self._lock:
                self.parked.pop(sim_id, None)
            log.exception("hello query for %s: unexpected error", sim_id)

    def _hand_on(self, sim_id: str, replies: list[zenoh.Reply]) -> None:
        bad: Rejected = []
        candidates = [
            h for r in replies if (h := _read(self._keys, r, bad, self._signer)) is not None
        ]
        now = time.monotonic()
        with self._lock:
            parked = self.parked.get(sim_id, [])
            batch, parked[:] = parked[:], []
            if sim_id in self._forgotten:  # it left during the query
                self._forgotten.discard(sim_id)
                self.parked.pop(sim_id, None)
                return
            fits = [h for h in candidates if _fits_all(HelloFit(h), batch)]
            hello = (fits or candidates or [None])[0]
            if hello is None:
                self._retry_at[sim_id] = now + RETRY_AFTER_S
                hello = self.known.get(sim_id)  # one may have been heard meanwhile
            else:
                self.known[sim_id] = hello
                self._confirmed_at[sim_id] = now
            for table in (self._retry_at, self._confirmed_at):
                _bound(table, now)
        while batch:
            self._on_ready(sim_id, hello, batch, bad)
            bad = []
            with self._lock:  # events parked while these were handed on go next
                parked = self.parked.get(sim_id, [])
                batch, parked[:] = parked[:], []
                if not batch:
                    self.parked.pop(sim_id, None)


def _fits_all(fit: HelloFit, events: list[Intervention]) -> bool:
    """Whether every event fits the hello (one HelloFit per candidate, not per event)."""
    try:
        for event in events:
            fit.check(event)
    except ProtocolError:
        return False
    return True


def _bound(table: dict[str, float], now: float) -> None:
    """Keep at most MAX_TRACKED entries: the stale ones go first, then the oldest."""
    if len(table) <= MAX_TRACKED:
        return
    for sim_id in [s for s, t in table.items() if abs(t - now) > RETRY_AFTER_S]:
        del table[sim_id]
    while len(table) > MAX_TRACKED:
        del table[next(iter(table))]


__all__ = ["MAX_PARKED", "MAX_QUERIES", "RETRY_AFTER_S", "HelloBook", "query_hellos"]
