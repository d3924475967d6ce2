"""What a manager link keeps about each simulator it serves (:class:`SimRecord`): the hello it
believes, which of its episodes are open, and the publisher its delegations go out on."""

from __future__ import annotations

import contextlib

import zenoh

from protocol.fit import HelloFit
from protocol.messages import Hello


class SimRecord:
    """What a manager knows about one simulator it serves: the hello it believes (and what
    events must fit), which of its episodes are open and how far each got, and its delegation
    publisher.

    Which events are new (README.md, "Concurrent episodes"): a simulator numbers its episodes
    in the order it starts them and each episode's events by ``seq``, and runs at most
    ``hello.episodes_at_once`` of them at a time. So an event is new when its episode is open
    and its seq is past the last one handed on, or when its episode is newer than every episode
    seen (a new one, or one joined in the middle); anything else is a replayed or reordered
    copy. With one episode at a time this is the old rule, "(episode, seq) grows". (The
    manager link applies the rule inline, on its hot path.)
    """

    __slots__ = ("at_once", "event_key", "fit", "hello", "newest", "open", "publisher", "reply_key")

    def __init__(
        self,
        hello: Hello,
        publisher: zenoh.Publisher | None,
        event_key: str,
        reply_key: str,
        newest: int = -1,
        open_episodes: dict[int, int] | None = None,
    ) -> None:
        self.hello = hello
        self.newest = newest  # the highest episode number handed on
        #: open episode -> the seq last handed on; at most ``at_once`` (the oldest goes first:
        #: its terminal event was lost)
        self.open: dict[int, int] = {} if open_episodes is None else open_episodes
        self.at_once = hello.episodes_at_once
        self.reply_key = reply_key
        self.fit = HelloFit(hello)
        self.publisher = publisher
        self.event_key = event_key

    @classmethod
    def succeeding(
        cls, old: SimRecord | None, hello: Hello, event_key: str, reply_key: str
    ) -> SimRecord:
        """The record of a simulator now believed to have ``hello``: it keeps ``old``'s
        publisher, and its episodes only when the run is the same (a new run numbers its
        episodes afresh)."""
        if old is None:
            return cls(hello, None, event_key, reply_key)
        if old.hello.run != hello.run:
            return cls(hello, old.publisher, event_key, reply_key)
        return cls(hello, old.publisher, event_key, reply_key, old.newest, old.open)

    @property
    def in_episode(self) -> bool:
        """Whether an episode of this simulator is open (its last event handed on was not
        terminal)."""
        return bool(self.open)

    def send(self, session: zenoh.Session, reply: bytes, tag: bytes | None, express: bool) -> None:
        """Put a packed delegation (with its authentication ``tag``, if any) on the simulator's
        reply key, declaring the publisher on the first reply."""
        pub = self.publisher
        if pub is None:
            pub = self.publisher = session.declare_publisher(
                self.reply_key, congestion_control=zenoh.CongestionControl.BLOCK, express=express
            )
        pub.put(reply, attachment=tag)

    def close(self) -> None:
        """Undeclare the publisher, if any (already gone with a closed session is fine)."""
        pub, self.publisher = self.publisher, None
        if pub is not None:
            with contextlib.suppress(Exception):
                pub.undeclare()


__all__ = ["SimRecord"]
