"""Process faults (a killed or hung peer, a bad file), each on real processes over real Zenoh.

The simulator is always a real ``sim-server``; the manager is a real ``manager-agent``, or, to
send what no correct manager sends (garbage, replies for the wrong exchange, nothing at all),
a bare Zenoh session in the test (``lab.fake_manager``). Where a test must act *mid-episode*
it does not guess with a timer: the gate manager (``process_gate_manager.py``) stalls at a
mid-episode decision and says so in a marker file.
"""

from __future__ import annotations

import json
import signal
import time

import msgpack

from protocol.messages import Delegation, Intervention


def _decisions(episodes: list[dict]) -> list[str]:
    return [d for e in episodes for d in e["decisions"]]


def _key(e: dict) -> tuple[int, str]:
    return (e["seed"], e["task"])


def test_no_manager_at_start_waits_says_so_and_exits_3(lab):
    results = lab.tmp / "results.jsonl"
    t0 = time.monotonic()
    sim = lab.sim(results=results, manager_wait=1.0)
    code = sim.wait(15)
    elapsed = time.monotonic() - t0
    err = sim.err()
    assert code == 3, err
    assert elapsed >= 1.0, "it must wait the full --manager-wait before giving up"
    # One line says why it stops and that nothing ran.
    [line] = [ln for ln in err.splitlines() if "no manager appeared within 1 s" in ln]
    assert "stopping (0 episodes finished)" in line
    # Nothing ran, so nothing is left behind: no header-only file, least of all a success.
    assert not results.exists()


def test_manager_killed_mid_episode_aborts_the_attempt_and_reruns_the_seed(lab):
    endpoint = lab.endpoint()
    gate, marker = lab.gate_manager(60.0, manager_id="mgr-1", listen=[endpoint])
    results = lab.tmp / "results.jsonl"
    sim = lab.sim(connect=[endpoint], results=results, seeds="0:3", reply_timeout=30.0)
    lab.wait_for(marker.exists, 20, "the gate manager to stall mid-episode", gate)
    held = json.loads(marker.read_text())
    gate.kill()  # SIGKILL while the simulator waits for this very decision

    def aborted() -> list[dict]:
        return [e for e in lab.episodes_so_far(results) if e["outcome"] == "aborted"]

    lab.wait_for(aborted, 10, "the attempt to be recorded as aborted", sim)
    lab.manager("random", manager_id="mgr-2", listen=[endpoint])  # a manager returns
    assert sim.wait(30) == 0, sim.tail()

    _, episodes = lab.read_results(results)
    [attempt] = [e for e in episodes if e["outcome"] == "aborted"]
    assert (attempt["episode"], attempt["seed"], attempt["task"]) == (
        held["episode"],
        held["seed"],
        held["task"],
    )
    assert len(attempt["decisions"]) == held["seq"], "the decisions made before the kill"
    assert "vanished" in attempt["abort_reason"]
    # The set of (seed, task) with a real outcome is complete: every one exactly once, in order.
    finished = [e for e in episodes if e["outcome"] != "aborted"]
    assert [_key(e) for e in finished] == [(s, t) for s in range(3) for t in ("left", "right")]
    # ... and the aborted seed ran again, from its start, as a new episode.
    [rerun] = [e for e in finished if _key(e) == _key(attempt)]
    assert rerun["episode"] > attempt["episode"]
    assert rerun["events"][0][:3] == [0, 0, ["start"]]
    stats = lab.sim_stats(sim)
    assert stats["no_manager"] == 1
    assert stats["managers_lost"] >= 1


def _answer(event: Intervention, driver: str) -> bytes:
    return Delegation.answer(event, driver, "fake").encode()


def test_reply_for_the_wrong_episode_or_seq_is_ignored_and_counted(lab):
    def respond(event: Intervention) -> list[bytes]:
        # First the wrong ones, all choosing "human"; last the right one, choosing "ai".
        # One session, one publisher: they arrive in this order.
        wrong = [
            Delegation(event.sim_id, event.episode, event.seq + 1000, "human", "fake"),
            Delegation(event.sim_id, event.episode + 1000, event.seq, "human", "fake"),
        ]
        if event.seq > 0:  # the exchange answered just before: a late duplicate
            wrong.append(Delegation(event.sim_id, event.episode, event.seq - 1, "human", "fake"))
        return [d.encode() for d in wrong] + [_answer(event, "ai")]

    fake, endpoint = lab.fake_manager(respond)
    results = lab.tmp / "results.jsonl"
    sim = lab.sim(connect=[endpoint], results=results)
    assert sim.wait(30) == 0, sim.tail()
    fake.check()

    _, episodes = lab.read_results(results)
    assert [_key(e) for e in episodes] == [(s, t) for s in range(2) for t in ("left", "right")]
    decisions = _decisions(episodes)
    assert decisions and set(decisions) == {"ai"}, "a wrong-exchange reply was applied"
    stats = lab.sim_stats(sim)
    assert stats["accepted"] == stats["requests"] == len(decisions)
    assert stats["stale"] == 2 * len(decisions)
    assert stats["duplicates"] == len(decisions) - len(episodes)  # every seq > 0 once
    assert stats["timeouts"] == stats["rejected"] == 0


def test_malformed_reply_is_rejected_counted_and_the_simulator_keeps_going(lab):
    def respond(event: Intervention) -> list[bytes]:
        good = Delegation.answer(event, "ai", "fake").to_wire()
        no_seq = {k: v for k, v in good.items() if k != "seq"}
        bad = [
            b"\xc1 not msgpack at all",  # malformed
            msgpack.packb([1, 2, 3]),  # malformed: not a map
            msgpack.packb({**good, "protocol": 99}),  # version
            msgpack.packb({**good, "type": "hello"}),  # unknown_type on this key
            msgpack.packb(no_seq),  # field: missing
            msgpack.packb({**good, "driver": "nobody"}),  # field: not a driver of the hello
            msgpack.packb({**good, "sim_id": "another-sim"}),  # field: not this simulator
        ]
        return [*bad, msgpack.packb(good)]

    fake, endpoint = lab.fake_manager(respond)
    results = lab.tmp / "results.jsonl"
    sim = lab.sim(connect=[endpoint], results=results)
    assert sim.wait(30) == 0, sim.tail()
    fake.check()

    _, episodes = lab.read_results(results)
    assert [_key(e) for e in episodes] == [(s, t) for s in range(2) for t in ("left", "right")]
    assert all(e["outcome"] != "aborted" for e in episodes)
    n = len(_decisions(episodes))
    stats = lab.sim_stats(sim)
    assert stats["accepted"] == n and stats["timeouts"] == 0
    assert stats["rejected"] == 7 * n
    assert stats["rejected_by_code"] == {
        "malformed": 2 * n,
        "version": n,
        "unknown_type": n,
        "field": 3 * n,
    }
    # The simulator told the sender why (rate limited, so at least the first burst).
    codes = {e.code for e in fake.errors}
    assert {"malformed", "version", "field"} <= codes, codes
    assert any(e.target == "fake" for e in fake.errors), "a readable sender is named as target"


def test_mute_manager_times_out_and_the_run_stops_after_max_attempts(lab):
    fake, endpoint = lab.fake_manager(lambda _event: [])  # alive, never answers
    results = lab.tmp / "results.jsonl"
    sim = lab.sim("--max-attempts", "2", connect=[endpoint], results=results, reply_timeout=0.3)
    assert sim.wait(20) == 3, sim.tail()
    fake.check()

    _, episodes = lab.read_results(results)
    assert [(e["outcome"], _key(e)) for e in episodes] == [("aborted", (0, "left"))] * 2
    assert all("no delegation within 0.3 s" in e["abort_reason"] for e in episodes)
    assert "aborted 2 times in a row" in sim.err()
    assert lab.sim_stats(sim)["timeouts"] == 2
    # Each attempt was closed for the manager with an aborted terminal event.
    assert [e.outcome for e in fake.events if e.terminal] == ["aborted", "aborted"]


def test_two_managers_answering_first_valid_wins_the_other_is_a_duplicate(lab):
    ep_a, ep_b = lab.endpoint(), lab.endpoint()
    mgr_a = lab.manager("always-human", manager_id="mgr-a", listen=[ep_a])
    mgr_b = lab.manager("always-ai", manager_id="mgr-b", listen=[ep_b])
    for proc in (mgr_a, mgr_b):
        lab.wait_ready(proc, "serving")

    # Rule 1 (default): the first valid delegation for the pending exchange wins.
    results = lab.tmp / "both.jsonl"
    sim = lab.sim(sim_id="sim-a", connect=[ep_a, ep_b], results=results)
    assert sim.wait(30) == 0, sim.tail()
    # Rule 2 (--accept-from): only the named manager counts; the other is "foreign".
    results_b = lab.tmp / "only-b.jsonl"
    sim_b = lab.sim(
        "--accept-from", "mgr-b", sim_id="sim-b", connect=[ep_a, ep_b], results=results_b
    )
    assert sim_b.wait(30) == 0, sim_b.tail()
    for proc in (mgr_a, mgr_b):
        proc.send(signal.SIGINT)
        assert proc.wait(10) == 0, proc.tail()

    planned = [(s, t) for s in range(2) for t in ("left", "right")]
    _, episodes = lab.read_results(results)
    _, episodes_b = lab.read_results(results_b)
    assert [_key(e) for e in episodes] == [_key(e) for e in episodes_b] == planned
    st, st_b = lab.sim_stats(sim), lab.sim_stats(sim_b)
    assert st["accepted"] == len(_decisions(episodes)) and st["timeouts"] == 0
    assert st["duplicates"] >= 1, "both managers answered, so some replies came second"
    assert st["stale"] == st["late"] == st["foreign"] == 0
    assert set(_decisions(episodes_b)) == {"ai"}, "only mgr-b (always-ai) may decide"
    assert st_b["accepted"] == len(_decisions(episodes_b))
    assert st_b["foreign"] >= 1 and st_b["duplicates"] == st_b["timeouts"] == 0
    # Every reply either manager sent was counted once, in one of those categories (the
    # second reply to a simulator's very last request may arrive after it closed).
    replies = sum(lab.manager_summary(p)["link"]["replies"] for p in (mgr_a, mgr_b))
    counted = st["accepted"] + st["duplicates"] + st_b["accepted"] + st_b["foreign"]
    assert counted <= replies <= counted + 2


def test_simulator_killed_mid_episode_manager_drops_it_and_serves_the_next(lab):
    endpoint = lab.endpoint()
    gate, marker = lab.gate_manager(1.0, listen=[endpoint])
    first = lab.tmp / "sim1.jsonl"
    sim1 = lab.sim(sim_id="sim-1", connect=[endpoint], results=first, seeds="0:5")
    lab.wait_for(marker.exists, 20, "the gate manager to stall mid-episode", gate)
    held = json.loads(marker.read_text())
    sim1.kill()  # SIGKILL while the manager is deciding for it

    second = lab.tmp / "sim2.jsonl"
    sim2 = lab.sim(sim_id="sim-2", connect=[endpoint], results=second, tasks="left")
    assert sim2.wait(30) == 0, sim2.tail()
    gate.send(signal.SIGINT)
    assert gate.wait(10) == 0, gate.tail()

    _, done1 = lab.read_results(first)
    _, done2 = lab.read_results(second)
    assert [_key(e) for e in done2] == [(0, "left"), (1, "left")]
    assert set(_decisions(done2)) == {"human"}, "sim-2 was served by the gate manager"
    summary = lab.manager_summary(gate)
    assert summary["dropped"] == 1
    line = f"dropped episode {held['episode']} of sim-1 (the simulator vanished)"
    assert line in gate.err()
    # Every other episode ended normally and was learned from; the half one was not.
    assert summary["ended"] == len(done1) + len(done2)
    assert summary["link"]["sims_lost"] >= 1  # sim-1; sim-2's exit may beat the SIGINT or not


def test_signed_processes_run_and_an_unsigned_manager_is_refused(lab):
    """``--auth-key-file`` on both programs: a signed run completes; a manager without the
    secret is heard by nobody (its answers are rejected, code ``auth``), so nothing it says is
    recorded, and the simulator stops for want of a manager that it can believe."""
    key = lab.tmp / "fabric.key"
    key.write_bytes(b"a shared secret for this test run\n")
    endpoint = lab.endpoint()
    lab.manager("always-human", "--auth-key-file", str(key), listen=[endpoint])
    results = lab.tmp / "signed.jsonl"
    sim = lab.sim("--auth-key-file", str(key), connect=[endpoint], results=results, tasks="left")
    assert sim.wait(30) == 0, sim.tail()
    _, episodes = lab.read_results(results)
    assert [e["outcome"] != "aborted" for e in episodes] == [True, True]
    assert set(_decisions(episodes)) == {"human"}

    other = lab.endpoint()
    lab.manager("always-ai", listen=[other], manager_id="intruder")  # no secret
    refused = lab.tmp / "refused.jsonl"
    sim2 = lab.sim(
        "--auth-key-file",
        str(key),
        "--max-attempts",
        "1",
        sim_id="sim-b",
        connect=[other],
        results=refused,
        tasks="left",
        manager_wait=2.0,
    )
    code = sim2.wait(60)
    assert code != 0, sim2.tail()
    assert lab.sim_stats(sim2)["rejected_by_code"].get("auth", 0) >= 1
    if refused.exists():
        _, attempts = lab.read_results(refused)
        assert all(e["outcome"] == "aborted" for e in attempts)  # never a decision believed
