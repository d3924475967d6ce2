"""The passive observer (protocol/examples/observer.py) hears every event and delegation of a
real managed run, and logs what it cannot decode instead of dropping it."""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

from protocol_testlib import unique_prefix

from experiments.processes import free_port
from protocol.transport import TransportConfig, open_session
from sim_server.results import read_results

BIN = Path(sys.executable).parent


def _lines(path: Path) -> list[dict]:
    return [json.loads(x) for x in path.read_text().splitlines()] if path.exists() else []


def test_the_observer_hears_a_managed_run_and_logs_what_it_cannot_decode(tmp_path):
    prefix, endpoint = unique_prefix(), f"tcp/127.0.0.1:{free_port()}"
    log, results = tmp_path / "observed.jsonl", tmp_path / "results.jsonl"
    manager = subprocess.Popen(
        [str(BIN / "manager-agent"), "--prefix", prefix, "--listen", endpoint],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    watch = [sys.executable, "-m", "protocol.examples.observer", "--prefix", prefix]
    observer = subprocess.Popen(
        [*watch, "--connect", endpoint, "--out", str(log)],
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        assert observer.stderr is not None and "listening" in observer.stderr.readline()
        sim = [str(BIN / "sim-server"), "--prefix", prefix, "--connect", endpoint]
        sim += ["--seeds", "0:2", "--tasks", "left,straight", "--results", str(results)]
        subprocess.run(sim, check=True, capture_output=True, timeout=120)
        with open_session(TransportConfig(connect=(endpoint,))) as session:
            time.sleep(1.0)  # the link up
            session.put(f"{prefix}/sim/intruder/event", b"\xc1 not msgpack")
            deadline = time.monotonic() + 10
            while not any("error" in x for x in _lines(log)) and time.monotonic() < deadline:
                time.sleep(0.1)
    finally:
        observer.terminate()
        assert observer.wait(20) == 0  # a clean stop
        manager.terminate()
        manager.wait(20)
    _, episodes = read_results(results)
    lines = _lines(log)
    types = [x["message"]["type"] for x in lines if "message" in x]
    decisions = sum(len(e["decisions"]) for e in episodes)
    assert types.count("delegation") == decisions
    assert types.count("intervention") == decisions + len(episodes)  # and each terminal event
    terminal = [x["message"] for x in lines if "message" in x and x["message"].get("terminal")]
    assert sorted(m["outcome"] for m in terminal) == sorted(e["outcome"] for e in episodes)
    (bad,) = [x for x in lines if "error" in x]
    assert bad["key"] == f"{prefix}/sim/intruder/event" and "malformed" in bad["error"]


def test_the_episode_tally_counts_the_delegations_of_each_episode():
    import io

    from protocol_testlib import make_event

    from protocol.examples.observer import EpisodeTally

    out = io.StringIO()
    tally = EpisodeTally(out)
    tally.event(make_event(0))
    for driver in ("ai", "human", "ai"):
        tally.delegation("sim-a", 0, driver)
    tally.event(make_event(1, episode=1))  # another episode, still running
    tally.event(make_event(4, terminal=True, outcome="goal"))
    (line,) = out.getvalue().splitlines()
    summary = json.loads(line)
    assert summary["episode"] == 0 and summary["outcome"] == "goal"
    assert summary["decisions"] == 3 and summary["drivers"] == {"ai": 2, "human": 1}
