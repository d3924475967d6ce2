"""The manager's end of the protocol: :class:`ManagerLink` hears events, hands them to the
manager and sends its answers (README.md, "The exchange").

Two ways to use it, like zenoh-python's subscribers:

* **push** (``handler`` given): the handler runs in Zenoh's callback thread, on each valid
  event, and its return value is the answer. The fastest path: nothing changes thread.
* **pull** (no handler): valid events wait in the link; the manager's own thread takes them
  with :meth:`ManagerLink.recv` (the next one) or :meth:`ManagerLink.recv_all` (every one
  waiting: one forward pass for several simulators) and answers each with
  :meth:`ManagerLink.reply`. Simulator losses are delivered in order with the events, inside
  ``recv``, so a manager's state is only ever touched by the thread that pulls.
"""

from __future__ import annotations

import threading
from collections.abc import Callable

import zenoh

from protocol.auth import Signer
from protocol.codec import decode_hello, decode_intervention
from protocol.errors import ProtocolError
from protocol.hellos import HelloBook, Rejected
from protocol.inbox import MAX_WAITING, Inbox, Received
from protocol.keys import KeySpace, check_id
from protocol.link import BaseLink, RateLimit, log
from protocol.messages import (
    Delegation,
    ErrorMessage,
    Hello,
    Intervention,
    field_error,
    pack,
)
from protocol.sim_record import SimRecord
from protocol.stats import ManagerStats

#: ``handler(hello, event) -> driver | None`` of a push-mode manager.
Handler = Callable[[Hello, Intervention], "str | None"]


class ManagerLink(BaseLink):
    """The manager's end: hears events, hands them to the manager, sends its answers.

    The manager's answer is a driver name (sent as a delegation for a non-terminal event) or
    None (abstain). It also sees terminal events (its answer is ignored), so a learning manager
    can close its episode. ``handler``, ``on_sim_lost`` and ``on_error`` are never called
    concurrently (one lock), so the manager's own state needs no locking against them; a
    handler must be quick, since one slow call delays every simulator served. ``sims`` is
    ``"*"`` (every simulator under the prefix) or one sim id.
    """

    def __init__(
        self,
        session: zenoh.Session,
        keys: KeySpace,
        manager_id: str,
        handler: Handler | None = None,
        sims: str = "*",
        *,
        on_sim_lost: Callable[[str], None] | None = None,
        on_error: Callable[[ErrorMessage], None] | None = None,
        express: bool = True,
        hello_timeout_s: float = 1.0,
        max_errors_per_s: float = 20.0,
        signer: Signer | None = None,
    ) -> None:
        """``signer``: the fabric's shared secret (``protocol.auth``): every reply is signed,
        and an event, hello or hello reply without a valid tag is rejected."""
        super().__init__(session, check_id(manager_id, "manager_id"), max_errors_per_s, signer)
        self._error_key = keys.manager_error(manager_id)
        if sims != "*":
            check_id(sims, "sims")
        self.keys = keys
        self.manager_id = manager_id
        self.sims = sims
        self._handler = handler
        self._inbox = Inbox()  # pull mode: events and losses, in arrival order
        self._on_sim_lost = on_sim_lost
        self._on_error = on_error
        self._express = express
        self._stats = ManagerStats()
        self._dispatch = threading.RLock()
        self._hellos = HelloBook(session, keys, hello_timeout_s, self._hello_ready, signer)
        self._parked = self._hellos.parked  # simulators whose events wait for a hello query
        self._believed = self._hellos.known  # the hellos believed, by sim id
        self._log_limit = RateLimit(1.0)  # "no hello" lines per second
        self._known: dict[str, SimRecord] = {}
        self._sims: set[str] = set()
        self._sims_changed = threading.Condition(self._mutex)
        one = None if sims == "*" else sims
        block = zenoh.CongestionControl.BLOCK
        try:
            self._error_pub = self._declare(
                session.declare_publisher(keys.manager_error(manager_id), congestion_control=block)
            )
            self._declare(
                session.declare_subscriber(
                    keys.hello(one) if one else keys.all_hellos, self._guard(self._on_hello)
                )
            )
            self._declare(
                session.declare_subscriber(
                    keys.event(one) if one else keys.all_events, self._on_event
                )
            )
            self._declare(
                session.declare_subscriber(
                    keys.sim_error(one) if one else keys.all_sim_errors,
                    self._guard(self._on_error_sample),
                )
            )
            self._declare(
                session.liveliness().declare_subscriber(
                    keys.alive_sim(one) if one else keys.alive_sims,
                    self._guard(self._on_sim_alive),
                    history=True,
                )
            )
            # Last: a simulator that sees this token knows the event subscriber exists.
            self._declare(session.liveliness().declare_token(keys.alive_manager(manager_id)))
        except BaseException:
            self._undeclare_all()
            raise

    # --- the manager's calls ---------------------------------------------------------------------
    def sims_alive(self) -> set[str]:
        """Ids of the simulators whose liveliness token is present now."""
        with self._mutex:
            return set(self._sims)

    def wait_for_sim(self, timeout_s: float, sim_id: str | None = None) -> bool:
        """Wait until a simulator (``sim_id``, or any) is alive."""
        with self._sims_changed:
            return self._sims_changed.wait_for(
                lambda: (sim_id in self._sims) if sim_id else bool(self._sims), timeout=timeout_s
            )

    def hellos(self) -> dict[str, Hello]:
        """The hellos known now, by sim id."""
        return dict(self._hellos.known)

    def recv(self, timeout_s: float | None = None) -> Received | None:
        """Pull mode: the next valid event, or None when none came within ``timeout_s``."""
        got = self._pull(timeout_s, 1)
        return got[0] if got else None

    def recv_all(self, timeout_s: float | None = None) -> list[Received]:
        """Pull mode: every event waiting now, waiting up to ``timeout_s`` for the first."""
        return self._pull(timeout_s, MAX_WAITING)

    def waiting(self) -> int:
        """Pull mode: how many items (events, losses) wait to be taken now."""
        return len(self._inbox)

    def reply(self, event: Intervention, driver: str | None) -> None:
        """Pull mode: answer an event taken by ``recv`` (None abstains; a terminal event's
        answer is only counted). A driver not in the hello is logged and counted, not sent."""
        with self._dispatch:  # the simulator's record as it is now, not as it was
            sim = self._known.get(event.sim_id)
            if sim is None or self._closed:
                return  # the simulator left since: nobody waits for this answer
            self._answer(sim, event, driver)

    def close(self) -> None:
        """Undeclare everything (and close the session if the link owns it). Idempotent."""
        with self._mutex:
            if self._closed:
                return
            self._closed = True
        self._inbox.close()
        # No lock held while undeclaring: Zenoh may wait for a callback in flight, and that
        # callback may be waiting for the dispatch lock. Callbacks see _closed and return.
        sims = list(self._known.values())
        self._known.clear()
        for sim in sims:
            sim.close()
        self._undeclare_all()

    def _pull(self, timeout_s: float | None, most: int) -> list[Received]:
        if self._handler is not None:
            raise RuntimeError("recv() is for a link without a handler (pull mode)")
        out = self._inbox.take(timeout_s, most, self._sim_lost)
        with self._dispatch:
            st = self._stats
            st.events += len(out)
            st.terminal_events += sum(r.event.terminal for r in out)
            st.pulls += bool(out)
            st.max_pull = max(st.max_pull, len(out))
            st.overflow = self._inbox.dropped
        return out

    # --- callbacks (Zenoh threads) ----------------------------------------------------------------
    def _refresh_stats(self) -> None:
        self._stats.hello_queries = self._hellos.queries  # counted by the book, as sent
        self._stats.hello_conflicts = self._hellos.conflicts

    def _error_is_for_me(self, err: ErrorMessage) -> bool:
        # A simulator that could not read who sent a bad delegation reports target None.
        return err.target is None or err.target == self._own_id

    def _on_error_sample(self, sample: zenoh.Sample) -> None:
        with self._dispatch:
            super()._on_error_sample(sample)

    def _on_hello(self, sample: zenoh.Sample) -> None:
        key, data = str(sample.key_expr), sample.payload.to_bytes()
        try:
            if self._signer is not None and (bad := self._forged(key, data, sample)):
                raise bad
            hello = decode_hello(data)
        except ProtocolError as exc:
            self._reject(exc, self.keys.sim_id_of(key))
            return
        self._hellos.heard(str(sample.key_expr), hello)

    def _on_event(self, sample: zenoh.Sample) -> None:
        # The manager's hot callback. It catches everything itself. Counters written only on
        # this thread are bumped without the mutex (one writer); `stats` reads them under it.
        try:
            key = str(sample.key_expr)
            data = sample.payload.to_bytes()
            try:
                if self._signer is not None and (bad := self._forged(key, data, sample)):
                    raise bad
                event = decode_intervention(data)
            except ProtocolError as exc:
                self._reject(exc, self.keys.sim_id_of(key))
                return
            self._deliver(event, key, True)
        except Exception:
            if not self._closed:
                log.exception("%s: unexpected error handling an event", self._own_id)

    def _deliver(self, event: Intervention, key: str, may_ask: bool) -> None:
        """A valid event to the manager, once its simulator's hello is known and the event fits
        it. One flat frame for the common case (every frame costs on a callback's cold cache).
        ``may_ask``: false for the events a hello query held back (they are handed on now)."""
        sim_id = event.sim_id
        if may_ask and sim_id in self._parked and self._hellos.ask(event):
            return  # behind the events that wait for its simulator's hello: order is kept
        sim = self._known.get(sim_id)
        if sim is None or key != sim.event_key or sim.hello is not self._believed.get(sim_id):
            sim = self._admit(event, key)
            if sim is None:
                return
        try:
            sim.fit.check(event)
        except ProtocolError as exc:
            if not (may_ask and self._hellos.ask(event)):  # asked: handed on when answered
                self._reject(exc, sim_id)
            return
        # New or a copy (SimRecord's docstring): inline, the hot path has no frame to spare.
        episode, open_ = event.episode, sim.open
        last = open_.get(episode)
        if last is not None:
            if event.seq <= last:  # a replayed or reordered copy: the manager saw this point
                self._stats.replayed += 1
                return
        elif episode <= sim.newest:  # an episode seen before, now closed: a copy
            self._stats.replayed += 1
            return
        else:  # a new episode (or one joined in the middle)
            sim.newest = episode
            while len(open_) >= sim.at_once:  # its oldest open one's terminal event was lost
                del open_[min(open_)]
        if event.terminal:
            open_.pop(episode, None)
        else:
            open_[episode] = event.seq
        if self._handler is None:
            self._inbox.put(Received(sim.hello, event))
            return
        with self._dispatch:
            if self._closed:
                return
            self._stats.events += 1
            try:
                driver = self._handler(sim.hello, event)
            except Exception:
                log.exception("%s: handler failed on %s", self._own_id, event)
                self._stats.handler_errors += 1
                return
            self._answer(sim, event, driver)

    def _admit(self, event: Intervention, key: str) -> SimRecord | None:
        """The slow path of an event: a simulator seen for the first time (or with a new
        hello), or a key that does not match. Returns the simulator's record, or None when the
        event waits for the simulator's hello or is dropped (rejected, or no hello)."""
        sim_id = event.sim_id
        if key != self.keys.event(sim_id):
            problem = f"{sim_id!r} published on key {key!r}"
            self._reject(
                field_error("intervention.sim_id", problem, event), self.keys.sim_id_of(key)
            )
            return None
        hello = self._hellos.known.get(sim_id)
        if hello is None:
            if not self._hellos.ask(event):  # asked: delivered when answered
                self._no_hello(sim_id, 1)
            return None
        with self._dispatch:
            sim = self._known.get(sim_id)
            if sim is None or sim.hello is not hello:
                reply_key = self.keys.delegation(sim_id)
                sim = self._known[sim_id] = SimRecord.succeeding(sim, hello, key, reply_key)
        return sim

    def _hello_ready(
        self, sim_id: str, hello: Hello | None, parked: list[Intervention], bad: Rejected
    ) -> None:
        """A hello query ended (Zenoh's thread): the parked events go on, or are dropped."""
        try:
            for key_sim, exc in bad:
                self._reject(exc, key_sim)
            if hello is None:
                self._no_hello(sim_id, len(parked))
                return
            key = self.keys.event(sim_id)
            for event in parked:
                if not self._closed:
                    self._deliver(event, key, False)
        except Exception:
            if not self._closed:
                log.exception("%s: unexpected error after a hello query", self._own_id)

    def _no_hello(self, sim_id: str, n: int) -> None:
        with self._mutex:
            self._stats.no_hello += n
            say = self._log_limit.take()
        if say:  # rate limited: a flood of made-up ids must not flood the log
            log.warning(
                "%s: no hello from simulator %s; its events are dropped", self._own_id, sim_id
            )

    def _answer(self, sim: SimRecord, event: Intervention, driver: str | None) -> None:
        """Send the manager's answer to a valid event (caller holds the dispatch lock)."""
        st = self._stats
        if event.terminal:
            if self._handler is not None:
                st.terminal_events += 1
            return
        if driver is None:
            st.abstained += 1
            return
        if driver not in sim.fit.drivers:
            log.error(
                "%s: the manager chose %r, not one of %s: no reply sent",
                self._own_id,
                driver,
                list(sim.hello.drivers),
            )
            st.handler_errors += 1
            return
        reply = pack(Delegation.echo(event, driver, self._own_id))
        sim.send(self._session, reply, self._tag(sim.reply_key, reply), self._express)
        st.replies += 1

    def _on_sim_alive(self, sample: zenoh.Sample) -> None:
        sim_id = self.keys.sim_id_of(str(sample.key_expr))
        if sim_id is None:
            return
        known = self._known.get(sim_id)
        # Gone with an episode open (killed, crashed, hung, stopped mid-episode) is a loss;
        # gone after the end of its last episode is a simulator that finished its run.
        counter = "sims_lost" if known is not None and known.in_episode else "sims_left"
        if not self._peer_seen(self._sims, self._sims_changed, sim_id, sample, counter):
            return
        with self._dispatch:
            # A restarted simulator may come back with another hello: forget this one.
            self._hellos.forget(sim_id)
            sim = self._known.pop(sim_id, None)
            if sim is not None:
                sim.close()
            if self._handler is None:
                self._inbox.put(sim_id)  # told in order with the events, by recv
            else:
                self._sim_lost(sim_id)

    def _sim_lost(self, sim_id: str) -> None:
        with self._dispatch:
            if self._on_sim_lost is not None and not self._closed:
                self._on_sim_lost(sim_id)


__all__ = [
    "Handler",
    "ManagerLink",
    "ManagerStats",
]
