"""Headless in-process stepping of full episodes (three cars, perception, β), against bare Box2D
stepping the same three bodies in the same run.

    hybrid-bench sim_steps [--episodes 300] [--team night1_none]

Target: >= 10,000 simulated steps/s on one core.
"""

from __future__ import annotations

import time

from Box2D import b2World

from protocol.program import ProgramParser, positive
from sim_server.episodes import TASKS, Episode, Scenario
from sim_server.teams import load_team


def bare_box2d(steps: int) -> float:
    """Steps/s of Box2D alone: three sensor car bodies placed by SetTransform each step."""
    w = b2World(gravity=(0.0, 0.0), doSleep=False)
    bodies = []
    for i in range(3):
        b = w.CreateDynamicBody(position=(10.0 * i, 0.0), fixedRotation=True, allowSleep=False)
        b.CreatePolygonFixture(box=(2.25, 0.9), density=1.0, isSensor=True)
        bodies.append(b)
    t0 = time.perf_counter()
    for k in range(steps):
        for i, b in enumerate(bodies):
            b.transform = ((10.0 * i + 0.01 * k, 0.0), 0.0)
        w.Step(0.1, 1, 1)
        for c in w.contacts:
            _ = c.touching
    return steps / (time.perf_counter() - t0)


def episodes(team_name: str, n: int, driver_index: int = 0) -> tuple[float, float, int]:
    scenario = Scenario()
    team = load_team(team_name)
    name = team.driver_names[driver_index]
    steps = 0
    t0 = time.perf_counter()
    for k in range(n):
        ep = Episode(scenario, team, TASKS[k % 3], seed=10_000 + k)
        steps += ep.run(lambda _p: name).steps
    dt = time.perf_counter() - t0
    return steps / dt, n / dt, steps


def main(argv: list[str]) -> int:
    ap = ProgramParser(prog="hybrid-bench sim_steps", description=__doc__)
    ap.add_argument("--episodes", type=positive(int), default=300, help="episodes timed")
    ap.add_argument("--team", default="night1_none", help="built-in team or .toml")
    args = ap.parse_args(argv)
    episodes(args.team, 10)  # warm-up
    sps, eps, steps = episodes(args.team, args.episodes)
    bare = bare_box2d(max(steps, 20_000))
    print(f"episodes: {args.episodes} ({steps} steps), team {args.team}, solo human driver")
    print(f"simulator: {sps:,.0f} steps/s, {eps:,.1f} episodes/s")
    print(f"bare Box2D (3 bodies, same run): {bare:,.0f} steps/s")
    print(
        f"ratio simulator / bare Box2D: {sps / bare:.3f}  (target >= 10,000 steps/s: "
        f"{'met' if sps >= 10_000 else 'NOT met'})"
    )
    return 0
