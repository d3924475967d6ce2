"""What both ends of the protocol share on a Zenoh session: declared entities, error
reporting (rate limited), stats and shutdown.

Threading model, and why:

* Zenoh runs each callback entity (subscriber, queryable) on one thread of its own. The links
  do their decoding and matching *in* those callbacks, because a hand-off to another Python
  thread costs tens of microseconds on a round trip of about two hundred.
* Nothing a peer sends can raise out of a callback: every callback body catches everything,
  counts it and, for a rejected message, publishes an ``error`` message (rate limited so a
  flood of garbage cannot turn into a flood of replies).
* The links never close the session they were given; the ``open`` class methods create a link
  that owns its session and closes it too.
"""

from __future__ import annotations

import contextlib
import logging
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import replace
from typing import Any, Self

import zenoh

from protocol.auth import Signer, attachment_of
from protocol.codec import decode_error
from protocol.errors import AUTH, ProtocolError
from protocol.messages import ErrorMessage
from protocol.process import hold_stops, release_stops
from protocol.transport import TransportConfig, open_session

log = logging.getLogger("protocol")


class LinkClosedError(RuntimeError):
    """The link was closed (possibly while a request was waiting)."""


class RateLimit:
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


class BaseLink:
    """What both ends share: declared entities, error reporting, stats and shutdown."""

    _stats: Any

    def __init__(
        self,
        session: zenoh.Session,
        own_id: str,
        max_errors_per_s: float,
        signer: Signer | None = None,
    ) -> None:
        self._session = session
        self._signer = signer
        self._error_key = ""
        self._own_id = own_id
        self._own_session = False
        self._mutex = threading.Lock()
        self._entities: list[Any] = []
        self._closed = False
        self._limit = RateLimit(max_errors_per_s)
        self._error_pub: zenoh.Publisher | None = None
        self._received_errors: deque[ErrorMessage] = deque(maxlen=64)
        self._on_error: Callable[[ErrorMessage], None] | None = None

    @classmethod
    def open(cls, transport: TransportConfig, *args: Any, **kwargs: Any) -> Self:
        """A link on a session of its own, closed with the link; it signs with the transport's
        secret (``auth_key_file``) unless given a ``signer``. The other arguments are the
        constructor's, after the session."""
        kwargs.setdefault("signer", transport.signer())
        held = hold_stops()
        try:
            session = open_session(transport)
        except BaseException:
            release_stops(held)
            raise
        try:
            release_stops(held)  # a stop during the open is raised here, and closes the session
            link = cls(session, *args, **kwargs)
        except BaseException:
            session.close()
            raise
        link._own_session = True
        return link

    def _peer_seen(
        self,
        peers: set[str],
        changed: threading.Condition,
        peer: str,
        sample: zenoh.Sample,
        lost: str,
    ) -> bool:
        """Record a liveliness sample of ``peer`` in ``peers`` (counting a departure in the stats
        field ``lost``) and wake who waits on ``changed``; True when the peer went away."""
        gone = sample.kind != zenoh.SampleKind.PUT
        with self._mutex:
            if gone:
                peers.discard(peer)
                setattr(self._stats, lost, getattr(self._stats, lost) + 1)
            else:
                peers.add(peer)
            changed.notify_all()
        return gone

    def _declare(self, entity: Any) -> Any:
        self._entities.append(entity)
        return entity

    @property
    def stats(self) -> Any:
        with self._mutex:
            self._refresh_stats()
            snap = replace(self._stats)
            snap.rejected_by_code = dict(self._stats.rejected_by_code)
            return snap

    def _refresh_stats(self) -> None:
        """Copy into the counters what other parts count (caller holds the mutex)."""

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
            payload = ErrorMessage.from_exception(self._own_id, exc, target).encode()
            self._error_pub.put(payload, attachment=self._tag(self._error_key, payload))
        else:
            log.debug("%s rejected a message: %s", self._own_id, exc)

    def _tag(self, key: str, payload: bytes) -> bytes | None:
        """The authentication tag to attach to ``payload`` put on ``key`` (None: no secret)."""
        return None if self._signer is None else self._signer.sign(key, payload)

    def _forged(self, key: str, payload: bytes, sample: Any) -> ProtocolError | None:
        """With a shared secret: the ``auth`` error of a message whose tag is wrong."""
        signer = self._signer
        if signer is None or signer.verify(key, payload, attachment_of(sample)):
            return None
        return ProtocolError(AUTH, f"a message on {key!r} without a valid authentication tag")

    def _on_error_sample(self, sample: zenoh.Sample) -> None:
        data = sample.payload.to_bytes()
        if self._forged(str(sample.key_expr), data, sample) is not None:
            return  # never answered: answering an error could loop between peers
        try:
            err = decode_error(data)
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


__all__ = ["BaseLink", "LinkClosedError", "log"]
