"""Running one cell of an experiment as real processes: a `sim-server` (and, when managed, a
`manager-agent`) on a private loopback port and key prefix, stopped cleanly afterwards."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path

from protocol.process import PARENT_ENV


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def program(name: str) -> str:
    """A console script of this environment (beside the running interpreter)."""
    return str(Path(sys.executable).with_name(name))


def count_episodes(path: Path) -> int:
    """Finished episodes so far; aborted attempts are re-run, so they are not progress."""
    if not path.exists():
        return 0
    with open(path, encoding="utf-8") as f:
        return sum(
            1
            for line in f
            if line.startswith('{"type":"episode"') and '"outcome":"aborted"' not in line
        )


def stop(proc: subprocess.Popen, sig: int | None, timeout_s: float = 15.0) -> int:
    """Send ``sig`` (if any), wait up to ``timeout_s``, then kill: never wait for ever."""
    if sig is not None and proc.poll() is None:
        proc.send_signal(sig)
    try:
        return proc.wait(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        proc.kill()
        return proc.wait()


def run_cell(
    *,
    team: str,
    seeds: str,
    tasks: str,
    results: Path,
    manager: str | None = None,
    manager_config: Path | None = None,
    manager_seed: int = 0,
    solo: str | None = None,
    on_progress: Callable[[int], None] | None = None,
    extra_sim_args: Sequence[str] = (),
    quiet: bool = False,
) -> int:
    """Run ``sim-server`` over ``seeds`` x ``tasks`` into ``results`` (appended): solo when
    ``solo`` names a driver, else managed by a ``manager-agent`` started for the purpose.
    Returns the simulator's exit code; the manager is always stopped (SIGINT, then kill)."""
    port = free_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    prefix = f"cell{os.getpid()}p{port}"
    out = subprocess.DEVNULL if quiet else None
    sim_cmd = [
        program("sim-server"),
        "--team",
        team,
        "--seeds",
        seeds,
        "--tasks",
        tasks,
        "--results",
        str(results),
        *extra_sim_args,
    ]
    mgr = None
    if solo:
        sim_cmd += ["--solo", solo]
    else:
        mgr_cmd = [
            program("manager-agent"),
            "--manager",
            manager or "random",
            "--seed",
            str(manager_seed),
            "--prefix",
            prefix,
            "--listen",
            endpoint,
            "--manager-id",
            "cell-manager",
        ]
        if manager_config:
            mgr_cmd += ["--manager-config", str(manager_config)]
        env = {**os.environ, PARENT_ENV: str(os.getpid())}  # it stops if this process dies
        mgr = subprocess.Popen(mgr_cmd, stdout=out, stderr=out, env=env)
        sim_cmd += ["--prefix", prefix, "--connect", endpoint, "--sim-id", "cell-sim"]
    sim = subprocess.Popen(sim_cmd, stdout=out, stderr=out)
    try:
        done = count_episodes(results)
        while sim.poll() is None:
            time.sleep(0.2)
            if on_progress is not None:
                n = count_episodes(results)
                on_progress(n - done)
                done = n
        if on_progress is not None:
            on_progress(count_episodes(results) - done)
    except KeyboardInterrupt:
        if sim.poll() is None:  # a Ctrl-C at the terminal has reached it too: harmless
            sim.send_signal(signal.SIGINT)
        raise
    finally:
        code = stop(sim, None)  # it ends by itself, or on the SIGINT above
        if mgr is not None:
            stop(mgr, signal.SIGINT)
    return code
