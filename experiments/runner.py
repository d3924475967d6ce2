"""`hybrid-run`: start a simulator and a manager as processes, run episodes over Zenoh (peer mode
on loopback, no router), show progress, print n_g and interventions, stop both cleanly.

    hybrid-run                                   # the default: a random manager, 10 seeds x 3 tasks
    hybrid-run --team night1_colorblind1 --manager always-ai --seeds 0:100
"""

from __future__ import annotations

import argparse
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

from tqdm import tqdm

from experiments.stats import format_summary, summarize


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _bin(name: str) -> str:
    return str(Path(sys.executable).with_name(name))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="hybrid-run", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--team", default="night1_colorblind1")
    ap.add_argument("--manager", default="random")
    ap.add_argument("--manager-config", default=None)
    ap.add_argument("--seeds", default="0:10")
    ap.add_argument("--tasks", default="left,right,straight")
    ap.add_argument("--seed", type=int, default=0, help="the manager's seed")
    ap.add_argument("--results", default=None, help="default: results/run-<time>.jsonl")
    ap.add_argument("--port", type=int, default=0, help="loopback port (default: a free one)")
    args = ap.parse_args(argv)

    port = args.port or free_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    prefix = f"run{os.getpid()}"
    results = Path(args.results or f"results/run-{time.strftime('%Y%m%d-%H%M%S')}.jsonl")
    if results.exists():
        results.unlink()
    from sim_server.cli import parse_seeds, parse_tasks  # only for counting, no Zenoh here

    total = len(parse_seeds(args.seeds)) * len(parse_tasks(args.tasks))
    manager_cmd = [
        _bin("manager-agent"),
        "--manager",
        args.manager,
        "--seed",
        str(args.seed),
        "--prefix",
        prefix,
        "--listen",
        endpoint,
        "--manager-id",
        "runner-manager",
    ]
    if args.manager_config:
        manager_cmd += ["--manager-config", args.manager_config]
    sim_cmd = [
        _bin("sim-server"),
        "--team",
        args.team,
        "--seeds",
        args.seeds,
        "--tasks",
        args.tasks,
        "--results",
        str(results),
        "--prefix",
        prefix,
        "--connect",
        endpoint,
        "--sim-id",
        "runner-sim",
    ]
    # Ctrl-C / SIGTERM stop the run through KeyboardInterrupt, once: installed explicitly (a
    # SIGINT inherited as ignored would otherwise leave nothing able to stop the run), and
    # ignored once the cleanup below has started, so that it always reaps both children.
    stopping = False

    def on_stop(_signum, _frame):
        nonlocal stopping
        if not stopping:
            stopping = True
            raise KeyboardInterrupt

    signal.signal(signal.SIGINT, on_stop)
    signal.signal(signal.SIGTERM, on_stop)
    manager = subprocess.Popen(manager_cmd)
    sim = subprocess.Popen(sim_cmd)
    interrupted = False
    try:
        with tqdm(total=total, desc=f"{args.team} / {args.manager}", unit="ep") as bar:
            done = 0
            while sim.poll() is None:
                time.sleep(0.2)
                n = _count_episodes(results)
                bar.update(n - done)
                done = n
            bar.update(_count_episodes(results) - done)
    except KeyboardInterrupt:
        interrupted = True
        if sim.poll() is None:  # a Ctrl-C at the terminal has reached it too: harmless
            sim.send_signal(signal.SIGINT)
    finally:
        stopping = True
        # Ignored at the OS level from here, through the interpreter's exit: Python restores
        # the default SIGINT action while it finalizes, and a late Ctrl-C would kill it there.
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
        sim_code = _stop(sim, None)  # it ends by itself, or on the SIGINT above
        _stop(manager, signal.SIGINT)
    if not results.exists():
        print(f"hybrid-run: no results (sim-server exit code {sim_code})", file=sys.stderr)
        return 1
    from sim_server.results import read_results

    _, episodes = read_results(results)
    print(f"\nteam {args.team}, manager {args.manager}: {len(episodes)} episodes -> {results}")
    print(format_summary(summarize(episodes)))
    return 130 if interrupted else sim_code


def _stop(proc: subprocess.Popen, sig: int | None, timeout_s: float = 15.0) -> int:
    """Send ``sig`` (if any), wait up to ``timeout_s``, then kill: never wait for ever."""
    if sig is not None and proc.poll() is None:
        proc.send_signal(sig)
    try:
        return proc.wait(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        proc.kill()
        return proc.wait()


def _count_episodes(path: Path) -> int:
    """Finished episodes so far; aborted attempts are re-run, so they are not progress."""
    if not path.exists():
        return 0
    with open(path, encoding="utf-8") as f:
        return sum(
            1
            for line in f
            if line.startswith('{"type":"episode"') and '"outcome":"aborted"' not in line
        )


if __name__ == "__main__":
    raise SystemExit(main())
