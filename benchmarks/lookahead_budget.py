"""What the lookahead's budget buys: for smaller budgets (K, screen), how often the choice at a
point differs from a large reference budget's and what n_g they reach, on validation seeds.

    hybrid-bench lookahead_budget [--team night1_colorblind1] [--seeds 20] [--reference 32:4]
                                  [--budgets 4:2,8:2,8:4,16:2,16:4] [--holds 0]
                                  [--asking-rule every_step] [--observe-detections]

The base rule is the per-task choice on the suites' 200 calibration seeds. Rollout j of a point
has the same stream whatever the budget, so a budget's rollouts are the first K of the
reference's: along the reference's episode, every point's outcomes (all arms, all reference
rollouts at a point the reference's screen contests) give every smaller budget's choice there
without running it again. A budget's episode is the reference's up to the first point where
their choices differ; from there it is run on under that budget (``choose``), so its n_g is
exactly that of the lookahead with that budget, paired with the reference's on the same seeds.
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Sequence

from experiments.calibrate import solo_outcomes, task_best
from experiments.seeds import VALIDATION_SEEDS
from experiments.stats import wilson
from experiments.suite.spec import TASK_BEST_SEEDS
from protocol.program import ProgramParser, positive
from sim_server.arguments import add_asking_rule, holds_arg
from sim_server.episodes import Episode, Scenario
from sim_server.references import LookaheadBudget
from sim_server.references.lookahead import Branch, choose
from sim_server.references.stopping import Arm, contenders

SEED0 = VALIDATION_SEEDS.start + 500_000  # validation seeds: never test, training or calibration


def budget_choice(
    wins: dict[Arm, list[bool]], k: int, screen: int, drivers: tuple[str, ...], base: str
) -> str:
    """The choice of budget (k, screen) from the first outcomes of every arm."""
    if len({tuple(w[:screen]) for w in wins.values()}) == 1:
        return base
    (pick,) = contenders({a: w[:k] for a, w in wins.items()}, k, drivers, base)
    return pick


def outcome_table(ep: Episode, base: str, ref: LookaheadBudget) -> dict[Arm, list[bool]]:
    """Every arm's outcomes at the pending point: the reference's screen, and all its K
    rollouts where that screen is contested."""
    drivers = ep.team.driver_names
    holds = tuple(sorted(ref.holds, reverse=True))
    arms = [(base, ref.holds[0])] + [(d, h) for d in drivers if d != base for h in holds]
    branch = Branch(ep, base, ref.keep_glance)
    wins: dict[Arm, list[bool]] = {a: [] for a in arms}

    def run(js: range) -> None:
        for j in js:
            for d, h in arms:
                shorter = tuple(x for x in holds if x < h) if d != base else ()
                wins[(d, h)].append(branch.rollout(d, j, h, shorter))

    run(range(ref.screen))
    if len({tuple(w) for w in wins.values()}) > 1:
        run(range(ref.screen, ref.rollouts))
    ep.restore(branch.snap)
    return wins


def paired_episode(
    ep: Episode, base: str, ref: LookaheadBudget, budgets: Sequence[LookaheadBudget]
) -> dict[str, object]:
    """The reference's outcome, each budget's (run on from where it first chose otherwise),
    and the points (all, contested by the reference's screen) where each chose otherwise."""
    drivers = tuple(ep.team.driver_names)
    outcome: dict[int, str] = {}
    differ = [0] * len(budgets)
    points = contested = 0
    point = ep.next_point()
    while not point.terminal:
        wins = outcome_table(ep, base, ref)
        pick = budget_choice(wins, ref.rollouts, ref.screen, drivers, base)
        points += 1
        contested += len({tuple(w[: ref.screen]) for w in wins.values()}) > 1
        for i, b in enumerate(budgets):
            mine = budget_choice(wins, b.rollouts, b.screen, drivers, base)
            differ[i] += mine != pick
            if mine != pick and i not in outcome:
                snap = ep.snapshot()
                ep.delegate(mine)
                p = ep.next_point()
                while not p.terminal:
                    ep.delegate(choose(ep, base, b)[0])
                    p = ep.next_point()
                outcome[i] = p.outcome or ""
                ep.restore(snap)
        ep.delegate(pick)
        point = ep.next_point()
    own = point.outcome or ""
    return {
        "ref": own,
        "budgets": [outcome.get(i, own) for i in range(len(budgets))],
        "differ": differ,
        "points": points,
        "contested": contested,
    }


def _pair(text: str) -> tuple[int, int]:
    """An argparse type: ``K:screen``, two integers >= 1."""
    k, _, s = text.partition(":")
    if not (k.isdigit() and s.isdigit() and int(k) >= 1 and int(s) >= 1):
        raise argparse.ArgumentTypeError(f"must be K:screen (integers >= 1), got {text!r}")
    return int(k), int(s)


def _pairs(text: str) -> list[tuple[int, int]]:
    """An argparse type: a comma list of ``K:screen``."""
    return [_pair(b) for b in text.split(",")]


def _choice(text: str) -> dict[str, str]:
    return dict(item.split("=") for item in text.split(","))


def _rate(goals: int, n: int) -> str:
    lo, hi = wilson(goals, n)
    return f"{goals / n:.3f} [{lo:.3f}, {hi:.3f}]"


def main(argv: list[str]) -> int:
    from sim_server.teams import load_team

    ap = ProgramParser(prog="hybrid-bench lookahead_budget", description=__doc__)
    ap.add_argument("--team", default="night1_colorblind1", help="built-in team or .toml")
    ap.add_argument("--seeds", type=positive(int), default=20, help="validation seeds per task")
    ap.add_argument("--seed0", type=int, default=SEED0, help="the first validation seed")
    ap.add_argument("--reference", type=_pair, default=(32, 4), help="K:screen")
    ap.add_argument("--budgets", type=_pairs, default="4:2,8:2,8:4,16:2,16:4", help="K:screen,...")
    ap.add_argument(
        "--holds", type=holds_arg, default=[0], help="comma list of continuations, in steps"
    )
    add_asking_rule(ap)
    ap.add_argument("--observe-detections", action="store_true", help="keep glances in progress")
    ap.add_argument(
        "--base", type=_choice, help="the per-task choice, task=driver,... (default: calibrate)"
    )
    args = ap.parse_args(argv)
    seeds = range(args.seed0, args.seed0 + args.seeds)
    if seeds.start not in VALIDATION_SEEDS or seeds[-1] not in VALIDATION_SEEDS:
        ap.error(f"seeds must be validation seeds ({VALIDATION_SEEDS.start}..)")
    holds = tuple(args.holds)
    if args.base is not None and set(args.base) != set(Scenario().tasks):
        ap.error(f"--base must give a driver for each of the tasks {Scenario().tasks}")
    kg = args.observe_detections

    def budget(k: int, s: int) -> LookaheadBudget:
        return LookaheadBudget(k, s, keep_glance=kg, holds=holds)

    ref = budget(*args.reference)
    budgets = [budget(*b) for b in args.budgets]
    if any(b.rollouts > ref.rollouts or b.screen > ref.screen for b in budgets):
        ap.error("every budget's K and screen must be at most the reference's")
    scenario, team = Scenario(), load_team(args.team)
    cal = range(*TASK_BEST_SEEDS)  # the suite's per-task choice
    t0 = time.perf_counter()
    base = args.base or task_best(
        {
            d: {t: solo_outcomes(scenario, team, d, t, cal) for t in scenario.tasks}
            for d in team.driver_names
        }
    )
    print(f"team {args.team}, base rule {base} ({time.perf_counter() - t0:.0f} s)", flush=True)
    rows = []
    t0 = time.perf_counter()
    for task in scenario.tasks:
        for seed in seeds:
            ep = Episode(scenario, team, task, seed, args.asking_rule, observe_detections=kg)
            rows.append((task, paired_episode(ep, base[task], ref, budgets)))
    n = len(rows)
    points = sum(r["points"] for _, r in rows)
    contested = sum(r["contested"] for _, r in rows)
    print(
        f"{n} episodes ({args.seeds} per task, seeds {seeds.start}..), rule {args.asking_rule}, "
        f"holds {list(holds)}, {points} points, {contested} contested by the reference's screen, "
        f"{time.perf_counter() - t0:.0f} s"
    )
    names = [f"K = {b.rollouts}, screen {b.screen}" for b in budgets]
    ref_goals = sum(r["ref"] == "goal" for _, r in rows)
    print(f"reference K = {ref.rollouts}, screen {ref.screen}: n_g {_rate(ref_goals, n)}")
    for i, name in enumerate(names):
        goals = sum(r["budgets"][i] == "goal" for _, r in rows)
        worse = sum(r["ref"] == "goal" and r["budgets"][i] != "goal" for _, r in rows)
        better = sum(r["ref"] != "goal" and r["budgets"][i] == "goal" for _, r in rows)
        differ = sum(r["differ"][i] for _, r in rows)
        by_task = ", ".join(
            f"{t} {sum(r['budgets'][i] == 'goal' for u, r in rows if u == t) / args.seeds:.2f}"
            for t in scenario.tasks
        )
        print(
            f"{name}: n_g {_rate(goals, n)} ({by_task}); vs reference: {better} episodes won, "
            f"{worse} lost; choice differs at {differ} of {points} points "
            f"({differ / max(contested, 1):.2f} per contested point)"
        )
    return 0
