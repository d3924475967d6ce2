"""Where a manager learns what each simulator is: the hello it hears when the simulator starts,
or the one it asks the simulator's queryable for when it joins late (README.md, "hello")."""

from __future__ import annotations

import time
from typing import Final

import zenoh

from protocol.codec import decode_hello
from protocol.errors import ProtocolError
from protocol.keys import KeySpace
from protocol.messages import Hello

#: After a query that got no hello, the same simulator is not asked again for this long: its
#: events are dropped meanwhile instead of each waiting for a query.
RETRY_AFTER_S: Final = 1.0


def query_hellos(
    session: zenoh.Session, keys: KeySpace, sim_id: str | None, timeout_s: float
) -> tuple[dict[str, Hello], list[tuple[str | None, ProtocolError]]]:
    """Ask the hello queryable of ``sim_id`` (None: of every simulator under the prefix).

    Returns the valid hellos by sim id (a hello must come from its own sim's key) and the
    rejected replies with the sim id of their key. Blocks up to ``timeout_s``: never call it
    from a link's callback while that link's events wait behind it.
    """
    found: dict[str, Hello] = {}
    bad: list[tuple[str | None, ProtocolError]] = []
    for reply in session.get(keys.hello(sim_id) if sim_id else keys.all_hellos, timeout=timeout_s):
        if reply.ok is None:
            continue
        key_sim = keys.sim_id_of(str(reply.ok.key_expr))
        try:
            hello = decode_hello(reply.ok.payload.to_bytes())
        except ProtocolError as exc:
            bad.append((key_sim, exc))
            continue
        if hello.sim_id == key_sim:
            found[hello.sim_id] = hello
    return found, bad


class HelloBook:
    """The hellos a manager knows, by sim id: heard, or fetched by query (at most one query per
    simulator per :data:`RETRY_AFTER_S`); forgotten when the simulator's token goes."""

    def __init__(self, session: zenoh.Session, keys: KeySpace, timeout_s: float) -> None:
        self._session, self._keys, self._timeout_s = session, keys, timeout_s
        self.known: dict[str, Hello] = {}
        self.queries = 0  # queries sent
        self._retry_at: dict[str, float] = {}

    def heard(self, key: str, hello: Hello) -> None:
        """A hello put on ``key``: kept if it names the simulator of its key."""
        if self._keys.sim_id_of(key) == hello.sim_id:
            self.known[hello.sim_id] = hello

    def fetch(self, sim_id: str) -> tuple[Hello | None, list[tuple[str | None, ProtocolError]]]:
        """Ask ``sim_id``'s queryable (unless asked in vain lately); the hello, if any, and the
        replies that were rejected."""
        now = time.monotonic()
        if self._retry_at.get(sim_id, 0.0) > now:
            return None, []
        self.queries += 1
        found, bad = query_hellos(self._session, self._keys, sim_id, self._timeout_s)
        hello = found.get(sim_id)
        if hello is None:
            self._retry_at[sim_id] = now + RETRY_AFTER_S
        else:
            self.known[sim_id] = hello
            self._retry_at.pop(sim_id, None)
        return hello, bad

    def forget(self, sim_id: str) -> None:
        self.known.pop(sim_id, None)
        self._retry_at.pop(sim_id, None)


__all__ = ["RETRY_AFTER_S", "HelloBook", "query_hellos"]
