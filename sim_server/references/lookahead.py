"""The lookahead: a causal bound on delegation, what full knowledge of the present allows.

At each point where a manager would be asked (the same β rule), the lookahead knows the whole
world state (every car's position, speed and route, which no manager is told in full) but not
the future detection draws. It branches the episode there and, for each driver, estimates the
probability of reaching the goal by rollouts:

- rollout j gives the branch the driver to judge, then re-keys the detection draws to a fresh,
  independent stream (``Episode.rekey_draws``): the future is sampled, not known;
- inside a rollout every later point is decided by the *base rule*, the per-task choice (the
  team's better solo driver for the task, picked on calibration seeds), which itself re-decides
  at each of them; a continuation that merely kept the judged driver was measured to gain
  nothing: it judges "this driver from here on", not "this driver now". ``holds`` adds
  continuations that keep the judged driver for h steps before the base rule: with several,
  a driver's value is its best continuation's (a parallel rollout), which judges "this driver
  through the conflict" as well;
- every driver is judged on the same K streams (common random numbers), so the comparison is
  paired and its noise small.

It then delegates to the driver with the most successful rollouts; a tie goes to the base
rule's choice. This is one step of policy improvement over the base rule (rollout, in
Bertsekas' sense), so, up to the rollouts' noise, it does at least as well as per-task choice;
it is causal, so it is no better than the oracle, which also knows the draws.

Budget: ``screen`` paired rollouts first; if every driver's outcomes agree on all of them (the
common case: everybody reaches the goal), the choice cannot matter much and the base rule's is
kept; otherwise ``rollouts`` paired rollouts in all. A rollout runs to the episode's end.
With ``keep_glance`` the known present includes what the drivers detect now (their glances in
progress keep their draws): the bound that goes with the ``observe_detections`` observation.
The result is a pure function of (scenario, team, task, seed, base, budget): rollout streams
are keyed by the decision's step and the rollout's index.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import asdict, dataclass
from typing import Any

from sim_server.episodes.episode import Episode, EpisodeResult

DEFAULT_ROLLOUTS = 16
DEFAULT_SCREEN = 4
_STREAMS_PER_STEP = 1 << 12  # stream = step * this + rollout: distinct for every rollout


@dataclass(frozen=True)
class LookaheadBudget:
    """K paired rollouts per driver at a contested point; ``screen`` of them first at every
    point."""

    rollouts: int = DEFAULT_ROLLOUTS
    screen: int = DEFAULT_SCREEN
    keep_glance: bool = False  # the present known includes the drivers' current detections
    # continuations: keep the judged driver for h steps (0: until the next point), then the
    # base rule; several make it a parallel rollout (the best continuation counts)
    holds: tuple[int, ...] = (0,)

    def __post_init__(self) -> None:
        object.__setattr__(self, "holds", tuple(self.holds))  # a list from a config is fine
        if not 1 <= self.rollouts < _STREAMS_PER_STEP:
            raise ValueError(f"rollouts must be in [1, {_STREAMS_PER_STEP}), got {self.rollouts}")
        if not 1 <= self.screen <= self.rollouts:
            raise ValueError(f"screen must be in [1, rollouts], got {self.screen}")
        if not self.holds or any(not isinstance(h, int) or h < 0 for h in self.holds):
            raise ValueError(f"holds must be a non-empty list of integers >= 0, got {self.holds}")

    def settings(self) -> dict[str, Any]:
        """As plain data (a results header, a worker's job); ``LookaheadBudget(**...)`` again."""
        return {**asdict(self), "holds": list(self.holds)}


@dataclass
class LookaheadResult:
    result: EpisodeResult
    rollouts: int  # rollouts run (every driver's, all points)
    contested: int  # points where the screen disagreed and the full budget ran


def _rollout(
    ep: Episode, driver: str, base: str, stream: int, keep_glance: bool, hold: int
) -> bool:
    """From a pending point: ``driver`` now and at every point of the next ``hold`` steps,
    fresh draws, the base rule at every later point."""
    until = ep.step_count + hold
    ep.delegate(driver)
    ep.rekey_draws(stream, keep_glance)
    point = ep.next_point()
    while not point.terminal:
        ep.delegate(driver if point.step < until else base)
        point = ep.next_point()
    return point.outcome == "goal"


def choose(ep: Episode, base: str, budget: LookaheadBudget) -> tuple[str, int, bool]:
    """The driver to delegate to at the pending point of ``ep`` (left as it was found), the
    rollouts it cost and whether the point was contested."""
    drivers = ep.team.driver_names
    snap = ep.snapshot()
    step = ep.step_count
    # the base rule's driver held for any h is the base rule throughout: one arm suffices
    arms = [(d, h) for d in drivers for h in (budget.holds if d != base else budget.holds[:1])]
    wins: dict[tuple[str, int], list[bool]] = {a: [] for a in arms}

    def run(first: int, end: int) -> None:
        for j in range(first, end):
            stream = step * _STREAMS_PER_STEP + j + 1
            for d, h in arms:
                ep.restore(snap)
                wins[(d, h)].append(_rollout(ep, d, base, stream, budget.keep_glance, h))

    run(0, budget.screen)
    contested = len({tuple(w) for w in wins.values()}) > 1
    if contested:
        run(budget.screen, budget.rollouts)
    ep.restore(snap)
    value = {d: max(sum(w) for (e, _), w in wins.items() if e == d) for d in drivers}
    best = max(value.values())
    pick = base if value[base] == best else next(d for d in drivers if value[d] == best)
    return pick, sum(map(len, wins.values())), contested


def lookahead(
    ep: Episode, base: Mapping[str, str] | str, budget: LookaheadBudget | None = None
) -> LookaheadResult:
    """Run a fresh episode (before its first ``next_point``) under the lookahead. ``base`` is
    the per-task choice (task -> driver) or one driver for every task."""
    budget = budget or LookaheadBudget()
    base_driver = base if isinstance(base, str) else base[ep.task]
    ep.team.index(base_driver)  # a driver of the team, or a clear error
    rollouts = contested = 0
    point = ep.next_point()
    while not point.terminal:
        pick, n, hard = choose(ep, base_driver, budget)
        rollouts, contested = rollouts + n, contested + hard
        ep.delegate(pick)
        point = ep.next_point()
    return LookaheadResult(ep.result(), rollouts, contested)
