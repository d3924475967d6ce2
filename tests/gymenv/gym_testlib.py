"""Helpers of tests/gymenv: real ``sim-server`` / ``manager-agent`` processes on a private network.

Each process gets this test's own key prefix and a fresh loopback port (multicast scouting is
off, the programs' default), so nothing here hears another test or a stray experiment. Output
goes to files (a chatty child never blocks on a full pipe); ``Procs.close`` kills what is left.
"""

from __future__ import annotations

import contextlib
import itertools
import json
import os
import subprocess
import sys
import time
from pathlib import Path

from experiments.processes import free_port

ROOT = Path(__file__).resolve().parents[2]
BIN = Path(sys.executable).parent
_counter = itertools.count()


def endpoint() -> str:
    return f"tcp/127.0.0.1:{free_port()}"


def unique_prefix() -> str:
    return f"gym{os.getpid()}x{next(_counter)}"


class Procs:
    """The child processes of one test."""

    def __init__(self, tmp: Path) -> None:
        self.tmp = tmp
        self.procs: list[tuple[str, subprocess.Popen]] = []
        self.env = {**os.environ, "PYTHONUNBUFFERED": "1"}
        self.env.pop("RUST_LOG", None)

    def start(self, name: str, argv: list[str]) -> subprocess.Popen:
        with (
            open(self.tmp / f"{name}.out", "wb") as out,
            open(self.tmp / f"{name}.err", "wb") as err,
        ):
            proc = subprocess.Popen(
                argv, cwd=ROOT, env=self.env, stdin=subprocess.DEVNULL, stdout=out, stderr=err
            )
        self.procs.append((name, proc))
        return proc

    def sim(
        self,
        prefix: str,
        listen: str,
        results: Path,
        *,
        team: str,
        seeds: str,
        tasks: str,
        sim_id: str = "sim-a",
        reply_timeout: float = 10.0,
        manager_wait: float = 20.0,
        extra: tuple[str, ...] = (),
    ) -> subprocess.Popen:
        """A managed ``sim-server`` listening on ``listen`` (``extra``: more of its options)."""
        argv = [str(BIN / "sim-server"), "--team", team, "--prefix", prefix, "--sim-id", sim_id]
        argv += ["--seeds", seeds, "--tasks", tasks, "--results", str(results)]
        argv += ["--reply-timeout", str(reply_timeout), "--manager-wait", str(manager_wait)]
        argv += ["--lease-ms", "1000", f"--listen={listen}", *extra]
        return self.start(sim_id, argv)

    def err(self, name: str) -> str:
        path = self.tmp / f"{name}.err"
        return path.read_text(errors="replace") if path.exists() else ""

    def wait(self, name: str, timeout_s: float) -> int:
        proc = dict(self.procs)[name]
        try:
            return proc.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            raise AssertionError(
                f"{name} still running after {timeout_s} s; stderr:\n{self.err(name)[-3000:]}"
            ) from None

    def close(self) -> None:
        for _name, proc in self.procs:
            if proc.poll() is None:
                proc.kill()
            with contextlib.suppress(subprocess.TimeoutExpired):
                proc.wait(timeout=10)


def read_results(path: Path) -> tuple[dict, list[dict]]:
    """(run header, episode records) of a sim-server results file."""
    records = [json.loads(line) for line in path.read_text(encoding="utf-8").splitlines()]
    assert records and records[0]["type"] == "run", records[:1]
    return records[0], [r for r in records[1:] if r["type"] == "episode"]


def wait_for(predicate, timeout_s: float, what: str):
    deadline = time.monotonic() + timeout_s
    while True:
        value = predicate()
        if value:
            return value
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout_s} s waiting for {what}")
        time.sleep(0.02)
