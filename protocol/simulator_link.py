"""The simulator's end of the protocol: :class:`SimulatorLink` publishes events, waits for
delegations and serves the hello (README.md, "The exchange", "Delegation rules").

``request`` is called from the simulator's own thread and waits on a lock with a timeout (never
an untimed wait: a signal handler that only sets a flag could not end it). What the episode
runner needs of it is :class:`DelegationChannel`, so a runner can be driven by any channel.
"""

from __future__ import annotations

import math
import threading
import time
import uuid
from collections.abc import Callable
from typing import Final

import msgspec
import zenoh

from protocol.auth import Signer
from protocol.channels import ConcurrentChannel, DelegationChannel, NoManagerError
from protocol.codec import decode_delegation, peek
from protocol.errors import ProtocolError
from protocol.exchange import Exchange
from protocol.fit import HelloFit, check_delegation_against_hello
from protocol.instances import OneInstance, SimIdInUseError
from protocol.keys import KeySpace, check_id
from protocol.link import BaseLink, LinkClosedError, log
from protocol.messages import (
    Delegation,
    ErrorMessage,
    Hello,
    Intervention,
)
from protocol.stats import SimulatorStats, stats_to_wire

#: How many recently finished (episode, seq) exchanges a simulator remembers, to tell a
#: duplicate or late reply from a stale one.
RECENT_EXCHANGES: Final = 256

_encode_map: Final = msgspec.msgpack.Encoder().encode


class SimulatorLink(OneInstance, BaseLink):
    """The simulator's end: publishes events, waits for delegations, serves its hello.

    ``request``, ``post``, ``wait`` and ``publish`` are called by one thread at a time (the
    simulator's); everything else is thread-safe. Up to ``hello.episodes_at_once`` exchanges
    may be in flight (``post`` several, then ``wait`` for each: README.md, "Concurrent
    episodes"); ``request`` is ``post`` then ``wait``. Rules (README.md, "Delegation rules"):
    the first valid delegation for a pending (episode, seq) wins; later ones for it are
    duplicates; replies for other exchanges are late (their request timed out) or stale; a
    driver not in ``hello.drivers`` is rejected and reported. With ``accept_from`` only that
    manager's delegations count (others: ``foreign``). Besides the hello it serves its
    counters (``stats``) to a query on ``keys.stats(sim_id)``.
    """

    def __init__(
        self,
        session: zenoh.Session,
        keys: KeySpace,
        hello: Hello,
        *,
        accept_from: str | None = None,
        on_error: Callable[[ErrorMessage], None] | None = None,
        express: bool = True,
        max_errors_per_s: float = 20.0,
        linger_s: float = 0.2,
        signer: Signer | None = None,
    ) -> None:
        """``linger_s``: how long ``close`` lets the last published event travel before the
        liveliness token goes. Zenoh delivers data and liveliness on different paths, so a
        manager could otherwise see the simulator vanish before its terminal event arrives,
        and drop that episode. ``signer``: the fabric's shared secret (``protocol.auth``):
        everything sent is signed, and a delegation without a valid tag is rejected."""
        if hello.run is None:  # this process's run: every event carries it, replies echo it
            hello = hello.replace(run=uuid.uuid4().hex[:12])
        super().__init__(session, hello.sim_id, max_errors_per_s, signer)
        self._linger_s = linger_s
        self._last_publish = -math.inf
        self.keys = keys
        self.hello = hello
        self.accept_from = None if accept_from is None else check_id(accept_from, "accept_from")
        self._on_error = on_error
        self._stats = SimulatorStats()
        fit = HelloFit(hello)
        # The simulator's own events must fit its hello (a bug here is the simulator's).
        self._check = fit.check
        self._drivers = fit.drivers
        self._run = hello.run
        self._hello_bytes = hello.encode()
        self._hello_key = keys.hello(hello.sim_id)
        self._hello_tag = self._tag(self._hello_key, self._hello_bytes)
        self._event_key = keys.event(hello.sim_id)
        self._delegation_key = keys.delegation(hello.sim_id)
        self._error_key = keys.sim_error(hello.sim_id)
        self._stats_key = keys.stats(hello.sim_id)
        # The exchanges in flight, by (episode, seq): at most hello.episodes_at_once. Written
        # only by the simulator's thread; the callbacks read them and settle them. _recent: how
        # finished exchanges ended, written before an exchange is removed, so a callback that
        # misses the exchange finds its record.
        self._at_once = hello.episodes_at_once
        self._exchanges: dict[tuple[int, int], Exchange] = {}
        self._recent: dict[tuple[int, int], str] = {}
        self._managers: set[str] = set()
        self._managers_changed = threading.Condition(self._mutex)
        sim = hello.sim_id
        block = zenoh.CongestionControl.BLOCK
        try:
            self._error_pub = self._declare(
                session.declare_publisher(keys.sim_error(sim), congestion_control=block)
            )
            self._event_pub = self._declare(
                session.declare_publisher(
                    keys.event(sim), congestion_control=block, express=express
                )
            )
            self._declare(session.declare_subscriber(keys.delegation(sim), self._on_delegation))
            self._declare(
                session.declare_queryable(self._hello_key, self._guard(self._on_hello_query))
            )
            self._declare(
                session.declare_queryable(self._stats_key, self._guard(self._on_stats_query))
            )
            self._declare(
                session.declare_subscriber(
                    keys.all_manager_errors, self._guard(self._on_error_sample)
                )
            )
            self._declare(
                session.liveliness().declare_subscriber(
                    keys.alive_managers, self._guard(self._on_manager_alive), history=True
                )
            )
            self._declare_instance(session, keys, sim)
            self._declare(session.liveliness().declare_token(keys.alive_sim(sim)))
            session.put(
                self._hello_key,
                self._hello_bytes,
                congestion_control=block,
                attachment=self._hello_tag,
            )
        except BaseException:
            self._undeclare_all()
            raise

    # --- the simulator's calls -----------------------------------------------------------------
    def request(self, event: Intervention, timeout_s: float | None = None) -> Delegation | None:
        """Publish a non-terminal event and wait for its delegation (``post`` then ``wait``).

        Returns the first valid delegation for (event.episode, event.seq), or None after
        ``timeout_s`` (default ``hello.reply_timeout_s``). Raises :class:`NoManagerError` at
        once when no (accepted) manager is alive, or as soon as the last one vanishes while
        waiting; the event has been published in both cases.
        """
        if timeout_s is not None and not 0.0 <= timeout_s <= threading.TIMEOUT_MAX:
            raise ValueError(f"timeout_s must be >= 0 and finite, got {timeout_s!r}")
        self.post(event)
        return self.wait(event.episode, event.seq, timeout_s)

    def post(self, event: Intervention) -> None:
        """Publish a non-terminal event and open its exchange, without waiting: its delegation
        is taken by :meth:`wait`. At most ``hello.episodes_at_once`` exchanges are open at a
        time (a further one raises ``RuntimeError``); the reply timeout counts from here."""
        if event.terminal:
            raise ValueError("a terminal event gets no reply: use publish()")
        payload = self._payload(event)
        if self._other_instance is not None:
            raise self._in_use()
        key = (event.episode, event.seq)
        open_ = self._exchanges
        if len(open_) >= self._at_once or key in open_:
            what = "this exchange is" if key in open_ else f"{len(open_)} exchange(s) are"
            raise RuntimeError(f"post() of {key} while {what} waiting (hello.concurrent)")
        ex = open_[key] = Exchange(key, time.monotonic() + self.hello.reply_timeout_s)
        # Checked after the exchange is visible, so a manager that vanishes (or a close) in
        # between is seen either here or by its callback, which settles the exchange.
        if self._closed:
            ex.settle(None, "closed")
        elif not self._manager_present():
            ex.settle(None, "no manager alive")  # nobody to answer: publish, do not wait
        try:
            self._event_pub.put(payload, attachment=self._tag(self._event_key, payload))
        except BaseException:  # not published: nothing may wait for it
            del open_[key]
            raise
        self._last_publish = time.monotonic()
        self._stats.events_published += 1

    def wait(self, episode: int, seq: int, timeout_s: float | None = None) -> Delegation | None:
        """The delegation of the posted exchange (episode, seq), waiting until its reply
        timeout (counted from its ``post``) or ``timeout_s`` from now; None when none came. It
        closes the exchange. Raises as ``request`` does, and ``KeyError`` for an exchange that
        is not open. ``timeout_s=0`` gives up on an exchange at once (it counts as timed out
        unless answered already)."""
        key = (episode, seq)
        ex = self._exchanges[key]
        if timeout_s is None:
            timeout_s = max(0.0, ex.deadline - time.monotonic())
        elif not 0.0 <= timeout_s <= threading.TIMEOUT_MAX:  # a negative one waits for ever
            raise ValueError(f"timeout_s must be >= 0 and finite, got {timeout_s!r}")
        ex.wait(timeout_s)
        result, aborted = ex.result, ex.aborted
        self._remember(key, "answered" if result is not None else "timeout")
        del self._exchanges[key]
        st = self._stats
        st.requests += 1
        if result is not None:
            st.accepted += 1
            return result
        if aborted is None:
            st.timeouts += 1
            return None
        if aborted == "closed":
            raise LinkClosedError("the simulator link was closed during a request")
        if aborted == "in use":
            raise self._in_use()
        st.no_manager += 1
        raise NoManagerError(f"{self.hello.sim_id}: {aborted} (episode {key[0]}, seq {key[1]})")

    def waiting(self) -> list[tuple[int, int]]:
        """The (episode, seq) of every exchange posted and not yet waited for, oldest first."""
        return list(self._exchanges)

    def publish(self, event: Intervention) -> None:
        """Publish an event without waiting: terminal events, or events nobody must answer."""
        payload = self._payload(event)
        if self._other_instance is not None and not event.terminal:
            raise self._in_use()
        self._stats.events_published += 1
        self._event_pub.put(payload, attachment=self._tag(self._event_key, payload))
        self._last_publish = time.monotonic()

    def _payload(self, event: Intervention) -> bytes:
        """The bytes of an event of this process: stamped with its run when built without one
        (validated already), checked against the hello (the simulator's own bug is caught
        before publishing), encoded; LinkClosedError once the link is closed."""
        if event.run is None:
            event = msgspec.structs.replace(event, run=self._run)
        self._check(event)
        payload = event.encode()
        if self._closed:
            raise LinkClosedError("the simulator link is closed")
        return payload

    def managers_alive(self) -> set[str]:
        """Ids of the managers whose liveliness token is present now."""
        with self._mutex:
            return set(self._managers)

    def wait_for_manager(self, timeout_s: float, manager_id: str | None = None) -> bool:
        """Wait until a manager (``manager_id``, or the accepted one, or any) is alive."""
        wanted = manager_id or self.accept_from
        with self._managers_changed:
            return self._managers_changed.wait_for(
                lambda: (wanted in self._managers) if wanted else bool(self._managers),
                timeout=timeout_s,
            )

    def close(self) -> None:
        """Undeclare everything (and close the session if the link owns it). Idempotent.
        Waits up to ``linger_s`` after the last published event first (see ``__init__``)."""
        wait = self._linger_s - (time.monotonic() - self._last_publish)
        if wait > 0 and not self._closed:
            time.sleep(wait)
        with self._mutex:
            if self._closed:
                return
            self._closed = True
        self._end_exchanges("closed")
        self._undeclare_all()

    def _remember(self, key: tuple[int, int], state: str) -> None:
        recent = self._recent
        recent[key] = state
        if (
            len(recent) > 2 * RECENT_EXCHANGES
        ):  # amortised pruning: keep the newest RECENT_EXCHANGES
            self._recent = dict(list(recent.items())[-RECENT_EXCHANGES:])

    # --- callbacks (Zenoh threads) ----------------------------------------------------------------
    def _manager_present(self) -> bool:
        if self.accept_from is not None:
            return self.accept_from in self._managers
        return bool(self._managers)

    def _on_delegation(self, sample: zenoh.Sample) -> None:
        # The simulator's hot callback: one flat function (every frame costs on a cold cache).
        # Its counters are written on this thread only (one thread per Zenoh subscriber).
        try:
            data = sample.payload.to_bytes()
            try:
                if self._signer is not None and (
                    bad := self._forged(self._delegation_key, data, sample)
                ):
                    raise bad
                d = decode_delegation(data)
            except ProtocolError as exc:
                self._reject(exc, peek(data, "manager_id"))
                return
            if d.sim_id != self._own_id or d.driver not in self._drivers:
                self._reject_delegation(d)
                return
            st = self._stats
            if d.run is not None and d.run != self._run:  # for another run of this sim id
                st.stale += 1
                return
            if self.accept_from is not None and d.manager_id != self.accept_from:
                st.foreign += 1
                return
            ex = self._exchanges.get((d.episode, d.seq))
            if ex is not None:
                if ex.settle(d):
                    return
                # Settled first by an abort or the waiter's timeout, or answered already.
                if ex.result is not None:
                    st.duplicates += 1
                else:
                    st.late += 1
                return
            state = self._recent.get((d.episode, d.seq))
            if state == "answered":
                st.duplicates += 1
            elif state == "timeout":
                st.late += 1
            else:
                st.stale += 1
        except Exception:
            if not self._closed:
                log.exception("%s: unexpected error handling a delegation", self._own_id)

    def _reject_delegation(self, d: Delegation) -> None:
        try:
            check_delegation_against_hello(d, self.hello)
        except ProtocolError as exc:
            self._reject(exc, d.manager_id)

    def _on_hello_query(self, query: zenoh.Query) -> None:
        query.reply(self._hello_key, self._hello_bytes, attachment=self._hello_tag)
        with self._mutex:
            self._stats.hello_queries += 1

    def _on_stats_query(self, query: zenoh.Query) -> None:
        # An optional addition to version 1 (README.md, "Counters"): never counted itself.
        payload = _encode_map(stats_to_wire(self._own_id, self.stats))
        query.reply(self._stats_key, payload, attachment=self._tag(self._stats_key, payload))

    def _end_exchanges(self, why: str) -> None:
        """Settle every exchange in flight: a close, a sim-id clash, the last manager gone."""
        for ex in list(self._exchanges.values()):
            ex.settle(None, why)

    def _on_manager_alive(self, sample: zenoh.Sample) -> None:
        mid = self.keys.manager_id_of(str(sample.key_expr))
        if mid is None:
            return
        self._peer_seen(self._managers, self._managers_changed, mid, sample, "managers_lost")
        if self._exchanges and not self._manager_present():
            self._end_exchanges(f"manager {mid} vanished and no other is alive")


__all__ = [
    "ConcurrentChannel",
    "DelegationChannel",
    "LinkClosedError",
    "NoManagerError",
    "SimIdInUseError",
    "SimulatorLink",
    "SimulatorStats",
]
