"""Ctrl-C (SIGINT) on either side, and on ``hybrid-run``: a clean exit, and a results file that
is valid JSON Lines holding every finished episode.

Each signal is sent twice, a millisecond apart, as happens for real: a Ctrl-C at a terminal
reaches the whole process group, and hybrid-run forwards one more to the simulator. A second
signal that lands in the middle of the cleanup must not break it (an unclosed Zenoh session
hangs the process at exit).
"""

from __future__ import annotations

import os
import signal
import sys
import time
from pathlib import Path

from protocol.process import PARENT_ENV

SEEDS = range(40)  # far more than the tests let run: the signal always lands mid-run
TASKS = ("left", "right", "straight")
PLANNED = [(s, t) for s in SEEDS for t in TASKS]


def _twice(send, sig: int = signal.SIGINT) -> None:
    send(sig)
    time.sleep(0.001)
    send(sig)


def _keys(episodes: list[dict]) -> list[tuple[int, str]]:
    return [(e["seed"], e["task"]) for e in episodes]


def test_ctrl_c_on_the_simulator_keeps_every_finished_episode(lab):
    endpoint = lab.endpoint()
    manager = lab.manager("random", listen=[endpoint])
    results = lab.tmp / "results.jsonl"
    sim = lab.sim(connect=[endpoint], results=results, seeds="0:40", tasks=",".join(TASKS))
    lab.wait_for(lambda: len(lab.episodes_so_far(results)) >= 3, 20, "3 episodes", sim)
    _twice(sim.send)
    assert sim.wait(10) == 130, sim.tail()
    err = sim.err()
    assert "Traceback" not in err, err
    assert "interrupted; the results file holds every finished episode" in err

    _, episodes = lab.read_results(results)  # every line valid JSON
    assert 3 <= len(episodes) < len(PLANNED)
    assert _keys(episodes) == PLANNED[: len(episodes)], "finished episodes, in order, no gap"
    assert all(e["outcome"] != "aborted" for e in episodes), "an interrupt is not an abort"

    _twice(manager.send)
    assert manager.wait(10) == 0, manager.tail()
    assert "Traceback" not in manager.err()
    summary = lab.manager_summary(manager)
    # The file is written before the terminal event goes out: the manager never learned from
    # an episode the file lacks (at most the last one is in the file but unseen by it).
    assert len(episodes) - 1 <= summary["ended"] <= len(episodes)


def test_ctrl_c_on_the_manager_aborts_the_attempt_and_the_simulator_stops(lab):
    endpoint = lab.endpoint()
    manager = lab.manager("random", listen=[endpoint])
    results = lab.tmp / "results.jsonl"
    sim = lab.sim(
        connect=[endpoint],
        results=results,
        seeds="0:40",
        tasks=",".join(TASKS),
        manager_wait=1.0,
    )
    lab.wait_for(lambda: len(lab.episodes_so_far(results)) >= 3, 20, "3 episodes", sim)
    _twice(manager.send)
    assert manager.wait(10) == 0, manager.tail()
    assert "Traceback" not in manager.err()
    # The 3rd may be recorded but its terminal event not yet out when the signal lands.
    assert lab.manager_summary(manager)["ended"] >= 2

    assert sim.wait(15) == 3, sim.tail()  # no manager came back within --manager-wait
    assert "no manager appeared within 1 s" in sim.err()
    _, episodes = lab.read_results(results)
    finished = [e for e in episodes if e["outcome"] != "aborted"]
    aborted = [e for e in episodes if e["outcome"] == "aborted"]
    assert len(finished) >= 3
    assert _keys(finished) == PLANNED[: len(finished)]
    # The attempt running when the manager left (if one was) is aborted, never a success,
    # and it is the next planned episode.
    assert len(aborted) <= 1
    assert _keys(aborted) in ([], [PLANNED[len(finished)]])
    assert lab.sim_stats(sim)["managers_lost"] == 1


def _alive_with(marker: str) -> list[int]:
    """Pids of live processes whose command line contains ``marker``."""
    pids = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            cmdline = (entry / "cmdline").read_bytes().replace(b"\0", b" ").decode()
            state = (entry / "stat").read_text().rsplit(")", 1)[1].split()[0]
        except OSError:
            continue
        if marker in cmdline and state != "Z":
            pids.append(int(entry.name))
    return pids


def test_ctrl_c_on_hybrid_run_stops_both_processes_and_summarises(lab):
    results = lab.tmp / "run.jsonl"
    argv = [str(Path(sys.executable).parent / "hybrid-run"), "--seeds", "0:40"]
    run = lab.start("hybrid-run", [*argv, "--results", str(results)], new_session=True)
    lab.wait_for(lambda: len(lab.episodes_so_far(results)) >= 3, 30, "3 episodes", run)
    # What a Ctrl-C at a terminal does: SIGINT to the whole foreground process group.
    _twice(lambda sig: os.killpg(run.pid, sig))
    assert run.wait(30) == 130, run.tail()
    assert "Traceback" not in run.err(), run.tail()
    _, episodes = lab.read_results(results)
    finished = [e for e in episodes if e["outcome"] != "aborted"]
    assert len(finished) >= 3
    assert _keys(finished) == PLANNED[: len(finished)]
    assert f"{len(episodes)} episodes -> {results}" in run.out()
    # Neither child outlives the runner (they are found by the runner's key prefix).
    assert _alive_with(f"--prefix run{run.pid} ") == []


def test_a_stop_during_the_simulators_start_leaves_nothing_and_ends_it_at_once(lab):
    """A runner stops a simulator whose manager died at start (hybrid-run does): the SIGINT
    lands while the results header is written or the Zenoh session opens. Each moment must
    end the process promptly (an unclosed session would hang it until it is killed) and take
    the header back (no episode followed it). No manager ever comes, so no episode can."""
    endpoint = lab.endpoint()
    # As a runner starts it: the simulator then watches its parent from a thread of its own,
    # and a signal may be delivered to that thread.
    lab.env = {**lab.env, PARENT_ENV: str(os.getpid())}
    for i, delay_s in enumerate((0.0, 0.002, 0.01, 0.03, 0.1, 0.3)):
        results = lab.tmp / f"r{i}.jsonl"
        sim = lab.sim(sim_id=f"sim-{i}", connect=[endpoint], results=results, manager_wait=30.0)
        lab.wait_for(results.exists, 30, "the results header", sim)
        time.sleep(delay_s)
        sim.send(signal.SIGINT)
        assert sim.wait(8) == 130, (delay_s, sim.tail())
        assert not results.exists(), (delay_s, results.read_text())


def test_manager_agent_stopped_while_it_joins_exits_cleanly(monkeypatch) -> None:
    """A stop while manager-agent opens its Zenoh link: the link takes the stop once it holds
    its session, closes it and raises; the program then closes its manager and exits 0, as
    after a stop in its loop (no traceback)."""
    import signal as sig

    import protocol.link
    from experiments.processes import free_port
    from manager_agent import cli

    real = protocol.link.open_session

    def open_then_stopped(cfg):
        session = real(cfg)
        os.kill(os.getpid(), sig.SIGINT)
        return session

    monkeypatch.setattr(protocol.link, "open_session", open_then_stopped)
    before = sig.getsignal(sig.SIGINT), sig.getsignal(sig.SIGTERM)
    try:
        argv = ["--manager", "random", "--listen", f"tcp/127.0.0.1:{free_port()}", "-q"]
        assert cli.main(argv) == 0
    finally:
        sig.signal(sig.SIGINT, before[0])
        sig.signal(sig.SIGTERM, before[1])
