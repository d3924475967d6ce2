"""Solo success rates of every built-in team's drivers, on calibration seeds only.

    python -m experiments.calibrate [--episodes 200] [--scenario FILE] [--out docs/calibration.md]
    python -m experiments.calibrate --teams night1_colorblind1 --lookahead-episodes 100
    python -m experiments.calibrate --teams my_team.toml,night1_none   # team files by path too

Rows are labelled by the team's name (the ``name`` in its file, else the file's stem).

Calibration seeds start at 900,000 and are never test seeds (the suite's test seeds are below
100,000). For mixed teams it also reports how often each driver reaches the goal where every
other fails, on the same seed: delegation can only beat them all where those sets are not empty.
That is necessary, not sufficient: which driver fails may be luck that no manager can see. The
second table is a check a manager can pass: the better driver *per task* (the task is in the
manager's observation) against the best single driver. Where it gains nothing, a manager must
find the complementarity within episodes, from what it observes. With ``--lookahead-episodes``
it also runs the lookahead (the causal bound: sim_server/references/lookahead.py) over the
per-task choice on the first of those seeds, for the mixed teams: what full knowledge of the
present adds to the task alone. A team meant to show delegation within the episode must show
a clear gain there before any manager is trained.
"""

from __future__ import annotations

import argparse
import logging
import shlex
import sys
import time
from pathlib import Path

from experiments.references import run_reference
from experiments.seeds import CALIBRATION_SEEDS
from experiments.stats import wilson
from protocol.program import (
    ProgramParser,
    add_common_options,
    count,
    positive,
    quiet_broken_pipe,
    setup_logging,
)
from sim_server.arguments import add_asking_rule, holds_arg
from sim_server.episodes import Episode, Scenario, load_scenario
from sim_server.references import LookaheadBudget
from sim_server.teams import Team, load_team, team_names

CALIBRATION_SEED0 = CALIBRATION_SEEDS.start  # experiments.seeds
log = logging.getLogger("experiments.calibrate")


def solo_outcomes(scenario, team, driver: str, task: str, seeds) -> list[bool]:
    return [
        Episode(scenario, team, task, s).run(lambda _p: driver).outcome == "goal" for s in seeds
    ]


def rate(outcomes: list[bool]) -> float:
    return sum(outcomes) / len(outcomes)


def task_best(res: dict[str, dict[str, list[bool]]]) -> dict[str, str]:
    """The per-task choice: for each task the driver with the higher n_g (ties: team order)."""
    tasks = list(next(iter(res.values())))
    return {t: max(res, key=lambda d, t=t: rate(res[d][t])) for t in tasks}


def per_task_check(team: str, res: dict[str, dict[str, list[bool]]]) -> str:
    """One table row: the best single driver's n_g over all tasks, and that of choosing the
    better driver for each task (what a manager gets from the task alone)."""
    tasks = list(next(iter(res.values())))
    single = {d: sum(rate(res[d][t]) for t in tasks) / len(tasks) for d in res}
    best = max(single, key=lambda d: single[d])
    picks = task_best(res)
    per_task = sum(rate(res[picks[t]][t]) for t in tasks) / len(tasks)
    choice = ", ".join(f"{t}: {picks[t]}" for t in tasks)
    return (
        f"| {team} | {best} {single[best]:.3f} | {per_task:.3f} ({choice}) | "
        f"{per_task - single[best]:+.3f} |"
    )


def lookahead_check(
    team: str,
    scenario,
    res: dict[str, dict[str, list[bool]]],
    n: int,
    budget: LookaheadBudget,
    asking_rule: str,
) -> str:
    """One table row: the lookahead over the per-task choice on the first ``n`` seeds."""
    picks = task_best(res)
    tasks = list(picks)
    jobs = [(t, s) for t in tasks for s in range(CALIBRATION_SEED0, CALIBRATION_SEED0 + n)]
    settings = {"base": picks, "asking_rule": asking_rule, **budget.settings()}
    records = list(run_reference("lookahead", team, scenario.config.to_mapping(), jobs, settings))
    goals = {
        t: [r["result"].outcome == "goal" for r in records if r["result"].task == t] for t in tasks
    }
    base = {t: res[picks[t]][t][:n] for t in tasks}
    look_all = [g for t in tasks for g in goals[t]]
    lo, hi = wilson(sum(look_all), len(look_all))
    per = " / ".join(f"{rate(goals[t]):.2f}" for t in tasks)
    base_all = rate([g for t in tasks for g in base[t]])
    decisions = sum(len(r["result"].decisions) for r in records) / len(records)
    return (
        f"| {team} | {asking_rule} | {base_all:.3f} | {rate(look_all):.3f} [{lo:.2f}, {hi:.2f}] "
        f"({per}) | {rate(look_all) - base_all:+.3f} | {decisions:.1f} |"
    )


def parser() -> argparse.ArgumentParser:
    ap = ProgramParser(prog="python -m experiments.calibrate", description=__doc__)
    add_common_options(ap)
    ap.add_argument(
        "--episodes", type=positive(int), default=200, help="seeds per team, driver and task"
    )
    ap.add_argument(
        "--teams",
        default=",".join(team_names()),
        metavar="TEAM[,TEAM...]",
        help="comma list of built-in team names or team .toml files (default: every built-in team)",
    )
    ap.add_argument(
        "--scenario",
        default=None,
        metavar="SCENARIO",
        help="built-in scenario name or TOML file (default: the paper's four-way)",
    )
    ap.add_argument(
        "--out", default=None, metavar="FILE", help="also write the tables to this Markdown file"
    )
    ap.add_argument(
        "--lookahead-episodes",
        type=count,
        default=0,
        help="per task: run the lookahead on the first N calibration seeds (mixed teams)",
    )
    ap.add_argument("--rollouts", type=positive(int), default=16, help="the lookahead's K")
    ap.add_argument(
        "--screen", type=positive(int), default=4, help="the lookahead's first rollouts"
    )
    add_asking_rule(ap)
    ap.add_argument(
        "--observe-detections",
        action="store_true",
        help="the lookahead knows the drivers' current detections (beyond the paper)",
    )
    ap.add_argument(
        "--holds",
        type=holds_arg,
        default="0",
        help="the lookahead's continuations, steps to keep the judged driver (e.g. 0,30)",
    )
    return ap


def load_teams(text: str) -> list[Team]:
    """The teams of ``--teams`` (names or files), every one loaded before anything runs."""
    return [load_team(t.strip()) for t in text.split(",") if t.strip()]


@quiet_broken_pipe
def main(argv: list[str] | None = None) -> int:
    ap = parser()
    args = ap.parse_args(argv)
    setup_logging(args)
    if not 0 <= args.lookahead_episodes <= args.episodes:
        ap.error("--lookahead-episodes must be in [0, --episodes]")
    if args.episodes > len(CALIBRATION_SEEDS):  # beyond them lie the validation seeds
        ap.error(f"--episodes must be <= {len(CALIBRATION_SEEDS)}, the calibration seeds")
    try:
        budget = LookaheadBudget(
            args.rollouts, args.screen, keep_glance=args.observe_detections, holds=args.holds
        )
        teams = load_teams(args.teams)
        if not teams:
            raise ValueError("--teams: no team given")
        scenario = Scenario(load_scenario(args.scenario))
        if args.out and not Path(args.out).parent.is_dir():
            raise ValueError(f"--out {args.out}: no folder {Path(args.out).parent}")
        if args.out and Path(args.out).is_dir():
            raise ValueError(f"--out {args.out} is a folder: name a file")
    except ValueError as exc:
        log.error("%s: %s", ap.prog, exc)
        return 2
    tasks = scenario.tasks
    seeds = range(CALIBRATION_SEED0, CALIBRATION_SEED0 + args.episodes)
    t0 = time.perf_counter()
    lines = [
        f"Solo n_g per task on {args.episodes} calibration seeds per cell "
        f"({CALIBRATION_SEED0}..{CALIBRATION_SEED0 + args.episodes - 1}); 95 % Wilson intervals. "
        "'only' = share of seeds where this driver reaches the goal and every other driver fails.",
        "",
        "| team | driver | context | "
        + " | ".join(tasks)
        + f" | only ({'/'.join(t[0].upper() for t in tasks)}) |",
        "|---|---|---|" + "---|" * len(tasks) + "---|",
    ]
    per_task_rows, lookahead_rows = [], []
    for team in teams:
        name = team.name  # a row names the team, not the file it came from
        res = {
            d: {t: solo_outcomes(scenario, team, d, t, seeds) for t in tasks}
            for d in team.driver_names
        }
        for d in team.driver_names:
            others = [o for o in team.driver_names if o != d]
            cells, only = [], []
            for t in tasks:
                k, n = sum(res[d][t]), len(res[d][t])
                lo, hi = wilson(k, n)
                cells.append(f"{k / n:.2f} [{lo:.2f}, {hi:.2f}]")
                alone = [
                    mine and not any(res[o][t][i] for o in others)
                    for i, mine in enumerate(res[d][t])
                ]
                only.append(sum(alone) / n)
            ctx = team.drivers[team.index(d)].context
            params = ", ".join(f"{k}={v}" for k, v in ctx.to_spec().items() if k != "kind")
            lines.append(
                f"| {name} | {d} | {ctx.kind} ({params}) | "
                + " | ".join(cells)
                + " | "
                + "/".join(f"{x:.2f}" for x in only)
                + " |"
            )
        per_task_rows.append(per_task_check(name, res))
        if args.lookahead_episodes and all(d.context.kind != "none" for d in team.drivers):
            lookahead_rows.append(
                lookahead_check(
                    name, scenario, res, args.lookahead_episodes, budget, args.asking_rule
                )
            )
    lines += [
        "",
        "The better driver per task against the best single driver (n_g over all tasks):",
        "",
        "| team | best single driver | the better driver per task | gain |",
        "|---|---|---|---|",
        *per_task_rows,
    ]
    if lookahead_rows:
        lines += [
            "",
            f"The lookahead over the per-task choice (its base rule), on the first "
            f"{args.lookahead_episodes} of those seeds per task (K = {args.rollouts}, screen "
            f"{args.screen}); decisions per episode under the asking rule:",
            "",
            "| team | asking rule | per-task choice | lookahead (per task) | gain | decisions/ep |",
            "|---|---|---|---|---|---|",
            *lookahead_rows,
        ]
    lines.append("")
    typed = sys.argv[1:] if argv is None else argv
    command = shlex.join(["python", "-m", "experiments.calibrate", *typed])
    lines.append(f"Measured in {time.perf_counter() - t0:.0f} s with `{command}`.")
    text = "\n".join(lines)
    print(text)
    if args.out:
        with open(args.out, "w", encoding="utf-8") as f:
            f.write(text + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
