"""The two ends of the protocol on a Zenoh session: :class:`SimulatorLink` and :class:`ManagerLink`.

Threading model, and why:

* Zenoh runs each callback entity (subscriber, queryable) on one thread of its own. The links
  do their decoding and matching *in* those callbacks, because a hand-off to another Python
  thread costs tens of microseconds on a round trip of about two hundred.
* ``SimulatorLink.request`` is called from the simulator's own thread and waits on a lock with
  a timeout (never an untimed wait: a signal handler that only sets a flag could not end it).
* Nothing a peer sends can raise out of a callback: every callback body catches everything,
  counts it and, for a rejected message, publishes an ``error`` message (rate limited so a
  flood of garbage cannot turn into a flood of replies).
* The links never close the session they were given; the ``open`` class methods create a link
  that owns its session and closes it too.
"""

from __future__ import annotations

import contextlib
import logging
import math
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any, Final, Self

import zenoh

from protocol.errors import FIELD, ProtocolError
from protocol.keys import KeySpace, check_id
from protocol.messages import (
    _UNPACK_KW,
    Delegation,
    ErrorMessage,
    Hello,
    Intervention,
    _packb,
    _unpackb,
    check_event_against_hello,
    decode_delegation,
    decode_error,
    decode_hello,
    decode_intervention,
)
from protocol.transport import TransportConfig, open_session
from protocol.version import PROTOCOL_VERSION

log = logging.getLogger("protocol")

#: ``handler(hello, event) -> driver | None`` of a manager.
Handler = Callable[[Hello, Intervention], "str | None"]

#: ``batch_handler([(hello, event), ...]) -> [driver | None, ...]`` of a manager that decides
#: for every event waiting at once (one forward pass for several simulators).
BatchHandler = Callable[[list[tuple[Hello, Intervention]]], "list[str | None]"]

#: How many recently finished (episode, seq) exchanges a simulator remembers, to tell a
#: duplicate or late reply from a stale one.
_RECENT: Final = 256


class NoManagerError(RuntimeError):
    """``request`` ended early: no manager is alive (or the accepted one vanished).

    Raised instead of returning None so that the simulator cannot mistake "nobody is there"
    for "the manager was slow"; the recommended reaction is to end the episode with outcome
    ``aborted`` and :meth:`SimulatorLink.wait_for_manager` before the next one.
    """


class LinkClosedError(RuntimeError):
    """The link was closed (possibly while a request was waiting)."""


@dataclass
class SimulatorStats:
    """Counters of a :class:`SimulatorLink`; ``stats`` returns a copy (consistent when taken
    between requests: the hot path bumps its counters without a lock)."""

    events_published: int = 0  # every event sent, requests and terminal ones
    requests: int = 0  # events that waited for a delegation
    accepted: int = 0  # requests answered by a valid delegation
    timeouts: int = 0  # requests that got no valid delegation in time
    no_manager: int = 0  # requests ended early by NoManagerError
    duplicates: int = 0  # further delegations for an already answered (episode, seq)
    late: int = 0  # delegations for an (episode, seq) whose request had timed out
    stale: int = 0  # delegations for any other (episode, seq)
    foreign: int = 0  # delegations from a manager other than accept_from
    rejected: int = 0  # received messages rejected (malformed, version, type, field)
    rejected_by_code: dict[str, int] = field(default_factory=dict)
    errors_sent: int = 0  # error messages published about rejected input
    errors_suppressed: int = 0  # error messages not published (rate limit)
    errors_received: int = 0  # error messages from managers about this simulator
    hello_queries: int = 0  # hello queries answered
    managers_lost: int = 0  # manager liveliness tokens that disappeared


@dataclass
class ManagerStats:
    """Counters of a :class:`ManagerLink`; ``stats`` returns a consistent copy."""

    events: int = 0  # valid events handed to the handler (terminal included)
    terminal_events: int = 0
    replies: int = 0  # delegations published
    abstained: int = 0  # non-terminal events for which the handler returned None
    handler_errors: int = 0  # handler raised, or returned a driver not in the hello
    rejected: int = 0  # received messages rejected (malformed, version, type, field)
    rejected_by_code: dict[str, int] = field(default_factory=dict)
    no_hello: int = 0  # events dropped because the sim's hello could not be obtained
    hello_queries: int = 0  # hello fetches by query
    errors_sent: int = 0
    errors_suppressed: int = 0
    errors_received: int = 0  # error messages from simulators about this manager
    sims_lost: int = 0  # simulator liveliness tokens that disappeared
    batches: int = 0  # calls of the batch handler (batched mode only)
    max_batch: int = 0  # most events handed over in one call


class _RateLimit:
    """A token bucket: at most ``rate`` error replies per second, bursts of ``rate``."""

    def __init__(self, rate: float) -> None:
        self.rate = rate
        self.tokens = rate
        self.stamp = time.monotonic()

    def take(self) -> bool:
        now = time.monotonic()
        self.tokens = min(self.rate, self.tokens + (now - self.stamp) * self.rate)
        self.stamp = now
        if self.tokens >= 1.0:
            self.tokens -= 1.0
            return True
        return False


def _peek_manager_id(data: bytes) -> str | None:
    """Who sent a rejected delegation, if its bytes say so (best effort, never raises)."""
    try:
        m = _unpackb(data, **_UNPACK_KW) if len(data) <= 256 * 1024 else None
        mid = m.get("manager_id") if type(m) is dict else None
        return mid if type(mid) is str and len(mid) <= 128 else None
    except Exception:
        return None


class _Link:
    """What both ends share: declared entities, error reporting, stats and shutdown."""

    _stats: Any

    def __init__(self, session: zenoh.Session, own_id: str, max_errors_per_s: float) -> None:
        self._session = session
        self._own_id = own_id
        self._own_session = False
        self._mutex = threading.Lock()
        self._entities: list[Any] = []
        self._closed = False
        self._limit = _RateLimit(max_errors_per_s)
        self._error_pub: zenoh.Publisher | None = None
        self._received_errors: deque[ErrorMessage] = deque(maxlen=64)
        self._on_error: Callable[[ErrorMessage], None] | None = None

    def _declare(self, entity: Any) -> Any:
        self._entities.append(entity)
        return entity

    @property
    def stats(self) -> Any:
        with self._mutex:
            snap = replace(self._stats)
            snap.rejected_by_code = dict(self._stats.rejected_by_code)
            return snap

    def received_errors(self) -> list[ErrorMessage]:
        """The last (up to 64) error messages peers sent about this side, oldest first."""
        with self._mutex:
            return list(self._received_errors)

    def _reject(self, exc: ProtocolError, target: str | None) -> None:
        """Count a rejected message and tell the peer why (rate limited)."""
        with self._mutex:
            st = self._stats
            st.rejected += 1
            st.rejected_by_code[exc.code] = st.rejected_by_code.get(exc.code, 0) + 1
            send = self._limit.take() and not self._closed
            if send:
                st.errors_sent += 1
            else:
                st.errors_suppressed += 1
        if send and self._error_pub is not None:
            log.warning("%s rejected a message (from %s): %s", self._own_id, target or "?", exc)
            msg = ErrorMessage.from_exception(self._own_id, exc, target)
            self._error_pub.put(msg.encode())
        else:
            log.debug("%s rejected a message: %s", self._own_id, exc)

    def _on_error_sample(self, sample: zenoh.Sample) -> None:
        try:
            err = decode_error(sample.payload.to_bytes())
        except ProtocolError:
            return  # an unreadable error report: answering it could loop between peers
        if not self._error_is_for_me(err):
            return
        with self._mutex:
            self._stats.errors_received += 1
            self._received_errors.append(err)
        log.warning("%s: peer %s reported %s: %s", self._own_id, err.sender, err.code, err.message)
        if self._on_error is not None:
            self._on_error(err)

    def _error_is_for_me(self, err: ErrorMessage) -> bool:
        return err.target == self._own_id

    def _guard(self, fn: Callable[[Any], None]) -> Callable[[Any], None]:
        """Wrap a Zenoh callback so that nothing escapes into Zenoh's thread."""

        def callback(arg: Any) -> None:
            try:
                fn(arg)
            except Exception:
                if not self._closed:
                    log.exception("%s: unexpected error in a Zenoh callback", self._own_id)

        return callback

    def _undeclare_all(self) -> None:
        for entity in reversed(self._entities):
            with contextlib.suppress(Exception):  # already gone with a closed session
                entity.undeclare()
        self._entities.clear()
        if self._own_session:
            self._session.close()

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *_exc: object) -> None:
        self.close()  # type: ignore[attr-defined]


class _Exchange:
    """One request's rendezvous between the simulator's thread and Zenoh's callback threads.

    Exactly one party settles it: the delegation callback (a valid answer), the liveliness
    callback or ``close`` (an abort), or the waiter itself when its timeout passes. ``_claim``
    is a non-blocking lock acquire, atomic without any mutex, so the hot path takes no lock
    but the one it waits on. A fresh exchange per request means that a late signal can only
    touch a finished exchange, never the next one.
    """

    __slots__ = ("_claim", "_done", "aborted", "key", "result")

    def __init__(self, key: tuple[int, int]) -> None:
        self.key = key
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


class SimulatorLink(_Link):
    """The simulator's end: publishes events, waits for delegations, serves its hello.

    ``request`` and ``publish`` are called by one thread at a time (a simulator's episode is
    sequential); everything else is thread-safe. Rules (README.md, "Delegation rules"): the
    first valid delegation for the pending (episode, seq) wins; later ones for it are
    duplicates; replies for other exchanges are late (their request timed out) or stale; a
    driver not in ``hello.drivers`` is rejected and reported. With ``accept_from`` only that
    manager's delegations count (others: ``foreign``).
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
    ) -> None:
        """``linger_s``: how long ``close`` lets the last published event travel before the
        liveliness token goes. Zenoh delivers data and liveliness on different paths, so a
        manager could otherwise see the simulator vanish before its terminal event arrives,
        and drop that episode."""
        super().__init__(session, hello.sim_id, max_errors_per_s)
        self._linger_s = linger_s
        self._last_publish = -math.inf
        self.keys = keys
        self.hello = hello
        self.accept_from = None if accept_from is None else check_id(accept_from, "accept_from")
        self._on_error = on_error
        self._stats = SimulatorStats()
        self._drivers = frozenset(hello.drivers)
        self._tasks = frozenset(hello.tasks)
        self._cues = frozenset(hello.cues)
        self._n_obs = len(hello.obs_names)
        self._hello_bytes = hello.encode()
        self._hello_key = keys.hello(hello.sim_id)
        # The request in flight, if any. Written only by the requesting thread; the callbacks
        # read it and settle it. _recent: how finished exchanges ended, written before the
        # exchange is cleared, so a callback that misses the exchange finds its record.
        self._exchange: _Exchange | None = None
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
                session.declare_subscriber(
                    keys.all_manager_errors, self._guard(self._on_error_sample)
                )
            )
            self._declare(
                session.liveliness().declare_subscriber(
                    keys.alive_managers, self._guard(self._on_manager_alive), history=True
                )
            )
            self._declare(session.liveliness().declare_token(keys.alive_sim(sim)))
            session.put(self._hello_key, self._hello_bytes, congestion_control=block)
        except BaseException:
            self._undeclare_all()
            raise

    @classmethod
    def open(cls, transport: TransportConfig, keys: KeySpace, hello: Hello, **kwargs: Any) -> Self:
        """A link on a session of its own, closed with the link."""
        session = open_session(transport)
        try:
            link = cls(session, keys, hello, **kwargs)
        except BaseException:
            session.close()
            raise
        link._own_session = True
        return link

    # --- the simulator's calls -----------------------------------------------------------------
    def request(self, event: Intervention, timeout_s: float | None = None) -> Delegation | None:
        """Publish a non-terminal event and wait for its delegation.

        Returns the first valid delegation for (event.episode, event.seq), or None after
        ``timeout_s`` (default ``hello.reply_timeout_s``). Raises :class:`NoManagerError` at
        once when no (accepted) manager is alive, or as soon as the last one vanishes while
        waiting; the event has been published in both cases.
        """
        if event.terminal:
            raise ValueError("a terminal event gets no reply: use publish()")
        self._check(event)
        if timeout_s is None:
            timeout_s = self.hello.reply_timeout_s
        elif not 0.0 <= timeout_s <= threading.TIMEOUT_MAX:  # a negative one waits for ever
            raise ValueError(f"timeout_s must be >= 0 and finite, got {timeout_s!r}")
        payload = event.encode()
        if self._closed:
            raise LinkClosedError("the simulator link is closed")
        if self._exchange is not None:
            raise RuntimeError("request() called while another request is waiting")
        key = (event.episode, event.seq)
        ex = self._exchange = _Exchange(key)
        # Checked after the exchange is visible, so a manager that vanishes (or a close) in
        # between is seen either here or by its callback, which settles the exchange.
        if self._closed:
            ex.settle(None, "closed")
        elif not self._manager_present():
            ex.settle(None, "no manager alive")  # nobody to answer: publish, do not wait
        self._event_pub.put(payload)
        self._last_publish = time.monotonic()
        ex.wait(timeout_s)
        result, aborted = ex.result, ex.aborted
        self._remember(key, "answered" if result is not None else "timeout")
        self._exchange = None
        st = self._stats
        st.requests += 1
        st.events_published += 1
        if result is not None:
            st.accepted += 1
            return result
        if aborted is None:
            st.timeouts += 1
            return None
        if aborted == "closed":
            raise LinkClosedError("the simulator link was closed during a request")
        st.no_manager += 1
        raise NoManagerError(f"{self.hello.sim_id}: {aborted} (episode {key[0]}, seq {key[1]})")

    def publish(self, event: Intervention) -> None:
        """Publish an event without waiting: terminal events, or events nobody must answer."""
        self._check(event)
        payload = event.encode()
        if self._closed:
            raise LinkClosedError("the simulator link is closed")
        self._stats.events_published += 1
        self._event_pub.put(payload)
        self._last_publish = time.monotonic()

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
        ex = self._exchange
        if ex is not None:
            ex.settle(None, "closed")
        self._undeclare_all()

    def _check(self, event: Intervention) -> None:
        """The simulator's own events must fit its hello (a bug here is the simulator's)."""
        if (
            event.sim_id != self._own_id
            or len(event.obs) != self._n_obs
            or event.task not in self._tasks
            or (event.driver is not None and event.driver not in self._drivers)
            or not self._cues.issuperset(event.cues)
        ):
            check_event_against_hello(event, self.hello)  # raises, naming the field

    def _remember(self, key: tuple[int, int], state: str) -> None:
        recent = self._recent
        recent[key] = state
        if len(recent) > 2 * _RECENT:  # amortised pruning: keep the newest _RECENT
            self._recent = dict(list(recent.items())[-_RECENT:])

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
                d = decode_delegation(data)
            except ProtocolError as exc:
                self._reject(exc, _peek_manager_id(data))
                return
            if d.sim_id != self._own_id or d.driver not in self._drivers:
                self._reject_delegation(d)
                return
            st = self._stats
            if self.accept_from is not None and d.manager_id != self.accept_from:
                st.foreign += 1
                return
            ex = self._exchange
            if ex is not None and ex.key == (d.episode, d.seq):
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
        if d.sim_id != self._own_id:
            why = f"delegation.sim_id: {d.sim_id!r} sent to simulator {self._own_id!r}"
        else:
            why = f"delegation.driver: {d.driver!r} is not one of {list(self.hello.drivers)}"
        self._reject(ProtocolError(FIELD, why, episode=d.episode, seq=d.seq), d.manager_id)

    def _on_hello_query(self, query: zenoh.Query) -> None:
        query.reply(self._hello_key, self._hello_bytes)
        with self._mutex:
            self._stats.hello_queries += 1

    def _on_manager_alive(self, sample: zenoh.Sample) -> None:
        mid = self.keys.manager_id_of(str(sample.key_expr))
        if mid is None:
            return
        with self._mutex:
            if sample.kind == zenoh.SampleKind.PUT:
                self._managers.add(mid)
            else:
                self._managers.discard(mid)
                self._stats.managers_lost += 1
            self._managers_changed.notify_all()
        ex = self._exchange
        if ex is not None and not self._manager_present():
            ex.settle(None, f"manager {mid} vanished and no other is alive")


class _Sim:
    """What the manager's hot path needs about one simulator, computed once per hello."""

    __slots__ = ("cues", "drivers", "event_key", "hello", "n_obs", "publisher", "tasks")

    def __init__(self, hello: Hello, publisher: zenoh.Publisher | None, event_key: str) -> None:
        self.hello = hello
        self.publisher = publisher
        self.event_key = event_key
        self.n_obs = len(hello.obs_names)
        self.drivers = frozenset(hello.drivers)
        self.tasks = frozenset(hello.tasks)
        self.cues = frozenset(hello.cues)


class ManagerLink(_Link):
    """The manager's end: hears events, calls ``handler(hello, event)``, sends its answer.

    ``handler`` returns a driver name (sent as a delegation for a non-terminal event), or None
    (abstain). It also sees terminal events (its return value is ignored), so a learning
    manager can close its episode. ``handler``, ``on_sim_lost`` and ``on_error`` are never
    called concurrently (one lock), so the manager's own state needs no locking against them;
    they must be quick, since one slow call delays every simulator served (do learning
    elsewhere). ``sims`` is ``"*"`` (every simulator under the prefix) or one sim id.

    Batched mode (``batch_handler`` instead of ``handler``): Zenoh's callback only validates
    and queues the event; a dispatcher thread hands every event waiting at that moment to one
    ``batch_handler`` call and sends the answers, in arrival order. While a batch is decided,
    the events of other simulators accumulate for the next one, so a manager serving many
    simulators runs one forward pass per batch instead of one per event.
    """

    def __init__(
        self,
        session: zenoh.Session,
        keys: KeySpace,
        manager_id: str,
        handler: Handler | None,
        sims: str = "*",
        *,
        batch_handler: BatchHandler | None = None,
        on_sim_lost: Callable[[str], None] | None = None,
        on_error: Callable[[ErrorMessage], None] | None = None,
        express: bool = True,
        hello_timeout_s: float = 1.0,
        max_errors_per_s: float = 20.0,
    ) -> None:
        super().__init__(session, check_id(manager_id, "manager_id"), max_errors_per_s)
        if sims != "*":
            check_id(sims, "sims")
        self.keys = keys
        self.manager_id = manager_id
        self.sims = sims
        if (handler is None) == (batch_handler is None):
            raise ValueError("give exactly one of handler and batch_handler")
        self._handler = handler
        self._batch_handler = batch_handler
        self._queue: list[tuple[_Sim, Intervention]] = []
        self._queued = threading.Condition(threading.Lock())
        self._dispatcher: threading.Thread | None = None
        self._on_sim_lost = on_sim_lost
        self._on_error = on_error
        self._express = express
        self._hello_timeout_s = hello_timeout_s
        self._stats = ManagerStats()
        self._dispatch = threading.RLock()
        self._hellos: dict[str, Hello] = {}
        self._hello_retry_at: dict[str, float] = {}
        self._known: dict[str, _Sim] = {}
        self._sims: set[str] = set()
        self._sims_changed = threading.Condition(self._mutex)
        one = None if sims == "*" else sims
        block = zenoh.CongestionControl.BLOCK
        if batch_handler is not None:
            self._dispatcher = threading.Thread(
                target=self._dispatch_batches, name=f"{manager_id}-batches", daemon=True
            )
            self._dispatcher.start()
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
            self._stop_dispatcher()
            self._undeclare_all()
            raise

    @classmethod
    def open(
        cls,
        transport: TransportConfig,
        keys: KeySpace,
        manager_id: str,
        handler: Handler | None,
        sims: str = "*",
        **kwargs: Any,
    ) -> Self:
        """A link on a session of its own, closed with the link."""
        session = open_session(transport)
        try:
            link = cls(session, keys, manager_id, handler, sims, **kwargs)
        except BaseException:
            session.close()
            raise
        link._own_session = True
        return link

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
        return dict(self._hellos)

    def close(self) -> None:
        """Undeclare everything (and close the session if the link owns it). Idempotent."""
        with self._mutex:
            if self._closed:
                return
            self._closed = True
        self._stop_dispatcher()
        # No lock held while undeclaring: Zenoh may wait for a callback in flight, and that
        # callback may be waiting for the dispatch lock. Callbacks see _closed and return.
        pubs = [sim.publisher for sim in self._known.values() if sim.publisher is not None]
        self._known.clear()
        for pub in pubs:
            with contextlib.suppress(Exception):
                pub.undeclare()
        self._undeclare_all()

    # --- callbacks (Zenoh threads) ----------------------------------------------------------------
    def _error_is_for_me(self, err: ErrorMessage) -> bool:
        # A simulator that could not read who sent a bad delegation reports target None.
        return err.target is None or err.target == self._own_id

    def _on_error_sample(self, sample: zenoh.Sample) -> None:
        with self._dispatch:
            super()._on_error_sample(sample)

    def _on_hello(self, sample: zenoh.Sample) -> None:
        try:
            hello = decode_hello(sample.payload.to_bytes())
        except ProtocolError as exc:
            self._reject(exc, self.keys.sim_id_of(str(sample.key_expr)))
            return
        if self.keys.sim_id_of(str(sample.key_expr)) == hello.sim_id:
            self._hellos[hello.sim_id] = hello

    def _fetch_hello(self, sim_id: str) -> Hello | None:
        """Ask the simulator's queryable for its hello (a manager that joined late)."""
        now = time.monotonic()
        if self._hello_retry_at.get(sim_id, 0.0) > now:
            return None
        with self._mutex:
            self._stats.hello_queries += 1
        for reply in self._session.get(self.keys.hello(sim_id), timeout=self._hello_timeout_s):
            if reply.ok is None:
                continue
            try:
                hello = decode_hello(reply.ok.payload.to_bytes())
            except ProtocolError as exc:
                self._reject(exc, sim_id)
                continue
            if hello.sim_id == sim_id:
                self._hellos[sim_id] = hello
                self._hello_retry_at.pop(sim_id, None)
                return hello
        self._hello_retry_at[sim_id] = now + 1.0  # do not query at every event of a mute sim
        log.warning("%s: no hello from simulator %s; its events are dropped", self._own_id, sim_id)
        return None

    def _on_event(self, sample: zenoh.Sample) -> None:
        # The manager's hot callback, one flat frame for the common case (every frame and
        # every attribute costs on the cold cache of a callback thread). It catches
        # everything itself. Counters written only on this thread are bumped without the
        # mutex (one writer); `stats` reads them under it.
        try:
            key = str(sample.key_expr)
            try:
                event = decode_intervention(sample.payload.to_bytes())
            except ProtocolError as exc:
                self._reject(exc, self.keys.sim_id_of(key))
                return
            sim = self._known.get(event.sim_id)
            if (
                sim is None
                or key != sim.event_key
                or sim.hello is not self._hellos.get(event.sim_id)
                or len(event.obs) != sim.n_obs
                or event.task not in sim.tasks
                or (event.driver is not None and event.driver not in sim.drivers)
                or not sim.cues.issuperset(event.cues)
            ):
                sim = self._admit(event, key)
                if sim is None:
                    return
            if self._batch_handler is not None:
                with self._queued:
                    self._queue.append((sim, event))
                    self._queued.notify()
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
        except Exception:
            if not self._closed:
                log.exception("%s: unexpected error handling an event", self._own_id)

    def _admit(self, event: Intervention, key: str) -> _Sim | None:
        """The slow path of an event: a simulator seen for the first time (or with a new
        hello), a key that does not match, or an event that does not fit the hello. Returns
        the simulator's record, or None when the event is dropped (rejected, or no hello)."""
        sim_id = event.sim_id
        if key != self.keys.event(sim_id):
            self._reject_key(event, key)
            return None
        sim = self._known.get(sim_id)
        hello = self._hellos.get(sim_id)
        if sim is None or sim.hello is not hello:
            hello = hello or self._fetch_hello(sim_id)
            if hello is None:
                self._stats.no_hello += 1
                return None
            sim = self._known[sim_id] = _Sim(hello, sim.publisher if sim else None, key)
        try:
            check_event_against_hello(event, sim.hello)
        except ProtocolError as exc:
            self._reject(exc, sim_id)
            return None
        return sim

    def _dispatch_batches(self) -> None:
        """The batched mode's thread: every event waiting now goes to one handler call."""
        st = self._stats
        while True:
            with self._queued:
                while not self._queue and not self._closed:
                    self._queued.wait(0.5)
                if self._closed:
                    return
                batch, self._queue = self._queue, []
            with self._dispatch:
                if self._closed:
                    return
                st.events += len(batch)
                st.batches += 1
                st.max_batch = max(st.max_batch, len(batch))
                try:
                    drivers = self._batch_handler([(sim.hello, ev) for sim, ev in batch])
                    if len(drivers) != len(batch):
                        raise ValueError(f"{len(drivers)} answers for {len(batch)} events")
                except Exception:
                    log.exception("%s: batch handler failed on %d events", self._own_id, len(batch))
                    st.handler_errors += len(batch)
                    continue
                for (sim, event), driver in zip(batch, drivers, strict=True):
                    self._answer(sim, event, driver)

    def _stop_dispatcher(self) -> None:
        if self._dispatcher is None:
            return
        with self._queued:
            self._closed = True
            self._queued.notify()
        if self._dispatcher is not threading.current_thread():
            self._dispatcher.join(timeout=2.0)

    def _answer(self, sim: _Sim, event: Intervention, driver: str | None) -> None:
        """Send the handler's answer to a valid event (caller holds the dispatch lock)."""
        st = self._stats
        sim_id = event.sim_id
        if event.terminal:
            st.terminal_events += 1
            return
        if driver is None:
            st.abstained += 1
            return
        if driver not in sim.drivers:
            log.error(
                "%s: handler chose %r, not one of %s: no reply sent",
                self._own_id,
                driver,
                list(sim.hello.drivers),
            )
            st.handler_errors += 1
            return
        pub = sim.publisher
        if pub is None:
            pub = sim.publisher = self._session.declare_publisher(
                self.keys.delegation(sim_id),
                congestion_control=zenoh.CongestionControl.BLOCK,
                express=self._express,
            )
        # Every field was validated already (event, hello, manager id): pack directly.
        pub.put(
            _packb(
                {
                    "protocol": PROTOCOL_VERSION,
                    "type": "delegation",
                    "sim_id": sim_id,
                    "episode": event.episode,
                    "seq": event.seq,
                    "driver": driver,
                    "manager_id": self.manager_id,
                }
            )
        )
        st.replies += 1

    def _reject_key(self, event: Intervention, key: str) -> None:
        self._reject(
            ProtocolError(
                FIELD,
                f"intervention.sim_id: {event.sim_id!r} published on key {key!r}",
                episode=event.episode,
                seq=event.seq,
            ),
            self.keys.sim_id_of(key),
        )

    def _on_sim_alive(self, sample: zenoh.Sample) -> None:
        sim_id = self.keys.sim_id_of(str(sample.key_expr))
        if sim_id is None:
            return
        if sample.kind == zenoh.SampleKind.PUT:
            with self._mutex:
                self._sims.add(sim_id)
                self._sims_changed.notify_all()
            return
        with self._mutex:
            self._sims.discard(sim_id)
            self._stats.sims_lost += 1
            self._sims_changed.notify_all()
        with self._dispatch:
            # A restarted simulator may come back with another hello: forget this one.
            self._hellos.pop(sim_id, None)
            self._hello_retry_at.pop(sim_id, None)
            sim = self._known.pop(sim_id, None)
            if sim is not None and sim.publisher is not None:
                sim.publisher.undeclare()
            if self._on_sim_lost is not None and not self._closed:
                self._on_sim_lost(sim_id)


__all__ = [
    "BatchHandler",
    "Handler",
    "LinkClosedError",
    "ManagerLink",
    "ManagerStats",
    "NoManagerError",
    "SimulatorLink",
    "SimulatorStats",
]
