"""kill -9 of a real manager-agent training a SAC manager over Zenoh, mid-run: its periodic
checkpoint is whole, and a new manager-agent resumes from it while the same sim-server goes on
(the simulator runs the interrupted episode again); the logs read as one run."""

from __future__ import annotations

import os
import signal
import subprocess
import time
from pathlib import Path

import torch
from sac_testlib import SMALL, TEAM

from experiments.processes import free_port, program, stop
from manager_agent.learning import checkpoints as ckpt
from protocol.process import PARENT_ENV
from sim_server.results import read_results

SEED = 6
EPISODES = 6 * 3  # seeds 0..5, every task


def _manager(folder: Path, prefix: str, endpoint: str, name: str, **extra: str) -> subprocess.Popen:
    cfg = folder / f"{name}.toml"
    top = {
        "csv_path": str(folder / "log.csv"),
        "checkpoint_every": 3,
        "checkpoint_dir": str(folder / "ck"),
        **extra,
    }
    body = "\n".join(f"{k} = {v}" if isinstance(v, int) else f'{k} = "{v}"' for k, v in top.items())
    sac = "\n".join(f"{k} = {v}" for k, v in SMALL.items())
    cfg.write_text(f"{body}\n[sac]\n{sac}\n")
    cmd = [program("manager-agent"), "--manager", "sac", "--seed", str(SEED), "--prefix", prefix]
    cmd += ["--connect", endpoint, "--manager-config", str(cfg), "--manager-id", name]
    with open(folder / f"{name}.err", "wb") as err:
        return subprocess.Popen(
            cmd,
            stdout=subprocess.DEVNULL,
            stderr=err,
            env={**os.environ, PARENT_ENV: str(os.getpid())},
        )


def _wait(what, timeout_s: float = 120.0) -> None:
    deadline = time.monotonic() + timeout_s
    while not what():
        assert time.monotonic() < deadline, "timed out"
        time.sleep(0.05)


def test_kill_9_of_a_training_manager_agent_then_resume(tmp_path):
    endpoint, prefix = f"tcp/127.0.0.1:{free_port()}", f"kill{os.getpid()}"
    results = tmp_path / "results.jsonl"
    sim_cmd = [program("sim-server"), "--team", TEAM, "--seeds", "0:6", "--results", str(results)]
    sim_cmd += ["--prefix", prefix, "--listen", endpoint, "--manager-wait", "90"]
    sim_cmd += ["--max-attempts", "20"]
    first = _manager(tmp_path, prefix, endpoint, "first")
    sim = subprocess.Popen(sim_cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    second = None
    try:
        latest = tmp_path / "ck" / ckpt.LATEST
        _wait(latest.exists)
        os.kill(first.pid, signal.SIGKILL)
        assert first.wait(timeout=10) == -signal.SIGKILL
        at_kill = torch.load(latest, weights_only=True)  # whole, whatever the kill interrupted
        assert 3 <= at_kill["episodes_done"] < EPISODES
        second = _manager(
            tmp_path,
            prefix,
            endpoint,
            "second",
            checkpoint=str(tmp_path / "ck"),
            save_path=str(tmp_path / "end.pt"),
        )
        assert sim.wait(timeout=300) == 0
    finally:
        stop(sim, signal.SIGINT)
        if second is not None:
            stop(second, signal.SIGINT)  # a clean stop: it saves end.pt
        stop(first, None, timeout_s=1)
    err = (tmp_path / "second.err").read_text()
    assert second is not None and second.returncode == 0, err
    end = torch.load(tmp_path / "end.pt", weights_only=True)
    _, episodes = read_results(results)
    finished = [e for e in episodes if e["outcome"] != "aborted"]
    assert len(finished) == EPISODES  # every seed and task, the interrupted one run again
    assert at_kill["episodes_done"] < end["episodes_done"] <= EPISODES
    assert end["updates"] > at_kill["updates"]
    rows = (tmp_path / "log.csv").read_text().splitlines()[1:]
    assert [int(r.split(",")[0]) for r in rows] == list(range(1, end["episodes_done"] + 1))
    assert not list((tmp_path / "ck").glob(".*.tmp"))
