"""Solo success rates of every built-in team's drivers, on calibration seeds only.

    python -m experiments.calibrate [--episodes 200] [--scenario FILE] [--out docs/calibration.md]

Calibration seeds start at 900,000 and are never test seeds (the suite's test seeds are below
100,000). For mixed teams it also reports how often each driver reaches the goal where every
other fails, on the same seed: delegation can only beat them all where those sets are not empty.
That is necessary, not sufficient: which driver fails may be luck that no manager can see. The
second table is a check a manager can pass: the better driver *per task* (the task is in the
manager's observation) against the best single driver. Where it gains nothing, a manager must
find the complementarity within episodes, from what it observes.
"""

from __future__ import annotations

import argparse
import time

from experiments.stats import wilson
from sim_server.episodes import Episode, Scenario, load_scenario
from sim_server.teams import load_team, team_names

CALIBRATION_SEED0 = 900_000


def solo_outcomes(scenario, team, driver: str, task: str, seeds) -> list[bool]:
    return [
        Episode(scenario, team, task, s).run(lambda _p: driver).outcome == "goal" for s in seeds
    ]


def per_task_check(team: str, res: dict[str, dict[str, list[bool]]]) -> str:
    """One table row: the best single driver's n_g over all tasks, and that of choosing the
    better driver for each task (what a manager gets from the task alone)."""

    def rate(outcomes: list[bool]) -> float:
        return sum(outcomes) / len(outcomes)

    tasks = list(next(iter(res.values())))
    single = {d: sum(rate(res[d][t]) for t in tasks) / len(tasks) for d in res}
    best = max(single, key=lambda d: single[d])
    picks = {t: max(res, key=lambda d, t=t: rate(res[d][t])) for t in tasks}
    per_task = sum(rate(res[picks[t]][t]) for t in tasks) / len(tasks)
    choice = ", ".join(f"{t}: {picks[t]}" for t in tasks)
    return (
        f"| {team} | {best} {single[best]:.3f} | {per_task:.3f} ({choice}) | "
        f"{per_task - single[best]:+.3f} |"
    )


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--episodes", type=int, default=200, help="per team, driver and task")
    ap.add_argument("--teams", default=",".join(team_names()))
    ap.add_argument(
        "--scenario", default=None, metavar="SCENARIO", help="built-in scenario name or TOML file"
    )
    ap.add_argument("--out", default=None)
    args = ap.parse_args(argv)
    scenario = Scenario(load_scenario(args.scenario))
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
    per_task_rows = []
    for name in args.teams.split(","):
        team = load_team(name)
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
    lines += [
        "",
        "The better driver per task against the best single driver (n_g over all tasks):",
        "",
        "| team | best single driver | the better driver per task | gain |",
        "|---|---|---|---|",
        *per_task_rows,
    ]
    lines.append("")
    lines.append(
        f"Measured in {time.perf_counter() - t0:.0f} s with `python -m experiments.calibrate "
        f"--episodes {args.episodes}"
        + (f" --scenario {args.scenario}" if args.scenario else "")
        + "`."
    )
    text = "\n".join(lines)
    print(text)
    if args.out:
        with open(args.out, "w", encoding="utf-8") as f:
            f.write(text + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
