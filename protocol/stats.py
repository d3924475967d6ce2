"""The counters of the two links, defined once (README.md, "Counters"): what each one counts.

``link.stats`` returns a copy. The simulator prints its link's counters when it ends and serves
them on the wire (its stats queryable); the manager prints its own.
"""

from __future__ import annotations

from dataclasses import dataclass, field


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

    events: int = 0  # valid events handed to the manager (terminal included)
    terminal_events: int = 0
    replies: int = 0  # delegations published
    abstained: int = 0  # non-terminal events the manager answered with None
    handler_errors: int = 0  # handler raised, or the manager chose a driver not in the hello
    rejected: int = 0  # received messages rejected (malformed, version, type, field)
    rejected_by_code: dict[str, int] = field(default_factory=dict)
    no_hello: int = 0  # events dropped because the sim's hello could not be obtained
    hello_queries: int = 0  # hello fetches by query
    errors_sent: int = 0
    errors_suppressed: int = 0
    errors_received: int = 0  # error messages from simulators about this manager
    sims_lost: int = 0  # simulator liveliness tokens that disappeared
    pulls: int = 0  # pull mode: recv/recv_all calls that returned events
    max_pull: int = 0  # pull mode: most events returned by one call
    overflow: int = 0  # pull mode: events dropped because MAX_WAITING were waiting


__all__ = ["ManagerStats", "SimulatorStats"]
