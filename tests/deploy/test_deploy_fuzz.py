"""Fuzzing: the decoder on hypothesis inputs (CI size; the 100,000-input
run is ``python -m experiments.fuzz``), and a live test: a third process floods a simulator's
and the manager's keys with garbage while they run episodes, and both keep serving."""

from __future__ import annotations

import json
import sys
from pathlib import Path

from experiments.fuzz import run_hypothesis
from experiments.topology import manager_summary, parse_stats

TOOL = Path(__file__).with_name("zenoh_tool.py")


def test_decoder_survives_hypothesis_inputs() -> None:
    stats = run_hypothesis(600, slow_ms=250.0, seed=1)
    assert stats.inputs == 600
    assert stats.crashes == [] and stats.slow == []
    assert stats.rejected > 0 and stats.decoded > 0  # both paths were exercised


def test_simulator_and_manager_keep_serving_under_garbage(stacks) -> None:
    # An open router: under the ACL the garbage from a non-simulator identity would not even
    # arrive (test_deploy_acl); here the programs themselves must withstand it.
    stack = stacks(acl=False)
    stack.router()
    mgr = stack.manager("random")
    argv = [sys.executable, str(TOOL), "garbage", "--connect", stack.endpoint()]
    argv += ["--prefix", stack.prefix, "--sim-id", "sim-3", "--manager-id", "manager-0"]
    flood = stack.start("garbage", [*argv, "--rate", "400"])
    flood.wait_text("zenoh_tool: ready", 15.0)
    results = stack.log_dir / "sim-3.jsonl"
    sim = stack.sim("sim-3", seeds="0:3", tasks="left,right,straight", results=results)
    assert sim.popen.wait(90) == 0, sim.err()[-2000:]
    assert flood.running() and mgr.running()
    flood.stop()
    assert mgr.stop(30) == 0
    sent = int(flood.err().rsplit("sent ", 1)[1].split()[0])
    st = parse_stats(sim.err(), "SimulatorStats")
    summary = manager_summary(mgr.err())
    episodes = [json.loads(x) for x in results.read_text().splitlines()][1:]
    assert len(episodes) == 9 and all(e["outcome"] != "aborted" for e in episodes)
    assert st["requests"] == st["accepted"] == sum(len(e["decisions"]) for e in episodes)
    assert st["rejected"] > 0, st  # garbage reached the simulator and was rejected
    assert summary["link"]["rejected"] > 0, summary  # and the manager
    assert summary["link"]["replies"] >= st["accepted"]
    assert sent > 100, sent
