"""``sim-server --concurrent K``: K episodes at once in one simulator, on real processes over
real Zenoh (docs/design.md, "Concurrent episodes"; protocol/README.md, "Concurrent episodes").

What must hold: the same seed plays the same episode whatever K (for a manager whose choice
depends on the event alone), the order of events and records is reproducible, and the faults
of a run of one episode at a time (a manager killed, a manager that never answers) are handled
for every episode in flight.
"""

from __future__ import annotations

import json
import signal
import threading

from protocol.codec import decode_intervention

PLAN = [(s, t) for s in range(4) for t in ("left", "right")]


def _key(e: dict) -> tuple[int, str]:
    return (e["seed"], e["task"])


def _without_id(e: dict) -> dict:
    """An episode record without its episode number (a K-dependent id, docs/design.md)."""
    return {k: v for k, v in e.items() if k != "episode"}


class Stream:
    """Every event the simulators publish, in arrival order, per simulator (a passive observer:
    no token, so no simulator waits for it)."""

    def __init__(self, lab) -> None:
        self.endpoint = lab.endpoint()
        self.events: dict[str, list[tuple]] = {}
        self._lock = threading.Lock()
        session = lab.open_session(self.endpoint)
        self._sub = session.declare_subscriber(lab.keys.all_events, self._on_event)

    def _on_event(self, sample) -> None:
        e = decode_intervention(sample.payload.to_bytes())
        row = (e.episode, e.seed, e.task, e.seq, e.step, e.driver, e.terminal, e.outcome)
        with self._lock:
            self.events.setdefault(e.sim_id, []).append(row)


def test_k_episodes_at_once_record_the_episodes_of_one_at_a_time(lab):
    """K = 1 and K = 4 against the same manager give the same episode records (ids and the
    order in the file aside), with a manager whose draws depend on the event alone (callback)
    and with a fixed driver pulling batches (--batch); two K = 4 runs give the same file and
    the same event stream."""
    stream = Stream(lab)
    managers = {
        "random": ["event-random"],
        "human": ["always-human", "--batch"],
    }
    runs = {"random": {"one": "1", "four": "4", "again": "4"}, "human": {"one": "1", "four": "4"}}
    procs, sims = [], {}
    for name, argv in managers.items():
        endpoint = lab.endpoint()
        procs.append(lab.manager(*argv, manager_id=f"mgr-{name}", listen=[endpoint]))
        for run, k in runs[name].items():
            sims[name, run] = lab.sim(
                "--concurrent",
                k,
                "--accept-from",  # both managers hear every simulator (one prefix)
                f"mgr-{name}",
                sim_id=f"sim-{name}-{run}",
                connect=[endpoint, stream.endpoint],
                results=lab.tmp / f"{name}-{run}.jsonl",
                seeds="0:4",
                reply_timeout=30.0,  # a loaded machine must not abort (and so renumber) one
                manager_wait=30.0,
            )
    for sim in sims.values():
        assert sim.wait(60) == 0, sim.tail()
    for mgr in procs:
        mgr.send(signal.SIGINT)
        assert mgr.wait(10) == 0, mgr.tail()

    for name in managers:
        head1, one = lab.read_results(lab.tmp / f"{name}-one.jsonl")
        head4, four = lab.read_results(lab.tmp / f"{name}-four.jsonl")
        assert "concurrent" not in head1 and head4["concurrent"] == 4
        assert [_key(e) for e in one] == PLAN  # one at a time: the plan's order
        assert all(e["outcome"] != "aborted" for e in one + four)
        by_key = {_key(e): _without_id(e) for e in four}
        assert len(by_key) == len(four) == len(PLAN)
        assert [by_key[_key(e)] for e in one] == [_without_id(e) for e in one], name
        events = stream.events[f"sim-{name}-four"]
        assert [row[0] for row in events[:4]] == [0, 1, 2, 3], "four episodes in flight"
        st = lab.sim_stats(sims[name, "four"])
        assert st["accepted"] == st["requests"] and st["timeouts"] == st["no_manager"] == 0
        assert st["duplicates"] == st["late"] == st["stale"] == 0
    _, four = lab.read_results(lab.tmp / "random-four.jsonl")
    _, again = lab.read_results(lab.tmp / "random-again.jsonl")
    assert four == again, "the same plan and K: the same records, ids and order"
    # ... and the same events on the wire, in the same order (terminal ones included).
    assert stream.events["sim-random-four"] == stream.events["sim-random-again"]


def test_a_manager_killed_with_k_episodes_in_flight_aborts_them_all_and_they_rerun(lab):
    endpoint = lab.endpoint()
    gate, marker = lab.gate_manager(60.0, manager_id="mgr-1", listen=[endpoint])
    results = lab.tmp / "results.jsonl"
    # The waits bound liveness only (a manager's start-up on a loaded machine), not behaviour.
    sim = lab.sim(
        "--concurrent",
        "4",
        connect=[endpoint],
        results=results,
        seeds="0:4",
        reply_timeout=30.0,
        manager_wait=60.0,
    )
    lab.wait_for(marker.exists, 60, "the gate manager to stall mid-episode", gate)
    held = json.loads(marker.read_text())
    gate.kill()  # SIGKILL while the simulator has four exchanges in flight

    def aborted() -> list[dict]:
        return [e for e in lab.episodes_so_far(results) if e["outcome"] == "aborted"]

    lab.wait_for(lambda: len(aborted()) == 4, 10, "the four attempts to be aborted", sim)
    lab.manager("random", manager_id="mgr-2", listen=[endpoint])  # a manager returns
    assert sim.wait(90) == 0, sim.tail()

    _, episodes = lab.read_results(results)
    attempts = [e for e in episodes if e["outcome"] == "aborted"]
    assert len(attempts) == 4 and all("vanished" in e["abort_reason"] for e in attempts)
    assert held["episode"] in [e["episode"] for e in attempts]
    finished = [e for e in episodes if e["outcome"] != "aborted"]
    assert sorted(_key(e) for e in finished) == sorted(PLAN), "every seed exactly once"
    for attempt in attempts:  # each ran again from its start, as a new episode
        [rerun] = [e for e in finished if _key(e) == _key(attempt)]
        assert rerun["episode"] > attempt["episode"]
        assert rerun["events"][0][:3] == [0, 0, ["start"]]
    stats = lab.sim_stats(sim)
    assert stats["no_manager"] == 4 and stats["managers_lost"] >= 1


def test_a_mute_manager_stops_a_concurrent_run_after_max_attempts(lab):
    fake, endpoint = lab.fake_manager(lambda _event: [])  # alive, never answers
    results = lab.tmp / "results.jsonl"
    sim = lab.sim(
        "--concurrent",
        "2",
        "--max-attempts",
        "2",
        connect=[endpoint],
        results=results,
        reply_timeout=0.3,
    )
    assert sim.wait(60) == 3, sim.tail()  # a liveness bound: the run takes about 2 s
    fake.check()
    _, episodes = lab.read_results(results)
    # Two slots, two attempts each, aborted together (in slot order).
    assert [(e["outcome"], _key(e)) for e in episodes] == [
        ("aborted", (0, "left")),
        ("aborted", (0, "right")),
    ] * 2
    assert all("no delegation within 0.3 s" in e["abort_reason"] for e in episodes)
    assert "aborted 2 times in a row" in sim.err()
    assert lab.sim_stats(sim)["timeouts"] == 4
    assert [e.outcome for e in fake.events if e.terminal] == ["aborted"] * 4


def test_sac_training_with_four_episodes_in_flight_is_bit_reproducible(lab):
    """Two real runs of SAC training on a simulator running K = 4 episodes at once, one with
    the agent's callback, one pulling batches (--batch): the same nets. (One at a time, over
    Zenoh and in-process: tests/manager/test_manager_reproducible.py.)"""
    import torch  # never skipped: docs/design.md cites this test as the evidence

    from manager_agent.learning.checkpoints import NETS

    pairs = []
    for name, extra in (("push", ()), ("pull", ("--batch",))):
        endpoint = lab.endpoint()
        config = {"save_path": str(lab.tmp / f"{name}.pt"), "solo_episodes": 1}
        config |= {"random_episodes": 2, "hidden": 16, "batch_size": 16, "updates_per_episode": 4}
        mgr = lab.manager(
            "sac",
            "--seed",
            "5",
            "--sims",  # one prefix: each manager learns from its own simulator only
            f"sim-{name}",
            *extra,
            manager_id=f"sac-{name}",
            listen=[endpoint],
            config=config,
        )
        sim = lab.sim(
            "--concurrent",
            "4",
            sim_id=f"sim-{name}",
            connect=[endpoint],
            results=lab.tmp / f"{name}.jsonl",
            seeds="0:4",
            manager_wait=150.0,  # the manager imports torch first (a minute on a loaded machine)
            reply_timeout=60.0,  # and builds its nets at the first event: never an abort
        )
        pairs.append((mgr, sim))
    for mgr, sim in pairs:
        assert sim.wait(200) == 0, sim.tail()
        mgr.send(signal.SIGINT)  # it saves its nets as it closes
        assert mgr.wait(60) == 0, mgr.tail()
    states = [torch.load(lab.tmp / f"{name}.pt", weights_only=True) for name in ("push", "pull")]
    a, b = states
    assert a["episodes_done"] == 8 and a["updates"] > 0
    for net in NETS:
        assert a[net].keys() == b[net].keys()
        assert all(torch.equal(a[net][k], b[net][k]) for k in a[net]), net
    assert torch.equal(a["log_alpha"], b["log_alpha"])
