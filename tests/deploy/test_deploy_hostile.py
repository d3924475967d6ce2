"""A hostile peer against the real programs, under each documented defence: it may spoil only
its own messages.

Two simulators (sim-0, sim-1) are managed by one ``manager-agent`` whose every decision is a
function of (sim id, episode, seq) (``keyed_manager.py``), while ``hostile_peer.py`` runs every
probe at once: forged hellos, a mute hello queryable, ghost simulators, mutated and replayed
copies of the real events, forged delegations (for the exchange in flight, other runs, no run),
2 MB payloads, forged instance and manager tokens, forged errors. Under each defence:

* **shared secret**: ``--auth-key-file`` on the programs, the attacker without it, on an open
  router (anyone may put anything) and in peer mode (no router; the attacker a peer too);
* **router with ACL**: user/password and ``deploy/router.json5``; the attacker holds a
  simulator's credentials (sim-3) and no secret is used;
* and the control, **no defence** (an open router, no secret): there the same peer does stop a
  simulator (a forged instance token is believed), which shows the test can fail.

Asserted: each attacked simulator finishes every episode, with no aborted attempt; its results
file parses and matches its run header; every decision it applied is the one the manager made
for that very simulator, episode and seq; and the manager's own record of the episodes (its
learning data) is the results files': the same episodes, outcomes and decision counts.
"""

from __future__ import annotations

import json
import secrets
import sys
from pathlib import Path

import pytest

from experiments.processes import program
from experiments.topology import client_config, manager_summary, parse_stats

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
from keyed_manager import keyed_driver  # noqa: E402

SIMS = ("sim-0", "sim-1")
SEEDS, TASKS = "0:3", "left,right,straight"
EPISODES = 3 * 3


def start_attacker(stack, identity: str | None):
    argv = [sys.executable, str(HERE / "hostile_peer.py"), "--connect", stack.endpoint()]
    argv += ["--prefix", stack.prefix, "--targets", ",".join(SIMS)]
    if identity is not None:
        argv += ["--zenoh-config", str(client_config(identity, stack.deploy))]
    proc = stack.start("attacker", argv)
    proc.wait_text("hostile_peer: ready", 20.0)
    return proc


def start_peers(stack, manager_args: list[str], sim_args: list[str], tmp_path: Path):
    """Peer mode, no router: the manager listens, the simulators and the attacker connect to it
    (gossip then meshes them: the attacker reaches every peer directly)."""
    endpoint = stack.endpoint()
    common = ["--mode", "peer", "--prefix", stack.prefix]
    mgr_argv = [program("manager-agent"), *manager_args, "--manager-id", "manager-0", *common]
    mgr = stack.start("manager-0", [*mgr_argv, "--listen", endpoint])
    mgr.wait_text(" serving ", 30.0)
    bad = [sys.executable, str(HERE / "hostile_peer.py"), "--connect", endpoint, "--mode", "peer"]
    attacker = stack.start(
        "attacker", [*bad, "--prefix", stack.prefix, "--targets", ",".join(SIMS)]
    )
    attacker.wait_text("hostile_peer: ready", 20.0)
    sims = {}
    for s in SIMS:
        argv = [program("sim-server"), "--sim-id", s, "--team", "night1_colorblind1", *sim_args]
        argv += ["--seeds", SEEDS, "--tasks", TASKS, "--results", str(tmp_path / f"{s}.jsonl")]
        sims[s] = stack.start(
            s, [*argv, "--accept-from", "manager-0", *common, "--connect", endpoint]
        )
    return mgr, attacker, sims


@pytest.mark.parametrize("defence", ["secret", "secret-peer", "acl", "none"])
def test_a_hostile_peer_spoils_nothing_of_the_others(stacks, tmp_path, defence) -> None:
    env = {"PYTHONPATH": str(HERE)}
    stack = stacks(acl=defence == "acl", env=env)
    auth: list[str] = []
    if defence.startswith("secret"):
        key = tmp_path / "fabric.key"
        key.write_text(secrets.token_hex(32))
        auth = ["--auth-key-file", str(key)]
    log = tmp_path / "manager-episodes.jsonl"
    cfg = tmp_path / "keyed.toml"
    cfg.write_text(f'log_path = "{log}"\n')
    keyed, config = "keyed_manager:KeyedManager", ["--manager-config", str(cfg), *auth]
    if defence == "secret-peer":
        mgr, attacker, sims = start_peers(stack, ["--manager", keyed, *config], auth, tmp_path)
    else:
        stack.router()
        attacker = start_attacker(stack, "sim-3" if defence == "acl" else None)
        mgr = stack.manager(keyed, *config)
        sims = {
            s: stack.sim(s, *auth, seeds=SEEDS, tasks=TASKS, results=tmp_path / f"{s}.jsonl")
            for s in SIMS
        }
    codes = {s: proc.popen.wait(180) for s, proc in sims.items()}
    if defence == "none":  # the control: the test can fail, and a defence is needed
        assert any(codes.values()), "an undefended fabric withstood every probe?"
        return
    for s, proc in sims.items():
        assert codes[s] == 0, f"{s}: {proc.err()[-3000:]}"
    assert attacker.running() and mgr.running()
    code = attacker.stop()
    assert "hostile_peer: sent " in attacker.err(), (code, attacker.err()[-2000:])
    assert mgr.stop(30) == 0
    sent = dict(kv.split("=") for kv in attacker.err().rsplit("hostile_peer: sent ", 1)[1].split())
    assert int(sent.get("mutated", 0)) > 0 and int(sent.get("delegation", 0)) > 0, sent
    assert int(sent.get("hello", 0)) > 0 and int(sent.get("oversized", 0)) > 0, sent

    learned = [json.loads(x) for x in log.read_text().splitlines()]
    assert [r for r in learned if "dropped" in r] == []
    goals = 0
    for s in SIMS:
        lines = [json.loads(x) for x in (tmp_path / f"{s}.jsonl").read_text().splitlines()]
        [header] = [r for r in lines if r["type"] == "run"]
        episodes = [r for r in lines if r["type"] == "episode"]
        assert header["sim_id"] == s and lines[0] is header
        assert [r["outcome"] for r in episodes if r["outcome"] == "aborted"] == []
        assert len(episodes) == EPISODES
        names = list(header["team_spec"]["drivers"])  # the hello's order
        for r in episodes:
            applied = [(seq, d) for seq, _step, _cues, d in r["events"] if d is not None]
            assert applied and all(
                d == keyed_driver(names, s, r["episode"], seq) for seq, d in applied
            ), (s, r["episode"], applied)
        mine = sorted(
            (r["episode"], r["seed"], r["task"], r["outcome"], r["decisions"])
            for r in learned
            if r["sim_id"] == s
        )
        truth = sorted(
            (r["episode"], r["seed"], r["task"], r["outcome"], len(r["decisions"]))
            for r in episodes
        )
        assert mine == truth, s
        goals += sum(r["outcome"] == "goal" for r in episodes)
        st = parse_stats(sims[s].err(), "SimulatorStats")
        assert st["timeouts"] == 0 and st["no_manager"] == 0, st
    summary = manager_summary(mgr.err())
    assert summary["ended"] == len(SIMS) * EPISODES and summary["dropped"] == 0
    assert summary["goals"] == goals
