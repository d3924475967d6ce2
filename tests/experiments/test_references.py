"""The in-process references over many episodes: the same records on one core or several, in
the order asked, and no worker left running when the caller is killed."""

from __future__ import annotations

import multiprocessing
import os
import signal
import subprocess
import sys
import time

from experiments.references import run_reference
from sim_server.episodes import ScenarioConfig

JOBS = [("left", 730_000), ("straight", 730_001), ("left", 730_002), ("right", 730_003)]
SETTINGS = {"base": "ai", "rollouts": 2, "screen": 1}


def test_the_same_records_in_the_same_order_on_one_core_or_two():
    scenario = ScenarioConfig().to_mapping()
    one = list(run_reference("lookahead", "night1_colorblind1", scenario, JOBS, SETTINGS, 1))
    two = list(run_reference("lookahead", "night1_colorblind1", scenario, JOBS, SETTINGS, 2))
    assert [(r["result"].task, r["result"].seed) for r in two] == JOBS
    assert [r["result"] for r in one] == [r["result"] for r in two]
    orc = list(run_reference("oracle", "night1_colorblind1", scenario, JOBS[:2], {"budget": 50}, 2))
    assert [(r["task"], r["seed"]) for r in orc] == JOBS[:2]


def test_an_isolated_reference_runs_even_one_worker_in_a_process_of_its_own():
    """The suite runs reference cells in threads: in the suite's own process two of them
    would share one GIL, and so one core."""
    scenario = ScenarioConfig().to_mapping()
    children = []
    records = run_reference(
        "lookahead", "night1_colorblind1", scenario, JOBS[:2], SETTINGS, 1, isolated=True
    )
    for rec in records:
        children.append(len(multiprocessing.active_children()))
        assert rec["result"].seed in (730_000, 730_001)
    assert children and min(children) >= 1
    assert multiprocessing.active_children() == []  # the worker is gone with the pool


def _workers_of(pid: int) -> list[int]:
    out = subprocess.run(["ps", "-eo", "pid,ppid"], capture_output=True, text=True).stdout
    return [int(a) for a, b in (line.split() for line in out.splitlines()[1:]) if int(b) == pid]


def test_workers_exit_when_their_caller_is_killed():
    code = (
        "from experiments.references import run_reference\n"
        "from sim_server.episodes import ScenarioConfig\n"
        "jobs = [('left', 740_000 + k) for k in range(200)]\n"
        "s = {'base': 'ai', 'rollouts': 16, 'screen': 16}\n"
        "if __name__ == '__main__':\n"
        "    for _ in run_reference('lookahead', 'night1_colorblind1',"
        " ScenarioConfig().to_mapping(), jobs, s, 2):\n"
        "        pass\n"
    )
    parent = subprocess.Popen([sys.executable, "-c", code])
    try:
        deadline = time.monotonic() + 60
        while len(_workers_of(parent.pid)) < 3 and time.monotonic() < deadline:
            time.sleep(0.2)  # the resource tracker and two workers
        workers = _workers_of(parent.pid)
        assert len(workers) >= 2
    finally:
        parent.send_signal(signal.SIGKILL)
        parent.wait()
    deadline = time.monotonic() + 10
    while time.monotonic() < deadline and any(_alive(w) for w in workers):
        time.sleep(0.2)
    assert not any(_alive(w) for w in workers), "a pool worker outlived its caller"


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    out = subprocess.run(["ps", "-o", "stat=", "-p", str(pid)], capture_output=True, text=True)
    return bool(out.stdout.strip()) and not out.stdout.strip().startswith("Z")
