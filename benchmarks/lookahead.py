"""The lookahead's cost: episodes under it against solo episodes of the same seeds, in the same
run, on one core; and the wall time it projects for a suite cell on every core.

    hybrid-bench lookahead [--team night1_colorblind1] [--seeds 20] [--rollouts 16]
                           [--screen 4] [--holds 0] [--asking-rule every_step]

Target: the suite's lookahead cell <= 10 min per team at 250 seeds per task on 2 cores. The
projection assumes the episodes spread evenly over the cores (they do: each is independent),
and is made from this process's CPU time, which other jobs on the machine inflate far less
than the wall time (both are printed); run two code versions one after the other, several
rounds, to compare them.
"""

from __future__ import annotations

import time

from experiments.references import default_workers
from protocol.program import ProgramParser, positive
from sim_server.arguments import add_asking_rule, holds_arg
from sim_server.episodes import Episode, Scenario
from sim_server.references import LookaheadBudget, lookahead
from sim_server.teams import load_team

SEED0 = 720_000  # inside the training range (experiments.seeds): no test, validation or calibration seed


def main(argv: list[str]) -> int:
    ap = ProgramParser(prog="hybrid-bench lookahead", description=__doc__)
    ap.add_argument("--team", default="night1_colorblind1", help="built-in team or .toml")
    ap.add_argument("--seeds", type=positive(int), default=20, help="seeds per task")
    ap.add_argument(
        "--rollouts", type=positive(int), default=16, help="K paired rollouts per driver"
    )
    ap.add_argument("--screen", type=positive(int), default=4, help="rollouts first at every point")
    ap.add_argument(
        "--holds", type=holds_arg, default=[0], help="comma list of continuations, in steps"
    )
    add_asking_rule(ap)
    args = ap.parse_args(argv)
    scenario, team = Scenario(), load_team(args.team)
    holds = tuple(args.holds)
    budget = LookaheadBudget(args.rollouts, args.screen, holds=holds)
    jobs = [(t, s) for t in scenario.tasks for s in range(SEED0, SEED0 + args.seeds)]
    base = team.driver_names[0]

    c0, t0 = time.process_time(), time.perf_counter()
    for task, seed in jobs:
        Episode(scenario, team, task, seed, args.asking_rule).run(lambda _p: base)
    c_solo, t_solo = time.process_time() - c0, time.perf_counter() - t0
    c0, t0 = time.process_time(), time.perf_counter()
    rollouts = contested = points = 0
    for task, seed in jobs:
        res = lookahead(Episode(scenario, team, task, seed, args.asking_rule), base, budget)
        rollouts, contested = rollouts + res.rollouts, contested + res.contested
        points += len(res.result.decisions)
    c_look, t_look = time.process_time() - c0, time.perf_counter() - t0
    n = len(jobs)
    cores = default_workers()
    cell_min = c_look / n * 250 * len(scenario.tasks) / cores / 60
    print(
        f"team {args.team}, {n} episodes ({args.seeds} per task), rule {args.asking_rule}, "
        f"K = {args.rollouts}, screen {args.screen}, holds {list(holds)}, base {base}"
    )
    print(f"solo episode:      {c_solo / n * 1e3:8.1f} ms CPU ({t_solo / n * 1e3:.1f} ms wall)")
    print(
        f"lookahead episode: {c_look / n * 1e3:8.1f} ms CPU ({t_look / n * 1e3:.1f} ms wall; "
        f"{rollouts / n:.0f} rollouts, {points / n:.1f} decisions, "
        f"{contested / n:.2f} contested per episode)"
    )
    print(f"ratio lookahead / solo: {c_look / c_solo:.0f}x CPU")
    print(f"projected suite cell (250 seeds per task, {cores} cores, CPU): {cell_min:.1f} min")
    return 0
