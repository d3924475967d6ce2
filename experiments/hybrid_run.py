"""`hybrid-run`: start a simulator and a manager as processes, run episodes over Zenoh (peer mode
on loopback, no router), show progress, print n_g and interventions, stop both cleanly.

    hybrid-run                                   # the default: a random manager, 10 seeds x 3 tasks
    hybrid-run --team night1_colorblind1 --manager always-ai --seeds 0:100
    hybrid-run --scenario t_junction --manager sac        # another map (docs/simulator.md)
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from tqdm import tqdm

from experiments.processes import run_cell
from experiments.stats import format_summary, summarize
from protocol.process import StopSignals


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="hybrid-run", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--team", default="night1_colorblind1")
    ap.add_argument("--manager", default="random")
    ap.add_argument("--manager-config", default=None)
    ap.add_argument("--seeds", default="0:10")
    ap.add_argument(
        "--scenario", default=None, metavar="SCENARIO", help="built-in scenario name or TOML file"
    )
    ap.add_argument("--tasks", default=None, help="comma list (default: the map's tasks)")
    ap.add_argument("--seed", type=int, default=0, help="the manager's seed")
    ap.add_argument("--results", default=None, help="default: results/run-<time>.jsonl")
    args = ap.parse_args(argv)

    # Only to check the arguments and count episodes; no Zenoh here.
    from sim_server.cli import check_tasks, parse_seeds, parse_tasks
    from sim_server.episodes import Scenario, load_scenario

    try:
        scenario = Scenario(load_scenario(args.scenario))
        tasks = check_tasks(parse_tasks(args.tasks) if args.tasks else None, scenario)
        total = len(parse_seeds(args.seeds)) * len(tasks)
    except (ValueError, argparse.ArgumentTypeError) as exc:
        print(f"hybrid-run: {exc}", file=sys.stderr)
        return 2
    results = Path(args.results or f"results/run-{time.strftime('%Y%m%d-%H%M%S')}.jsonl")
    results.parent.mkdir(parents=True, exist_ok=True)
    results.unlink(missing_ok=True)
    signals = StopSignals().arm()
    interrupted = False
    sim_code = 1
    try:
        with tqdm(total=total, desc=f"{args.team} / {args.manager}", unit="ep") as bar:
            sim_code = run_cell(
                team=args.team,
                seeds=args.seeds,
                tasks=",".join(tasks),
                results=results,
                manager=args.manager,
                manager_config=Path(args.manager_config) if args.manager_config else None,
                manager_seed=args.seed,
                on_progress=bar.update,
                extra_sim_args=["--scenario", args.scenario] if args.scenario else (),
            )
    except KeyboardInterrupt:
        interrupted = True
    finally:
        signals.disarm()
    if not results.exists():
        print(f"hybrid-run: no results (sim-server exit code {sim_code})", file=sys.stderr)
        return 1
    from sim_server.results import read_results

    _, episodes = read_results(results)
    print(f"\nteam {args.team}, manager {args.manager}: {len(episodes)} episodes -> {results}")
    print(format_summary(summarize(episodes)))
    return 130 if interrupted else sim_code


if __name__ == "__main__":
    raise SystemExit(main())
