"""Headless in-process stepping of full episodes (three cars, perception, β), against bare Box2D
stepping the same three bodies in the same run.

    hybrid-bench sim_steps [--episodes 300] [--team night1_none] [--rounds 3]

Each round times the episodes, then bare Box2D for as many steps, so that the two share the
machine's conditions; the ratio of each round is reported with the min / median / max over the
rounds (the machine is shared: the ratio is the figure to compare). Process CPU time is shown
beside the wall clock, since other jobs' load inflates the latter.

Target: >= 50,000 simulated steps/s on a quiet core, which is a ratio of about 0.15 to bare
Box2D (337,000 steps/s on a quiet core; docs/benchmarks.md).
"""

from __future__ import annotations

import statistics
import time

from Box2D import b2World

from protocol.program import ProgramParser, positive
from sim_server.episodes import TASKS, Episode, Scenario
from sim_server.teams import load_team

TARGET_STEPS_PER_S = 50_000
TARGET_RATIO = 0.15  # TARGET_STEPS_PER_S over bare Box2D's 337,000 steps/s on a quiet core


def bare_box2d(steps: int) -> tuple[float, float]:
    """Steps/s of Box2D alone (wall, CPU): three sensor car bodies placed by SetTransform."""
    w = b2World(gravity=(0.0, 0.0), doSleep=False)
    bodies = []
    for i in range(3):
        b = w.CreateDynamicBody(position=(10.0 * i, 0.0), fixedRotation=True, allowSleep=False)
        b.CreatePolygonFixture(box=(2.25, 0.9), density=1.0, isSensor=True)
        bodies.append(b)
    t0, c0 = time.perf_counter(), time.process_time()
    for k in range(steps):
        for i, b in enumerate(bodies):
            b.transform = ((10.0 * i + 0.01 * k, 0.0), 0.0)
        w.Step(0.1, 1, 1)
        for c in w.contacts:
            _ = c.touching
    return steps / (time.perf_counter() - t0), steps / max(time.process_time() - c0, 1e-9)


def episodes(
    team_name: str, n: int, driver_index: int = 0, first: int = 0
) -> tuple[float, float, int, float]:
    """(steps/s, episodes/s, steps, CPU steps/s) of ``n`` solo episodes from seed 10,000 +
    ``first`` (the tasks in turn)."""
    scenario = Scenario()
    team = load_team(team_name)
    name = team.driver_names[driver_index]
    steps = 0
    t0, c0 = time.perf_counter(), time.process_time()
    for k in range(first, first + n):
        ep = Episode(scenario, team, TASKS[k % 3], seed=10_000 + k)
        steps += ep.run(lambda _p: name).steps
    dt, dc = time.perf_counter() - t0, max(time.process_time() - c0, 1e-9)
    return steps / dt, n / dt, steps, steps / dc


def _spread(values: list[float], fmt: str) -> str:
    return "min {} / median {} / max {}".format(
        *(format(v, fmt) for v in (min(values), statistics.median(values), max(values)))
    )


def main(argv: list[str]) -> int:
    ap = ProgramParser(prog="hybrid-bench sim_steps", description=__doc__)
    ap.add_argument("--episodes", type=positive(int), default=300, help="episodes timed per round")
    ap.add_argument("--team", default="night1_none", help="built-in team or .toml")
    ap.add_argument("--rounds", type=positive(int), default=3, help="rounds of (episodes, bare)")
    args = ap.parse_args(argv)
    episodes(args.team, 10)  # warm-up
    rows = []
    for _ in range(args.rounds):
        sps, eps, steps, cpu = episodes(args.team, args.episodes)
        bare, bare_cpu = bare_box2d(max(steps, 20_000))
        rows.append((sps, eps, steps, cpu, bare, bare_cpu))
    sps, eps, steps, cpu, bare, bare_cpu = rows[-1]
    ratios = [r[0] / r[4] for r in rows]
    cpu_ratios = [r[3] / r[5] for r in rows]
    print(
        f"episodes: {args.episodes} ({steps} steps) x {args.rounds} rounds, team {args.team}, "
        "solo human driver"
    )
    print(
        f"simulator: {_spread([r[0] for r in rows], ',.0f')} steps/s "
        f"({eps:,.1f} episodes/s in the last round); CPU time: "
        f"{_spread([r[3] for r in rows], ',.0f')} steps/s"
    )
    print(f"bare Box2D (3 bodies, same rounds): {_spread([r[4] for r in rows], ',.0f')} steps/s")
    print(
        f"ratio simulator / bare Box2D: {_spread(ratios, '.3f')} (CPU time: "
        f"{_spread(cpu_ratios, '.3f')})"
    )
    best = max(r[0] for r in rows)
    ratio = statistics.median(ratios)
    print(
        f"target >= {TARGET_STEPS_PER_S:,} steps/s on a quiet core (ratio >= {TARGET_RATIO}): "
        f"{'met' if best >= TARGET_STEPS_PER_S else 'NOT met'} in steps/s here, "
        f"{'met' if ratio >= TARGET_RATIO else 'NOT met'} by the median ratio"
    )
    return 0
