"""Access control on real processes: the router of deploy/router.json5.

* a session without credentials, or with a wrong password, cannot connect;
* a process with valid credentials of another identity (a simulator, an observer) that hears a
  simulator's events and answers them, claiming to be the manager, never gets a delegation
  through: the simulator does not even *see* it (no duplicate, no foreign, no stale), while the
  legitimate manager's delegations are all accepted. The same forger with the manager's
  credentials does get through: the control that shows the test can fail;
* only simulator identities may publish intervention events, each only under its own sim id.
"""

from __future__ import annotations

import importlib.util
import json
import sys
import time
from pathlib import Path

import pytest
import zenoh

from experiments.topology import DEPLOY, client_config, parse_stats

# deploy/generate.py is a script beside the configs it writes, not a package module.
_spec = importlib.util.spec_from_file_location("deploy_generate", DEPLOY / "generate.py")
generate = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(generate)

TOOL = Path(__file__).with_name("zenoh_tool.py")


def client(
    endpoint: str, identity: str | None, password: str | None = None, deploy: Path = DEPLOY
) -> zenoh.Session:
    cfg = (
        zenoh.Config.from_file(str(client_config(identity, deploy))) if identity else zenoh.Config()
    )
    if password is not None:
        cfg.insert_json5("transport/auth/usrpwd/password", json.dumps(password))
    cfg.insert_json5("mode", '"client"')
    cfg.insert_json5("connect/endpoints", json.dumps([endpoint]))
    cfg.insert_json5("scouting/multicast/enabled", "false")
    return zenoh.open(cfg)


def tool(stack, name: str, identity: str, *args: str):
    argv = [sys.executable, str(TOOL), *args, "--connect", stack.endpoint()]
    argv += ["--prefix", stack.prefix, "--zenoh-config", str(client_config(identity, stack.deploy))]
    proc = stack.start(name, argv)
    proc.wait_text("zenoh_tool: ready", 15.0)
    return proc


def test_no_credentials_or_a_wrong_password_cannot_connect(stacks) -> None:
    stack = stacks()
    stack.router()
    with pytest.raises(zenoh.ZError):
        client(stack.endpoint(), None)
    with pytest.raises(zenoh.ZError):
        client(stack.endpoint(), "manager", password="not-the-password")
    client(stack.endpoint(), "observer").close()  # and valid credentials do connect


@pytest.mark.parametrize("identity", ["sim-1", "observer", "manager"])
def test_only_the_manager_identity_gets_delegations_to_a_simulator(stacks, identity) -> None:
    stack = stacks()
    stack.router()
    mgr = stack.manager("always-human")
    forger = tool(stack, "forger", identity, "forge", "--sim-id", "sim-0", "--driver", "ai")
    results = stack.log_dir / "sim-0.jsonl"
    sim = stack.sim("sim-0", seeds="0:1", tasks="left,right", results=results)
    assert sim.popen.wait(60) == 0, sim.err()[-2000:]
    forger.stop()
    mgr.stop()
    st = parse_stats(sim.err(), "SimulatorStats")
    assert "zenoh_tool: sent 0" not in forger.err(), "the forger heard no event to answer"
    decisions = [
        d
        for line in results.read_text().splitlines()
        if (rec := json.loads(line))["type"] == "episode"
        for d in rec["decisions"]
    ]
    assert st["requests"] == st["accepted"] == len(decisions) > 0
    if identity == "manager":  # the control: with the manager's credentials it gets through
        assert st["duplicates"] > 0 or "ai" in decisions, st
        return
    assert set(decisions) == {"human"}, decisions
    assert (st["duplicates"], st["foreign"], st["stale"], st["late"]) == (0, 0, 0, 0), st


def test_only_simulators_may_publish_interventions(stacks) -> None:
    stack = stacks()
    stack.router()
    heard: list[str] = []
    listener = client(stack.endpoint(), "observer")
    try:
        listener.declare_subscriber(
            f"{stack.prefix}/sim/*/event", lambda s: heard.append(str(s.key_expr))
        )
        for identity in ("manager", "observer", "sim-2"):
            key = f"{stack.prefix}/sim/{identity}/event"
            pub = tool(stack, f"pub-{identity}", identity, "publish", "--key", key, "--count", "5")
            assert pub.popen.wait(30) == 0
            assert "zenoh_tool: sent 5" in pub.err()
        deadline = time.monotonic() + 2.0
        while len(heard) < 5 and time.monotonic() < deadline:
            time.sleep(0.02)
    finally:
        listener.close()
    assert heard == [f"{stack.prefix}/sim/sim-2/event"] * 5


@pytest.fixture(scope="module")
def generated(tmp_path_factory) -> Path:
    """A deployment for 7 simulators with random passwords, as ``deploy/generate.py`` writes it."""
    out = tmp_path_factory.mktemp("deploy7")
    assert generate.main(["--sims", "7", "--out", str(out)]) == 0
    return out


@pytest.mark.parametrize(
    ("where", "own", "other"), [("checked-in", "sim-1", "sim-2"), ("generated", "sim-6", "sim-5")]
)
def test_a_simulator_identity_speaks_for_its_own_sim_id_only(
    stacks, generated, where, own, other
) -> None:
    """A simulator's credentials may not publish another's events, nor hold its tokens: in the
    checked-in deployment and in one generated for more simulators."""
    deploy = DEPLOY if where == "checked-in" else generated
    stack = stacks(deploy=deploy)
    stack.router()
    heard: list[str] = []
    tokens: list[str] = []
    listener = client(stack.endpoint(), "observer", deploy=deploy)
    try:
        listener.declare_subscriber(
            f"{stack.prefix}/sim/*/event", lambda s: heard.append(str(s.key_expr))
        )
        listener.liveliness().declare_subscriber(
            f"{stack.prefix}/alive/sim/**", lambda s: tokens.append(str(s.key_expr))
        )
        for target in (other, own):
            key = f"{stack.prefix}/sim/{target}/event"
            pub = tool(stack, f"pub-{own}-{target}", own, "publish", "--key", key, "--count", "3")
            assert pub.popen.wait(30) == 0
            assert "zenoh_tool: sent 3" in pub.err()
        forger = client(stack.endpoint(), own, deploy=deploy)
        try:
            forger.liveliness().declare_token(f"{stack.prefix}/alive/sim/{other}/instance/x")
            forger.liveliness().declare_token(f"{stack.prefix}/alive/sim/{own}/instance/y")
            deadline = time.monotonic() + 2.0
            while (len(heard) < 3 or not tokens) and time.monotonic() < deadline:
                time.sleep(0.02)
            time.sleep(0.3)
        finally:
            forger.close()
    finally:
        listener.close()
    assert heard == [f"{stack.prefix}/sim/{own}/event"] * 3
    assert tokens[:1] == [f"{stack.prefix}/alive/sim/{own}/instance/y"]
    assert f"{stack.prefix}/alive/sim/{other}/instance/x" not in tokens


def test_the_checked_in_deployment_is_the_generators_output(tmp_path) -> None:
    """One definition of the ACL: deploy/ is ``generate.py --sims 4 --demo``, byte for byte."""
    want = generate.files(4, demo=True)
    for rel, text in want.items():
        assert (DEPLOY / rel).read_text() == text, rel
    assert sorted(p.name for p in (DEPLOY / "clients").iterdir()) == sorted(
        Path(rel).name for rel in want if rel.startswith("clients/")
    )


def test_generated_passwords_are_random_and_private(generated) -> None:
    users = dict(line.split(":", 1) for line in (generated / "credentials.txt").read_text().split())
    assert sorted(users) == sorted(generate.identities(7))
    assert len(set(users.values())) == len(users) and all(len(p) >= 24 for p in users.values())
    assert (generated / "credentials.txt").stat().st_mode & 0o077 == 0


def test_the_generator_refuses_bad_input_in_one_line(tmp_path, capsys) -> None:
    assert generate.main(["--sims", "0", "--out", str(tmp_path / "a")]) == 2
    assert generate.main(["--sims", "2", "--out", str(tmp_path / "b")]) == 0
    assert generate.main(["--sims", "2", "--out", str(tmp_path / "b")]) == 2  # exists: no --force
    (tmp_path / "file").write_text("")
    assert generate.main(["--sims", "2", "--out", str(tmp_path / "file")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 3 and all(line.startswith("generate: ") for line in err), err
    assert "--sims must be 1.." in err[0] and "--force" in err[1]
