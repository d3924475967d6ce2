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
rule's choice. With ``holds = (0,)`` this is one step of policy improvement over the base rule
(rollout, in Bertsekas' sense), so, up to the rollouts' noise, it does at least as well as
per-task choice. With several holds it is a parallel rollout whose continuations are not all
stationary policies (a hold of h steps from the branch), and a driver's value is the best of
its continuations' estimates on the same streams, a bias towards switching: the guarantee is
then not literal, and the n_g says what it buys. It is causal, so it is no better than the
oracle, which also knows the draws.

Budget: ``screen`` paired rollouts first; if every driver's outcomes agree on all of them (the
common case: everybody reaches the goal), the choice cannot matter much and the base rule's is
kept; otherwise ``rollouts`` paired rollouts in all. A rollout runs to the episode's end. The
choice is that count's, but a rollout whose outcome can no longer change it is not run
(``stopping``), and a branch's rollouts share what they have in common (``Branch``): the same
choices and episodes as running them all, for fewer rollouts and steps (docs/benchmarks.md).
With ``keep_glance`` the known present includes what the drivers detect now: their glances in
progress keep their draws, the reference that goes with the ``observe_detections``
observation. A kept draw is the uniform itself, not only the detected / missed bit the
observation shows, and for the rest of its glance it also decides detections that are not
observed yet (a car that comes into range, a distance that changes the probability): a little
more than the observation gives. Redrawing each held uniform given the observed bit instead
changed nothing measurable (docs/delegation.md).
The result is a pure function of (scenario, team, task, seed, base, budget): rollout streams
are keyed by the decision's step and the rollout's index.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import asdict, dataclass
from typing import Any

from sim_server.episodes.episode import Episode, EpisodeResult
from sim_server.episodes.records import Snapshot
from sim_server.references.stopping import Arm, contenders, needed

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
        if len(set(self.holds)) != len(self.holds):
            raise ValueError(f"holds must not repeat a hold, got {list(self.holds)}")

    def settings(self) -> dict[str, Any]:
        """As plain data (a results header, a worker's job); ``LookaheadBudget(**...)`` again."""
        return {**asdict(self), "holds": list(self.holds)}


@dataclass
class LookaheadResult:
    result: EpisodeResult
    rollouts: int  # rollouts counted (every arm's, all points; one ended on a shared state counts)
    contested: int  # points where the screen disagreed and the full budget ran


class Branch:
    """The rollouts of one pending point (the branch): every arm on the same streams, with
    the work they share done once. Two kinds of sharing, both exact:

    - ``memo``: (state key, the driver still held and until when, or None) at a point of an
      earlier rollout -> its outcome. Equal keys, equal futures (``Episode.state_key``: the
      physical state, the step, the active cues and the draws' seed; every rollout of a
      branch is re-keyed at the same step with the same ``keep_glance``), so a rollout that
      reaches one ends there with that outcome. Drivers that act alike until the base rule
      takes over (often: both see the same cars) cost one rollout, not one each;
    - ``switch``: a driver's continuations differ only from where the shorter hold hands
      over to the base rule (the first point at least h steps after the branch), so a longer
      hold's rollout snapshots that point and the shorter one resumes there.
    """

    def __init__(self, ep: Episode, base: str, keep_glance: bool) -> None:
        self.ep, self.base, self.keep_glance = ep, base, keep_glance
        self.snap, self.step = ep.snapshot(), ep.step_count
        self.memo: dict[tuple, bool] = {}
        self.switch: dict[tuple[str, int, int], Snapshot] = {}  # (driver, stream, hold)

    def stream(self, j: int) -> int:
        """Rollout j's draws: distinct for every rollout of every point of the episode."""
        return self.step * _STREAMS_PER_STEP + j + 1

    def rollout(self, driver: str, j: int, hold: int, shorter: tuple[int, ...] = ()) -> bool:
        """Whether the goal is reached with ``driver`` now and at every point of the next
        ``hold`` steps, stream j's draws, the base rule at every later point; ``shorter``:
        the driver's holds below ``hold`` whose switch points to snapshot on the way."""
        ep, stream, until = self.ep, self.stream(j), self.step + hold
        resume = self.switch.get((driver, stream, hold))
        if resume is not None:  # where a longer hold's rollout handed over
            ep.restore(resume)
            shorter = ()  # their switch points lie before this one
        else:
            ep.restore(self.snap)
            ep.delegate(driver)
            ep.rekey_draws(stream, self.keep_glance)
            point = ep.next_point()
            if point.terminal:
                return point.outcome == "goal"
        seen = []
        while True:
            step = ep.step_count
            held = step < until
            for h in shorter:
                if step >= self.step + h and (driver, stream, h) not in self.switch:
                    self.switch[(driver, stream, h)] = ep.snapshot()
            key = (ep.state_key(), (driver, until) if held else None)
            won = self.memo.get(key)
            if won is not None:
                break
            seen.append(key)
            ep.delegate(driver if held else self.base)
            point = ep.next_point()
            if point.terminal:
                won = point.outcome == "goal"
                break
        for key in seen:
            self.memo[key] = won
        return won


def choose(ep: Episode, base: str, budget: LookaheadBudget) -> tuple[str, int, bool]:
    """The driver to delegate to at the pending point of ``ep`` (left as it was found), the
    rollouts it cost and whether the point was contested.

    The choice is that of all K rollouts (the screen's, then the rest when contested), but a
    rollout is only run while its outcome can still change it (``contenders``): the same
    choice, fewer rollouts. Rollouts are pure functions of (branch, arm, stream), so the
    order they run in changes nothing but how much of their work a ``Branch`` shares."""
    drivers = tuple(ep.team.driver_names)
    # the base rule's driver held for any h is the base rule throughout: one arm suffices;
    # its rollouts run first, so the others' that act alike end on its states, and each
    # driver's longest hold first, so the shorter ones resume where they hand over
    holds = tuple(sorted(set(budget.holds), reverse=True))
    arms = [(base, budget.holds[0])] + [(d, h) for d in drivers if d != base for h in holds]
    wins: dict[Arm, list[bool]] = {a: [] for a in arms}
    branch = Branch(ep, base, budget.keep_glance)

    def roll(arm: Arm, j: int) -> None:
        driver, hold = arm
        shorter = tuple(h for h in holds if h < hold) if driver != base else ()
        wins[arm].append(branch.rollout(driver, j, hold, shorter))

    for j in range(budget.screen):
        for arm in arms:
            roll(arm, j)
    contested = len({tuple(w) for w in wins.values()}) > 1
    pick = base
    if contested:
        alive = contenders(wins, budget.rollouts, drivers, base)
        for j in range(budget.screen, budget.rollouts):
            for arm in arms:
                if len(alive) > 1 and needed(arm, wins, budget.rollouts, alive):
                    roll(arm, j)
                    alive = contenders(wins, budget.rollouts, drivers, base)
        (pick,) = alive
    ep.restore(branch.snap)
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
