"""The counters of the two links, defined once (README.md, "Counters"): what each one counts.

``link.stats`` returns a copy. The simulator prints its link's counters when it ends and serves
them on the wire: a queryable on ``{P}/sim/{sim_id}/stats`` (``KeySpace.stats``) replies with
:func:`stats_to_wire` of them, msgpack encoded. The manager prints its own.

Every comment below is the counter's definition; README.md repeats them word for word in its
tables (a test compares the two).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any, Final

from protocol.version import PROTOCOL_VERSION

#: The ``type`` of a stats reply: not one of the protocol's four messages (README.md,
#: "Counters").
STATS_TYPE: Final = "stats"


@dataclass
class SimulatorStats:
    """Counters of a :class:`SimulatorLink`; ``stats`` returns a copy (consistent when taken
    between requests: the hot path bumps its counters without a lock)."""

    # events put on the event key: every request (answered or not) plus every published one
    events_published: int = 0
    # non-terminal events published to wait for a delegation: accepted + timeouts + no_manager
    # (+ the requests a close ended)
    requests: int = 0
    # requests answered by a valid delegation (the first valid one for the pending exchange)
    accepted: int = 0
    # requests that got no valid delegation within the reply timeout (request returned None)
    timeouts: int = 0
    # requests ended early because no (accepted) manager was alive, or the last one vanished
    no_manager: int = 0
    # valid delegations for an exchange already answered (every one after the winner)
    duplicates: int = 0
    # valid delegations for an exchange that ended unanswered (timed out, or no manager left),
    # the pending one or a remembered one
    late: int = 0
    # valid delegations for any other exchange: never asked, older than the remembered ones,
    # or carrying another run's `run`
    stale: int = 0
    # valid delegations from a manager other than accept_from (never applied, never reported)
    foreign: int = 0
    # delegations rejected: undecodable, other version, wrong type, bad field, another sim_id,
    # a driver not in the hello
    rejected: int = 0
    # rejected, split by error code (a map from code to count; its values sum to rejected)
    rejected_by_code: dict[str, int] = field(default_factory=dict)
    # error messages put on this simulator's error key, one per reported rejection
    errors_sent: int = 0
    # rejections not reported (the rate limit, or the link closing);
    # errors_sent + errors_suppressed = rejected
    errors_suppressed: int = 0
    # readable error messages from managers whose target is this simulator's id
    errors_received: int = 0
    # queries answered by the hello queryable
    hello_queries: int = 0
    # disappearances of manager liveliness tokens (a manager stopped, died or hung past its lease)
    managers_lost: int = 0


@dataclass
class ManagerStats:
    """Counters of a :class:`ManagerLink`; ``stats`` returns a consistent copy."""

    # valid events handed to the manager (push: handler calls; pull: events recv/recv_all
    # returned), terminal ones included
    events: int = 0
    # the terminal ones among events
    terminal_events: int = 0
    # delegations put (answers with a driver of the hello)
    replies: int = 0
    # non-terminal events the manager answered with None (no delegation sent)
    abstained: int = 0
    # the handler raised, or the manager chose a driver not in the hello (no delegation sent)
    handler_errors: int = 0
    # received messages rejected: events, hellos and hello replies (any code)
    rejected: int = 0
    # rejected, split by error code (a map from code to count; its values sum to rejected)
    rejected_by_code: dict[str, int] = field(default_factory=dict)
    # valid events dropped because their simulator's hello could not be obtained
    no_hello: int = 0
    # valid events dropped because their (episode, seq) was not after the last one handed on
    # for their simulator: a replayed or reordered copy
    replayed: int = 0
    # hello queries sent: to simulators whose hello the manager lacked, or whose event did
    # not fit the hello believed
    hello_queries: int = 0
    # hello puts that disagreed with the hello believed for their simulator (not believed at
    # once; see "The hello query and callbacks")
    hello_conflicts: int = 0
    # error messages put on this manager's error key, one per reported rejection
    errors_sent: int = 0
    # rejections not reported (the rate limit, or the link closing);
    # errors_sent + errors_suppressed = rejected
    errors_suppressed: int = 0
    # readable error messages from simulators whose target is this manager's id or nil
    errors_received: int = 0
    # disappearances of simulator liveliness tokens while an episode of theirs was open (the
    # last event handed on was not terminal): killed, crashed, hung past the lease, or stopped
    # mid-episode
    sims_lost: int = 0
    # disappearances of simulator liveliness tokens with no episode open (the last event
    # handed on was terminal, or there was none): a simulator that finished its run
    sims_left: int = 0
    # pull mode: recv/recv_all calls that returned at least one event
    pulls: int = 0
    # pull mode: the most events one recv_all call returned
    max_pull: int = 0
    # pull mode: events dropped, oldest first, because MAX_WAITING (4096) were waiting
    overflow: int = 0


def stats_to_wire(sim_id: str, stats: SimulatorStats) -> dict[str, Any]:
    """The map a simulator's stats queryable replies with: every counter, plus ``protocol``,
    ``type`` (``"stats"``) and ``sim_id``."""
    return {"protocol": PROTOCOL_VERSION, "type": STATS_TYPE, "sim_id": sim_id, **asdict(stats)}


__all__ = ["STATS_TYPE", "ManagerStats", "SimulatorStats", "stats_to_wire"]
