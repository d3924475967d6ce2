"""The oracle: could *some* sequence of delegations bring this episode to the goal?

It branches the replayable episode at every point where a manager would be asked (the same β
rule), trying every driver, depth first. Branches in which the drivers took the same actions
reach bit-identical states and are merged (a state already explored is not explored again, and
one known to fail fails again). It is clairvoyant (it knows every future detection draw), so it
bounds what delegation can do for a team; no causal manager need reach it.

The search is bounded by ``budget``: the number of branch expansions (one ``next_point`` call
each in the search; each driver's whole solo run, tried first, counts as one). An episode whose budget ran out is *unknown*: never counted as a success or a failure;
report the oracle's n_g as the bounds [known successes / N, (known + unknown) / N].
"""

from __future__ import annotations

from dataclasses import dataclass

from sim_server.episodes.episode import Episode

DEFAULT_BUDGET = 5_000


@dataclass(frozen=True)
class OracleResult:
    verdict: str  # "success" | "failure" | "unknown"
    expansions: int
    delegations: tuple[str, ...]  # a successful sequence (empty otherwise)


class _OutOfBudget(Exception):
    pass


def _solo(ep: Episode, driver: str) -> tuple[str, ...] | None:
    """The delegations of a run of ``driver`` throughout, if it reaches the goal."""
    n = 0
    while True:
        ep.delegate(driver)
        n += 1
        point = ep.next_point()
        if point.terminal:
            return (driver,) * n if point.outcome == "goal" else None


def oracle(ep: Episode, budget: int = DEFAULT_BUDGET) -> OracleResult:
    """Search a fresh episode (call before its first ``next_point``)."""
    drivers = ep.team.driver_names
    failed: set[tuple] = set()
    expansions = 0

    def search(path: tuple[str, ...]) -> tuple[str, ...] | None:
        nonlocal expansions
        key = ep.state_key()
        if key in failed:
            return None
        snap = ep.snapshot()
        # Staying with the last choice first: a run of the same driver reaches an outcome in
        # few expansions, so solo successes are found at once and failures are memoised early.
        order = drivers if not path else (path[-1], *(d for d in drivers if d != path[-1]))
        for d in order:
            if expansions >= budget:
                raise _OutOfBudget
            expansions += 1
            ep.restore(snap)
            ep.delegate(d)
            point = ep.next_point()
            if point.terminal:
                if point.outcome == "goal":
                    return (*path, d)
                continue
            found = search((*path, d))
            if found is not None:
                return found
        failed.add(key)
        return None

    first = ep.next_point()
    if first.terminal:
        return OracleResult("success" if first.outcome == "goal" else "failure", 0, ())
    try:
        found = None
        start = ep.snapshot()
        for d in drivers:  # each solo run first: the cheapest certificates of success
            if expansions >= budget:
                raise _OutOfBudget
            ep.restore(start)
            found = _solo(ep, d)
            expansions += 1
            if found is not None:
                return OracleResult("success", expansions, found)
        ep.restore(start)
        found = search(())
    except _OutOfBudget:
        return OracleResult("unknown", expansions, ())
    if found is None:
        return OracleResult("failure", expansions, ())
    return OracleResult("success", expansions, found)
