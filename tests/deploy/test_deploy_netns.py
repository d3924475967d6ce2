"""Across real network hosts: Linux network namespaces joined by veth pairs
(``experiments/netns.py``), a router on the hub, two simulators on one host, the manager on
another.

    hub (router)  10.77.1.1 <-veth-> 10.77.1.2  sims host
                  10.77.2.1 <-veth-> 10.77.2.2  manager host

There is no route between the simulators' and the manager's hosts (no forwarding, no default
route), so the only way their messages can meet is through the router, which runs the ACL
config; the test checks that isolation before it relies on it. The namespaces are created and
removed by the test itself; it skips, saying why, where they cannot be created (not root, no
iproute2, no CAP_SYS_ADMIN in a container).
"""

from __future__ import annotations

import subprocess
import sys
from collections.abc import Iterator

import pytest

from experiments.netns import Hosts, NetnsUnavailable
from experiments.topology import manager_summary, parse_stats


@pytest.fixture
def hosts() -> Iterator[Hosts]:
    made = Hosts(["sim", "manager"])
    try:
        made.open()
    except NetnsUnavailable as exc:
        pytest.skip(f"network-namespace test: {exc}")
    try:
        yield made
    finally:
        made.close()


def test_router_simulators_and_manager_on_three_hosts(hosts, stacks) -> None:
    wrap = {"router": hosts.wrap(), "sim": hosts.wrap("sim"), "manager": hosts.wrap("manager")}
    # The simulators' host cannot reach the manager's host except through the router.
    assert not hosts.reachable("sim", hosts.address("manager"))
    probe = subprocess.run(
        [
            *wrap["sim"],
            sys.executable,
            "-c",
            "import socket; "
            f"socket.create_connection(('{hosts.address('manager')}', 9), timeout=1)",
        ],
        capture_output=True,
        text=True,
        timeout=20,
        check=False,
    )
    assert probe.returncode != 0 and "unreachable" in probe.stderr, probe.stderr
    stack = stacks(acl=True, port=7447, wrap=wrap)
    stack.router(listen_host="0.0.0.0")
    mgr = stack.manager("random", connect_host=hosts.hub_address("manager"))
    sims = [
        stack.sim(
            sid,
            seeds=seeds,
            tasks="left,right",
            results=stack.log_dir / f"{sid}.jsonl",
            connect_host=hosts.hub_address("sim"),
        )
        for sid, seeds in (("sim-0", "0:2"), ("sim-1", "2:4"))
    ]
    for sim in sims:
        assert sim.popen.wait(60) == 0, sim.err()[-2000:]
    assert mgr.stop(30) == 0
    summary = manager_summary(mgr.err())
    stats = [parse_stats(s.err(), "SimulatorStats") for s in sims]
    assert summary["ended"] == 8 and summary["dropped"] == 0
    assert summary["link"]["replies"] == sum(s["accepted"] for s in stats) > 0
    assert all(s["requests"] == s["accepted"] for s in stats)
