"""Whole runs on real processes: solo, hybrid-run end to end, user-written managers (by import
path and by entry point) and the manager written with the ``protocol`` package alone."""

from __future__ import annotations

import json
import re
import signal
import subprocess
import sys
from pathlib import Path

import pytest

TASKS = ("left", "right", "straight")
SAME = ("outcome", "steps", "decisions", "points", "onset_counts", "driver_steps", "switches")


def _keys(episodes: list[dict]) -> list[tuple[int, str]]:
    return [(e["seed"], e["task"]) for e in episodes]


def test_solo_run_records_would_be_interventions_like_an_always_manager(lab):
    """Solo computes β as a managed run does: it must record exactly the decisions points an
    always-<driver> manager is asked at, on the same seeds, with the same outcomes."""
    solo_file = lab.tmp / "solo.jsonl"
    solo = lab.sim("--solo", "human", sim_id="solo", results=solo_file, tasks=",".join(TASKS))
    assert solo.wait(30) == 0, solo.tail()
    endpoint = lab.endpoint()
    lab.manager("always-human", listen=[endpoint])
    managed_file = lab.tmp / "managed.jsonl"
    managed = lab.sim(connect=[endpoint], results=managed_file, tasks=",".join(TASKS))
    assert managed.wait(30) == 0, managed.tail()

    solo_header, solo_eps = lab.read_results(solo_file)
    _, managed_eps = lab.read_results(managed_file)
    assert solo_header["mode"] == "solo" and solo_header["solo_driver"] == "human"
    assert _keys(solo_eps) == _keys(managed_eps) == [(s, t) for s in range(2) for t in TASKS]
    for s, m in zip(solo_eps, managed_eps, strict=True):
        assert s["mode"] == "solo" and m["mode"] == "managed"
        assert {k: s[k] for k in SAME} == {k: m[k] for k in SAME}, _keys([s])
        assert s["decisions"] == ["human"] * (s["points"] - 1)  # every non-terminal β point
    would_be = sum(len(e["decisions"]) for e in solo_eps)
    assert would_be > len(solo_eps), "some would-be interventions beyond the start events"
    assert any(e["onset_counts"].get("proximity") for e in solo_eps)


def test_hybrid_run_end_to_end(lab):
    results = lab.tmp / "run.jsonl"
    hybrid = str(Path(sys.executable).parent / "hybrid-run")
    run = lab.start("hybrid-run", [hybrid, "--seeds", "0:3", "--results", str(results)])
    assert run.wait(180) == 0, run.tail()
    _, episodes = lab.read_results(results)
    assert _keys(episodes) == [(s, t) for s in range(3) for t in TASKS]
    assert all(e["mode"] == "managed" for e in episodes)
    out = run.out()
    assert f"9 episodes -> {results}" in out
    # The "all" line of the summary shows n = 9 and n_g = goals / 9.
    goals = sum(e["outcome"] == "goal" for e in episodes)
    line = re.search(r"^all\s+(\d+)\s+([0-9.]+)\s", out, re.M)
    assert line, out
    assert (int(line[1]), float(line[2])) == (9, round(goals / 9, 3))
    # The manager (its stderr is the runner's) learned from all 9, dropped none, and stopped.
    summary = lab.manager_summary(run)
    assert (summary["ended"], summary["goals"], summary["dropped"]) == (9, goals, 0)


@pytest.mark.parametrize(
    "spec",
    ["manager_agent.examples.my_manager:CautiousManager", "cautious"],
    ids=["import-path", "entry-point"],
)
def test_user_written_manager_serves_a_real_simulator(lab, spec):
    endpoint = lab.endpoint()
    manager = lab.manager(
        spec, listen=[endpoint], config={"careful": "human", "start": "ai"}
    )  # not the defaults: proves the TOML reaches the constructor
    results = lab.tmp / "results.jsonl"
    sim = lab.sim(connect=[endpoint], results=results, seeds="0:3", tasks=",".join(TASKS))
    assert sim.wait(30) == 0, sim.tail()
    manager.send(signal.SIGINT)
    assert manager.wait(10) == 0, manager.tail()

    _, episodes = lab.read_results(results)
    assert len(episodes) == 9 and all(e["outcome"] != "aborted" for e in episodes)
    drivers = ("human", "ai")
    for e in episodes:  # every recorded decision follows CautiousManager's documented rule
        current = None
        for _seq, _step, cues, chosen in e["events"][:-1]:
            if current is None:
                expected = "ai"  # start
            elif "proximity" in cues:
                expected = "human"  # careful
            elif "speed" in cues:
                expected = drivers[(drivers.index(current) + 1) % 2]
            else:
                expected = current
            assert chosen == expected, (e["seed"], e["task"], e["events"])
            current = chosen
    assert any(set(e["decisions"]) == {"human", "ai"} for e in episodes), "rule never exercised"
    err = manager.err()
    assert "with cautious" in err
    assert re.search(r"cautious: 9 episodes, mean reward -?[0-9.]+, 0 dropped", err), err


def test_manager_written_with_the_protocol_package_alone_serves_a_real_simulator(lab):
    endpoint = lab.endpoint()
    argv = [sys.executable, "-m", "protocol.examples.minimal_manager", "--prefix", lab.prefix]
    argv += ["--listen", endpoint, "--policy", "first", "--manager-id", "minimal-1"]
    minimal = lab.start("minimal", [*argv, "--lease-ms", "1000"])
    results = lab.tmp / "results.jsonl"
    sim = lab.sim(connect=[endpoint], results=results)
    assert sim.wait(30) == 0, sim.tail()
    minimal.send(signal.SIGINT)
    assert minimal.wait(10) == 0, minimal.tail()

    _, episodes = lab.read_results(results)
    assert _keys(episodes) == [(s, t) for s in range(2) for t in ("left", "right")]
    decisions = [d for e in episodes for d in e["decisions"]]
    assert decisions and set(decisions) == {"human"}  # --policy first: the hello's drivers[0]
    summary = json.loads(minimal.out().strip().splitlines()[-1])
    assert summary["manager_id"] == "minimal-1"
    assert summary["replies"] == len(decisions) == lab.sim_stats(sim)["accepted"]
    assert summary["episodes_done"] == len(episodes)
    assert summary["rejected"] == 0


def test_batched_inference_decides_for_several_waiting_simulators_at_once(lab):
    """Three simulators against one --batch manager that takes 30 ms per call: calls carry
    several events (max_pull > 1), and every simulator's run is complete and follows the rule."""
    endpoint = lab.endpoint()
    mgr = lab.manager("process_slow_batch_manager:SlowBatchManager", "--batch", listen=[endpoint])
    lab.wait_ready(mgr, "serving")
    sims = []
    for k in range(3):
        results = lab.tmp / f"batch-{k}.jsonl"
        sims.append((lab.sim(sim_id=f"sim-{k}", connect=[endpoint], results=results), results))
    for sim, _ in sims:
        assert sim.wait(60) == 0, sim.tail()
    mgr.send(signal.SIGINT)
    assert mgr.wait(10) == 0, mgr.tail()
    link = lab.manager_summary(mgr)["link"]
    assert link["max_pull"] >= 2, link
    assert link["pulls"] < link["events"], link
    for _, results in sims:
        _, episodes = lab.read_results(results)
        assert [(e["seed"], e["task"]) for e in episodes] == [
            (s, t) for s in range(2) for t in ("left", "right")
        ]
        for e in episodes:
            assert e["outcome"] != "aborted"
            drivers = ("human", "ai")
            assert [d for *_, d in e["events"][:-1]] == [
                drivers[seq % 2] for seq, *_ in e["events"][:-1]
            ]


def test_describe_prints_the_hello_a_manager_would_receive():
    out = subprocess.run(
        [str(Path(sys.executable).with_name("sim-server")), "describe", "--team", "night1_none"],
        check=True,
        capture_output=True,
        text=True,
        timeout=60,
    ).stdout
    hello = json.loads(out)
    assert hello["type"] == "hello" and hello["drivers"] == ["human", "ai"]
    assert len(hello["obs_names"]) == len(hello["obs_units"]) == 91
    assert "car1.distance" in hello["obs_names"]
