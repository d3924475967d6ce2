"""Every benchmark command runs, end to end and small, so none rots between measurements.

These check that the commands work and measure every arm they report, never how fast
anything is: the figures live in docs/benchmarks.md, measured with the full commands."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

BENCH = str(Path(sys.executable).with_name("hybrid-bench"))


def _run(*args: str, codes: tuple[int, ...] = (0,)) -> str:
    done = subprocess.run([BENCH, *args], capture_output=True, text=True, timeout=180)
    assert done.returncode in codes, done.stderr[-2000:]
    return done.stdout


def test_protocol_roundtrip_measures_every_arm():
    res = json.loads(
        _run(
            "protocol_roundtrip", "--n", "40", "--block", "20", "--warmup", "10", "--json"
        ).splitlines()[-1]
    )
    for arm in ("bare", "msgpack", "protocol", "bare-noread"):
        assert 0 < res[f"{arm}_p50_us"] <= res[f"{arm}_p99_us"]
    assert res["event_bytes"] > res["reply_bytes"] > 0


def test_the_bare_reference_reads_what_it_receives():
    """The reference does the protocol's Zenoh calls: the responder routes by the sample's key
    and reads the payload, the requester reads the answer (benchmarks/bare.py)."""
    from benchmarks.bare import BareRequester, declare_echo
    from protocol.keys import KeySpace
    from protocol.transport import TransportConfig, open_session

    heard: list[bytes] = []
    answers: list[bytes] = []
    keys = KeySpace("benchtest")
    with open_session(TransportConfig()) as session:
        declare_echo(session, keys, lambda data: heard.append(data) or data[::-1])
        requester = BareRequester(session, keys, read=answers.append)
        for _ in range(100):  # until the subscriber is matched
            if requester.request(b"event-bytes", 0.05):
                break
        assert requester.request(b"event-bytes", 2.0)
    assert heard[-1] == b"event-bytes" and answers[-1] == b"setyb-tneve"


def test_managed_episodes_plays_identical_episodes_in_every_pass():
    out = _run("managed_episodes", "--seeds", "0:2", "--rounds", "1", "--concurrent", "2", "--json")
    res = json.loads(out.splitlines()[-1])
    assert res["identical_episodes"] is True
    assert res["link"]["timeouts"] == 0 and res["link"]["accepted"] > 0
    assert res["decision_p50_ratio"] > 0


def test_managed_episodes_serves_a_greedy_sac_checkpoint_on_both_sides(tmp_path):
    """``--manager-config`` reaches the in-process manager and the manager-agent process alike:
    a greedy SAC decides from the event alone, so both play the same episodes (a config that
    reached one side only would give other decisions, and the check would fail)."""
    from experiments.train_inprocess import train
    from manager_agent.policies.sac_manager import SACManager
    from sim_server.episodes import Scenario
    from sim_server.teams import load_team

    small = {"solo_episodes": 1, "random_episodes": 1, "hidden": 16, "batch_size": 8}
    m = SACManager(seed=0, **small)
    train(m, load_team("night1_colorblind1"), Scenario(), 6)
    m.save(tmp_path / "m.pt")
    config = tmp_path / "eval.toml"
    config.write_text(f'checkpoint = "{tmp_path / "m.pt"}"\ngreedy = true\n')
    out = _run(
        *("managed_episodes", "--seeds", "0:1", "--rounds", "1", "--concurrent", "2"),
        *("--manager", "sac", "--manager-config", str(config), "--batch", "--json"),
    )
    res = json.loads(out.splitlines()[-1])
    assert res["identical_episodes"] is True and res["link"]["accepted"] > 0


def test_sac_latency_times_decide_against_a_bare_forward():
    # Exit 1 says its training target was not reached, as expected with no learning at all.
    out = _run(
        "sac_latency", "--decisions", "50", "--max-learn", "0", "--test-per-task", "2", codes=(0, 1)
    )
    assert "decide() greedy:  p50" in out and "bare actor forward: p50" in out


def test_sac_training_against_its_own_tree_trains_the_same_networks():
    root = str(Path(__file__).resolve().parents[1])
    out = _run("sac_training", "--episodes", "62", "--rounds", "1", "--against", root)
    res = json.loads(out.splitlines()[-1])
    assert res["identical"] is True and len(res["this"]["digests"]) == 1
    assert res["ms_per_update_ratio"] > 0 and len(res["load"]) == 2


def test_sac_training_digest_sees_one_changed_byte_and_ignores_the_wall_time():
    import torch

    from benchmarks.sac_training import digest

    state = {"wall_s": 1.0, "nets": {"w": torch.zeros(3)}, "rng": [1, (2, 3)]}
    same = {**state, "wall_s": 2.0}
    other = {**state, "nets": {"w": torch.tensor([0.0, 0.0, -0.0])}}
    assert digest(state) == digest(same) != digest(other)


@pytest.mark.parametrize(
    "args",
    [
        ("sim_steps", "--episodes", "3"),
        ("scale", "--sims", "1", "--episodes-per-sim", "3"),
        ("road_queries",),
        ("lookahead", "--seeds", "1", "--rollouts", "2", "--screen", "1", "--holds", "0,30"),
        (
            "lookahead_budget",
            *("--seeds", "1", "--reference", "2:1", "--budgets", "1:1"),
            *("--base", "left=ai,right=human,straight=ai"),
        ),
    ],
    ids=lambda a: a[0],
)
def test_the_other_benchmarks_run(args):
    assert _run(*args).strip()


def _netns_or_skip() -> None:
    from experiments.netns import unavailable_reason

    reason = unavailable_reason()
    if reason:
        pytest.skip(f"scale --hosts netns: {reason}")


def _veths() -> set[str]:
    """The veth devices of the root namespace (the hosts must add none)."""
    done = subprocess.run(["ip", "-o", "link", "show", "type", "veth"], capture_output=True)
    return {line.split(b":")[1].strip().decode() for line in done.stdout.splitlines()}


def _children_of_run(pid: int) -> list[int]:
    """Live processes a benchmark run started: their argv holds its stacks' key prefix."""
    mark = f"stack{pid}p".encode()
    found = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit() and int(entry.name) != os.getpid():
            try:
                if mark in (entry / "cmdline").read_bytes():
                    found.append(int(entry.name))
            except OSError:
                continue
    return found


def test_scale_on_netns_hosts_reconciles_and_leaves_nothing_behind():
    """Simulators and manager on network-namespace hosts, against loopback in the same run:
    both arms reconcile exactly, and no namespace, veth or process outlives the run, neither
    after a clean end nor after a Ctrl-C in the middle of the netns arm."""
    from experiments.netns import owned_by

    _netns_or_skip()
    veths = _veths()
    args = [BENCH, "scale", "--sims", "2", "--episodes-per-sim", "3", "--hosts", "netns"]
    done = subprocess.Popen(
        [*args, "--json"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )
    out, err = done.communicate(timeout=120)
    if done.returncode == 2 and "namespace" in err:
        pytest.skip(f"scale --hosts netns: {err.strip()}")
    assert done.returncode == 0, err[-2000:]
    assert owned_by(done.pid) == [] and _children_of_run(done.pid) == []
    rows = json.loads(out)
    assert [(r["sims"], r["hosts"]) for r in rows] == [(2, "loopback"), (2, "netns")]
    for r in rows:
        assert r["reconciled"] and not r["mismatches"] and r["episodes"] == 6, r
        assert r["decisions"] > 0 and r["ms_per_decision"] > 0
    assert rows[1]["vs_loopback"] > 0

    # Interrupted while its programs run on the hosts: everything is removed all the same.
    run = subprocess.Popen(
        [*args[:5], "9", *args[6:]], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )
    try:
        assert run.stdout is not None
        while "N=2 loopback" not in (line := run.stdout.readline()):
            assert line, run.stderr.read() if run.stderr else ""
        deadline = time.monotonic() + 30
        while not any(
            subprocess.run(["ip", "netns", "pids", ns], capture_output=True).stdout
            for ns in owned_by(run.pid)
            if not ns.endswith("hub")
        ):
            assert time.monotonic() < deadline, "no program started on a netns host"
            time.sleep(0.05)
        run.send_signal(signal.SIGINT)
        assert run.wait(60) == 130
    finally:
        if run.poll() is None:
            run.kill()
            run.wait()
    assert "interrupted" in (run.stderr.read() if run.stderr else "")
    assert owned_by(run.pid) == [] and _children_of_run(run.pid) == []
    assert _veths() <= veths


def test_the_delay_relay_delays_each_way_and_keeps_every_byte_in_order():
    """experiments/delay_relay.py (scale --delay-by relay): what goes through comes back whole
    and in order, never sooner than the delay each way (a lower bound: no speed is timed)."""
    import socket
    import threading

    from experiments.processes import free_port

    def echo(server: socket.socket) -> None:
        conn, _ = server.accept()
        with conn:
            while data := conn.recv(65536):
                conn.sendall(data)

    with socket.create_server(("127.0.0.1", 0)) as server:
        threading.Thread(target=echo, args=(server,), daemon=True).start()
        port = free_port()
        to = f"127.0.0.1:{server.getsockname()[1]}"
        relay_args = ["--listen", f"127.0.0.1:{port}", "--to", to, "--delay-ms", "40"]
        relay = subprocess.Popen(
            [sys.executable, "-m", "experiments.delay_relay", *relay_args],
            stderr=subprocess.PIPE,
            text=True,
        )
        try:
            assert relay.stderr is not None and "relay: ready" in relay.stderr.readline()
            with socket.create_connection(("127.0.0.1", port), timeout=10) as conn:
                sent = bytes(range(256)) * 40
                t0 = time.monotonic()
                for k in range(0, len(sent), 1000):
                    conn.sendall(sent[k : k + 1000])
                got = b""
                while len(got) < len(sent):
                    got += conn.recv(65536)
                assert time.monotonic() - t0 >= 0.08
            assert got == sent
            relay.send_signal(signal.SIGINT)
            assert relay.wait(10) == 0
        finally:
            if relay.poll() is None:
                relay.kill()
                relay.wait()


def test_scale_runs_loopback_first_in_every_round_and_pairs_relay_arms_by_round():
    from benchmarks.scale_rows import LOOPBACK, Arm, against_relay_0, schedule
    from experiments.netns import plan

    arms = [LOOPBACK, Arm("netns"), Arm("netns", 0, relay=True), Arm("netns", 5, relay=True)]
    order = schedule([1, 4], arms, 3)
    assert len(order) == 2 * 3 * 4
    for k in range(0, len(order), 4):
        n, r, arm = order[k]
        assert arm == LOOPBACK and {a for _, _, a in order[k : k + 4]} == set(arms)
        assert all((m, q) == (n, r) for m, q, _ in order[k : k + 4])
    assert len({order[k + 1][2] for k in range(0, 12, 4)}) == 3  # the others rotate

    def row(r: int, delay: float, eps: float) -> dict:
        return {"sims": 1, "round": r, "relay": True, "delay_ms": delay, "episodes_per_s": eps} | {
            "ms_per_decision": 60 / eps
        }

    out = against_relay_0([row(0, 5, 2.0), row(0, 0, 10.0), row(1, 0, 5.0), row(1, 5, 2.0)])
    assert [r.get("vs_relay_0") for r in out] == [0.2, None, None, 0.4]
    assert out[0]["added_ms_per_decision"] == 24.0

    links = plan(["manager", *(f"sim-{i}" for i in range(249))], 77, "hbns4194304xabcdef")
    assert len({ln.ip for ln in links} | {ln.hub_ip for ln in links}) == 2 * 250
    assert len({ln.hub_dev for ln in links}) == len({ln.netns for ln in links}) == 250
    assert all(len(ln.hub_dev) <= 15 and len(ln.dev) <= 15 for ln in links)  # IFNAMSIZ
    with pytest.raises(ValueError, match="distinct"):
        plan(["sim-0", "sim-0"], 77, "t")
    with pytest.raises(ValueError, match="between 1 and 250"):
        plan([f"sim-{i}" for i in range(251)], 77, "t")


def test_a_budgets_paired_episode_is_the_lookahead_with_that_budget():
    """Where a smaller budget chooses otherwise than the reference, the budget-precision
    benchmark runs it on from there: its outcome must be that of the lookahead run with that
    budget from the start (a seed found to diverge under both budgets)."""
    from benchmarks.lookahead_budget import paired_episode
    from sim_server.episodes import Episode, Scenario
    from sim_server.references import LookaheadBudget, lookahead
    from sim_server.teams import load_team

    scenario, team = Scenario(), load_team("night1_colorblind1")
    ref = LookaheadBudget(6, 3, holds=(0, 10))
    budgets = [LookaheadBudget(1, 1, holds=(0, 10)), LookaheadBudget(2, 2, holds=(0, 10))]

    def episode() -> Episode:
        return Episode(scenario, team, "left", 1_500_000, "on_onset")

    paired = paired_episode(episode(), "ai", ref, budgets)
    assert paired["ref"] == lookahead(episode(), "ai", ref).result.outcome
    assert all(paired["differ"])
    for budget, outcome in zip(budgets, paired["budgets"], strict=True):
        assert outcome == lookahead(episode(), "ai", budget).result.outcome
