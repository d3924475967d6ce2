"""`hybrid-run`: start a simulator and a manager as processes, run episodes over Zenoh (peer mode
on loopback, no router), show progress, print n_g and interventions, stop both cleanly.

    hybrid-run                                   # the default: a random manager, 10 seeds x 3 tasks
    hybrid-run --team night1_colorblind1 --manager always-ai --seeds 0:100
    hybrid-run --scenario t_junction --manager sac        # another map (docs/simulator.md)
    hybrid-run --list-teams                               # also --list-scenarios, --list-managers

The results file is appended to, never replaced: a file that holds earlier runs keeps them
(each run starts with its own header line), and the summary counts this run's episodes only.
The children's messages are printed above the progress bar (-q hides them); a manager that
exits before the simulator is done stops the run at once, with the manager's own reason.
"""

from __future__ import annotations

import argparse
import logging
import time
import tomllib
from pathlib import Path

from tqdm import tqdm

from experiments.processes import ManagerExited, TqdmLogHandler, run_cell
from manager_agent.cli import add_manager_options, check_manager_name
from manager_agent.managers.loading import manager_kwargs
from protocol.process import StopSignals
from protocol.program import (
    ProgramParser,
    add_common_options,
    count,
    positive,
    quiet_broken_pipe,
    setup_logging,
)
from sim_server.arguments import add_scenario_options, check_tasks, parse_seeds, parse_tasks

log = logging.getLogger("experiments.hybrid_run")
children = logging.getLogger("experiments.hybrid_run.children")


def seeds_arg(text: str) -> str:
    """An argparse type: seeds as sim-server takes them, checked here, passed on as written."""
    parse_seeds(text)
    return text


def parser() -> argparse.ArgumentParser:
    ap = ProgramParser(prog="hybrid-run", description=__doc__)
    add_common_options(ap)
    add_scenario_options(ap)
    add_manager_options(ap)
    ap.add_argument("--seeds", type=seeds_arg, default="0:10", help="A:B (A..B-1) or a comma list")
    ap.add_argument(
        "--tasks", type=parse_tasks, default=None, help="comma list (default: the map's tasks)"
    )
    ap.add_argument("--seed", type=count, default=0, help="the manager's seed")
    ap.add_argument(
        "--reply-timeout",
        type=positive(float),
        default=30.0,
        metavar="S",
        help="s the simulator waits for a delegation (sim-server's own default, 2 s, is for a "
        "manager already running: a learning manager's first decision may take longer)",
    )
    ap.add_argument(
        "--results",
        type=Path,
        default=None,
        metavar="FILE",
        help="JSON Lines results file, appended to (default: results/run-<time>.jsonl)",
    )
    return ap


def episodes_in(path: Path) -> int:
    """Episode lines a results file holds already (0 when there is none); ValueError when the
    path is not a results file, so that a run never appends to something else."""
    from sim_server.results import ResultsError, check_results_file, read_results

    try:
        check_results_file(path)
    except ResultsError as exc:
        raise ValueError(f"--results {exc}") from None
    return len(read_results(path)[1]) if path.is_file() else 0


def check(args: argparse.Namespace) -> list[str]:
    """Everything that can be wrong before a process starts, as a ValueError in one line;
    the tasks to run."""
    from sim_server.episodes import Scenario, load_scenario
    from sim_server.teams import load_team

    team = load_team(args.team)
    scenario = Scenario(load_scenario(args.scenario))
    tasks = check_tasks(args.tasks, scenario)
    check_manager_name(args.manager, team.driver_names)
    try:  # read as manager-agent will read it
        manager_kwargs(args.seed, args.manager_config)
    except OSError as exc:
        raise ValueError(f"--manager-config {args.manager_config}: {exc.strerror}") from None
    except UnicodeDecodeError as exc:
        raise ValueError(
            f"--manager-config {args.manager_config}: not UTF-8 ({exc.reason})"
        ) from None
    except tomllib.TOMLDecodeError as exc:
        raise ValueError(f"--manager-config {args.manager_config}: not valid TOML: {exc}") from None
    return tasks


@quiet_broken_pipe
def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)
    setup_logging(args, TqdmLogHandler())
    try:
        tasks = check(args)
        results = args.results or Path(f"results/run-{time.strftime('%Y%m%d-%H%M%S')}.jsonl")
        before = episodes_in(results)
        results.parent.mkdir(parents=True, exist_ok=True)
    except ValueError as exc:
        log.error("hybrid-run: %s", exc)
        return 2
    except OSError as exc:
        log.error("hybrid-run: --results %s: %s", results, exc.strerror)
        return 2
    if before:
        log.info("hybrid-run: appending to %s, which holds %d earlier episodes", results, before)
    total = len(parse_seeds(args.seeds)) * len(tasks)
    signals = StopSignals().arm()
    interrupted = False
    sim_code = 1
    try:
        # The bar only on a terminal (a log file gets the messages alone), and not with -q.
        bar_off = True if args.quiet else None
        desc = f"{args.team} / {args.manager}"
        with tqdm(total=total, desc=desc, unit="ep", disable=bar_off) as bar:
            sim_code = run_cell(
                team=args.team,
                seeds=args.seeds,
                tasks=",".join(tasks),
                results=results,
                manager=args.manager,
                manager_config=Path(args.manager_config) if args.manager_config else None,
                manager_seed=args.seed,
                on_progress=bar.update,
                extra_sim_args=[
                    "--reply-timeout",
                    str(args.reply_timeout),
                    *(["--scenario", args.scenario] if args.scenario else []),
                ],
                on_output=children.info,
                fail_fast=True,
            )
    except ManagerExited as exc:
        log.error("hybrid-run: %s", exc)
        return 2 if exc.code == 2 else 1
    except KeyboardInterrupt:
        interrupted = True
    finally:
        signals.disarm()
    return summarise(args, results, before, 130 if interrupted else sim_code)


def summarise(args: argparse.Namespace, results: Path, before: int, code: int) -> int:
    """Print this run's table (stdout) and return ``code``; a run without a single episode
    prints one line instead of an empty table."""
    from experiments.stats import format_summary, summarize  # scipy: only for the table
    from sim_server.results import read_results

    episodes = read_results(results)[1][before:] if results.is_file() else []
    if not episodes:
        log.error("hybrid-run: no episodes were recorded (sim-server exit code %d)", code)
        return code or 1
    aborted = sum(e["outcome"] == "aborted" for e in episodes)  # attempts, run again
    again = f" (and {aborted} aborted attempts)" if aborted else ""
    what = f"{len(episodes) - aborted} episodes{again}"
    print(f"\nteam {args.team}, manager {args.manager}: {what} -> {results}")
    print(format_summary(summarize(episodes)))
    return code


if __name__ == "__main__":
    raise SystemExit(main())
