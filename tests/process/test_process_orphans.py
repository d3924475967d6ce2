"""A job's helper processes never outlive the job: killing ``hybrid-suite`` while a managed cell
runs (SIGTERM, or SIGKILL that nothing can catch) stops the ``sim-server`` and the
``manager-agent`` it started."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

BIN = Path(sys.executable).parent

SUITE = """
name = "orphans"
teams = ["night1_colorblind1"]
tasks = ["left"]
controls = ["random"]
test_seeds = [0, 400]
train_seed0 = 100_000
train_episodes = 30
training_seeds = [0]
oracle_budget = 100
"""


def _children(pid: int) -> dict[int, str]:
    """Every descendant of ``pid`` now: pid -> command line (read from /proc)."""
    parents: dict[int, int] = {}
    cmds: dict[int, str] = {}
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / "stat").read_text()
            cmds[int(entry.name)] = (entry / "cmdline").read_bytes().replace(b"\0", b" ").decode()
        except OSError:
            continue
        parents[int(entry.name)] = int(stat.rsplit(")", 1)[1].split()[1])
    found, frontier = {}, [pid]
    while frontier:
        p = frontier.pop()
        for child, parent in parents.items():
            if parent == p and child not in found:
                found[child] = cmds.get(child, "")
                frontier.append(child)
    return found


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    stat = Path(f"/proc/{pid}/stat")
    return stat.exists() and stat.read_text().rsplit(")", 1)[1].split()[0] != "Z"


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGKILL], ids=["term", "kill"])
def test_killing_the_suite_stops_its_simulator_and_manager(tmp_path: Path, sig: int) -> None:
    suite = tmp_path / "orphans.toml"
    suite.write_text(SUITE)
    proc = subprocess.Popen(
        [str(BIN / "hybrid-suite"), str(suite), "--out", str(tmp_path / "out")],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )
    helpers: dict[str, set[int]] = {}  # program -> the pids seen
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and len(helpers) < 2:
            for p, cmd in _children(proc.pid).items():
                for program in ("sim-server", "manager-agent"):
                    if program in cmd:
                        helpers.setdefault(program, set()).add(p)
            time.sleep(0.2)
        assert set(helpers) == {"sim-server", "manager-agent"}, f"the cell never started: {helpers}"
        proc.send_signal(sig)
        proc.wait(30)
        pids = set().union(*helpers.values())
        deadline = time.monotonic() + 20
        while time.monotonic() < deadline and any(_alive(p) for p in pids):
            time.sleep(0.2)
        alive = [program for program, found in helpers.items() if any(map(_alive, found))]
        assert not alive, f"outlived the suite: {alive}"
    finally:
        if proc.poll() is None:
            proc.kill()
        for p in set().union(*helpers.values(), _children(proc.pid)):
            if _alive(p):
                os.kill(p, signal.SIGKILL)
