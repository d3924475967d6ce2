"""Across real network hosts: three Linux network namespaces joined by veth
pairs, a router on one, two simulators on another, the manager on a third.

    router ns  10.231.1.1 <-veth-> 10.231.1.2  sims ns
               10.231.2.1 <-veth-> 10.231.2.2  manager ns

There is no route between the simulators' and the manager's namespaces (no forwarding, no
default route), so the only way their messages can meet is through the router, which runs the
ACL config; the test checks that isolation before it relies on it. The namespaces are created
and removed by the test itself; it skips, saying why, where they cannot be created (not root,
no iproute2, no CAP_SYS_ADMIN in a container).
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from collections.abc import Iterator

import pytest

from experiments.topology import manager_summary, parse_stats


def ip(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(["ip", *args], capture_output=True, text=True, timeout=10, check=False)


@pytest.fixture
def namespaces() -> Iterator[dict[str, str]]:
    if shutil.which("ip") is None:
        pytest.skip("network-namespace test: iproute2 (`ip`) is not installed")
    if os.geteuid() != 0:
        pytest.skip("network-namespace test: needs root to create namespaces (ip netns add)")
    tag = f"hdt{os.getpid() % 100000}"
    names = {"router": f"{tag}r", "sim": f"{tag}s", "manager": f"{tag}m"}
    created: list[str] = []
    try:
        for ns in names.values():
            r = ip("netns", "add", ns)
            if r.returncode != 0:
                pytest.skip(
                    f"network-namespace test: cannot create a namespace: {r.stderr.strip()}"
                )
            created.append(ns)
        steps = [
            (
                "link",
                "add",
                "vs0",
                "netns",
                names["router"],
                "type",
                "veth",
                "peer",
                "name",
                "vs1",
                "netns",
                names["sim"],
            ),
            (
                "link",
                "add",
                "vm0",
                "netns",
                names["router"],
                "type",
                "veth",
                "peer",
                "name",
                "vm1",
                "netns",
                names["manager"],
            ),
            ("-n", names["router"], "addr", "add", "10.231.1.1/24", "dev", "vs0"),
            ("-n", names["sim"], "addr", "add", "10.231.1.2/24", "dev", "vs1"),
            ("-n", names["router"], "addr", "add", "10.231.2.1/24", "dev", "vm0"),
            ("-n", names["manager"], "addr", "add", "10.231.2.2/24", "dev", "vm1"),
        ]
        for ns, dev in (
            (names["router"], "vs0"),
            (names["router"], "vm0"),
            (names["sim"], "vs1"),
            (names["manager"], "vm1"),
        ):
            steps.append(("-n", ns, "link", "set", dev, "up"))
        for ns in names.values():
            steps.append(("-n", ns, "link", "set", "lo", "up"))
        for step in steps:
            r = ip(*step)
            if r.returncode != 0:
                pytest.skip(
                    f"network-namespace test: `ip {' '.join(step)}` failed: {r.stderr.strip()}"
                )
        yield names
    finally:
        for ns in created:  # deleting a namespace deletes its end of every veth pair
            ip("netns", "del", ns)


def test_router_simulators_and_manager_on_three_hosts(stacks, namespaces) -> None:
    wrap = {role: ["ip", "netns", "exec", ns] for role, ns in namespaces.items()}
    # The simulators' host cannot reach the manager's host except through the router.
    probe = subprocess.run(
        [
            *wrap["sim"],
            sys.executable,
            "-c",
            "import socket; socket.create_connection(('10.231.2.2', 9), timeout=1)",
        ],
        capture_output=True,
        text=True,
        timeout=20,
        check=False,
    )
    assert probe.returncode != 0 and "unreachable" in probe.stderr, probe.stderr
    stack = stacks(acl=True, port=7447, wrap=wrap)
    stack.router(listen_host="0.0.0.0")
    mgr = stack.manager("random", connect_host="10.231.2.1")
    sims = [
        stack.sim(
            sid,
            seeds=seeds,
            tasks="left,right",
            results=stack.log_dir / f"{sid}.jsonl",
            connect_host="10.231.1.1",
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
