"""``protocol.process.pid_alive``, which decides whether a helper's job still runs: a zombie
(a job killed a moment ago, not yet reaped by its own parent) is not alive, or a helper would
take it for a living ancestor and outlive the job (tests/process/test_process_orphans.py)."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

from protocol.process import pid_alive


def _state(pid: int) -> str:
    return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]


def test_a_running_process_is_alive_and_its_zombie_is_not() -> None:
    child = subprocess.Popen(
        [sys.executable, "-c", "import sys; sys.stdin.read()"], stdin=subprocess.PIPE
    )
    try:
        assert pid_alive(child.pid)
        assert child.stdin is not None
        child.stdin.close()  # it exits; not reaped until wait()
        deadline = time.monotonic() + 10
        while time.monotonic() < deadline and _state(child.pid) != "Z":
            time.sleep(0.01)
        assert _state(child.pid) == "Z"
        assert not pid_alive(child.pid)
    finally:
        child.wait()
    assert not pid_alive(child.pid)  # reaped: gone


def test_this_process_and_one_of_another_user_count_as_alive() -> None:
    assert pid_alive(os.getpid())
    assert pid_alive(1)  # init: kill(1, 0) may be refused, it still runs
