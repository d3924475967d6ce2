"""SAC manager speed: decide() latency against a bare torch forward of the same actor, and the
wall time to train the distracted team's manager (blind human + error-free AI) to the target.

    hybrid-bench sac_latency [--decisions 20000] [--seed 0] [--eval-every 10]

Targets: decide() p50 <= 100 us; training to the target level <= 5 minutes.
The target level: greedy n_g on the held-out seeds not below the AI solo driver's by more than
5 points (the lower end of the paired exact 95 % interval, experiments.stats.mcnemar), checked every ``--eval-every`` learning episodes.
"""

from __future__ import annotations

import time

import torch

from benchmarks import quantile
from experiments.stats import mcnemar
from experiments.train_inprocess import (
    heldout_seeds,
    hello_for,
    manager_goals,
    solo_goals,
    to_event,
    train,
)
from manager_agent.managers.base import Decision
from manager_agent.policies.sac_manager import SACManager
from protocol.program import ProgramParser, positive
from sim_server.episodes import TASKS, Episode, Scenario
from sim_server.teams import load_team


def percentiles(samples_ns: list[int]) -> tuple[float, float]:
    """(p50, p99) in µs."""
    return quantile(samples_ns, 0.5) / 1e3, quantile(samples_ns, 0.99) / 1e3


def collect_events(team, scenario, n: int) -> list:
    """Real intervention events (AI solo episodes) to feed decide() with."""
    events, k = [], 0
    while len(events) < n:
        ep = Episode(scenario, team, TASKS[k % 3], 500_000 + k)
        point = ep.next_point()
        while not point.terminal:
            events.append(to_event(k, ep, point))
            ep.delegate("human")
            point = ep.next_point()
        k += 1
    return events[:n]


def latency(manager: SACManager, hello, events, greedy: bool) -> tuple[float, float]:
    manager.greedy = greedy
    decisions = [Decision(hello, e) for e in events]
    for d in decisions[:500]:  # warm-up
        manager.decide(d)
    times = []
    clock = time.perf_counter_ns
    for d in decisions:
        t0 = clock()
        manager.decide(d)
        times.append(clock() - t0)
    manager._open.clear()
    return percentiles(times)


def bare_forward(manager: SACManager, events) -> tuple[float, float]:
    actor = manager.nets.actor
    xs = [torch.tensor(e.obs, dtype=torch.float32) for e in events]
    times = []
    clock = time.perf_counter_ns
    with torch.inference_mode():
        for x in xs[:500]:
            actor(x)
        for x in xs:
            t0 = clock()
            actor(x)
            times.append(clock() - t0)
    return percentiles(times)


def main(argv: list[str]) -> int:
    ap = ProgramParser(prog="hybrid-bench sac_latency", description=__doc__)
    ap.add_argument("--decisions", type=positive(int), default=20_000, help="decide() calls timed")
    ap.add_argument("--seed", type=int, default=0, help="the manager's and the training's seed")
    ap.add_argument(
        "--eval-every", type=positive(int), default=10, help="learning episodes between checks"
    )
    ap.add_argument(
        "--max-learn", type=int, default=400, help="learning episodes at most (0: none)"
    )
    ap.add_argument(
        "--test-per-task", type=positive(int), default=50, help="held-out seeds per task"
    )
    args = ap.parse_args(argv)
    team, scenario = load_team("distracted_none"), Scenario()
    seeds = heldout_seeds(args.test_per_task)
    ai = solo_goals(team, scenario, "ai", seeds)
    hello = hello_for(team, scenario)

    manager = SACManager(seed=args.seed, solo_episodes=20, random_episodes=20)
    warm = 2 * 20 + 20
    reached: dict[str, float] = {}
    eval_s = 0.0

    def reached_target(m: SACManager) -> bool:
        nonlocal eval_s
        t = time.perf_counter()
        m.greedy = True
        mine = manager_goals(m, hello, team, scenario, seeds)
        m.greedy = False
        eval_s += time.perf_counter() - t
        p = mcnemar(mine, ai)
        lo, hi = p["diff_ci95"]
        if m.episodes_done > warm and lo >= -0.05:
            n_g, ai_n_g = sum(mine) / len(mine), sum(ai) / len(ai)
            reached.update(n_g=n_g, ai=ai_n_g, lo=lo, hi=hi, episodes=m.episodes_done)
            return True
        return False

    t0 = time.perf_counter()
    played = 0
    # warm-up phases, then learning in chunks of eval_every with an evaluation after each
    played += train(manager, team, scenario, warm)
    while played < warm + args.max_learn:
        played += train(manager, team, scenario, args.eval_every)
        if reached_target(manager):
            break
    wall = time.perf_counter() - t0

    events = collect_events(team, scenario, args.decisions)
    p50, p99 = latency(manager, hello, events, greedy=False)
    g50, g99 = latency(manager, hello, events, greedy=True)
    b50, b99 = bare_forward(manager, events)
    print(
        f"torch {torch.__version__}, threads {torch.get_num_threads()}, hidden {manager.cfg.hidden}"
    )
    print(f"decide() sampled: p50 {p50:.1f} us, p99 {p99:.1f} us  ({args.decisions} real events)")
    print(f"decide() greedy:  p50 {g50:.1f} us, p99 {g99:.1f} us")
    print(f"bare actor forward: p50 {b50:.1f} us, p99 {b99:.1f} us")
    if reached:
        print(
            f"training to target: {wall:.1f} s wall ({wall - eval_s:.1f} s without the "
            f"evaluations), {reached['episodes']} episodes; n_g {reached['n_g']:.3f} vs AI solo "
            f"{reached['ai']:.3f}, paired diff 95 % [{reached['lo']:+.3f}, {reached['hi']:+.3f}] "
            f"on {len(seeds)} held-out seeds"
        )
    else:
        print(f"target NOT reached in {played} episodes ({wall:.1f} s)")
    return 0 if reached else 1


if __name__ == "__main__":
    raise SystemExit(main([]))
