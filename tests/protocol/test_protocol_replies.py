"""Where a simulator's delegations wait (protocol/replies.py): a Zenoh FIFO read by the
simulator's own thread at each wait, and by a helper thread while it blocks or nobody waits.
Real SimulatorLink, real Zenoh sessions, a hand-driven fake manager."""

from __future__ import annotations

import threading
import time

import zenoh
from protocol_testlib import Net, make_event, make_test_hello, wait_until

from protocol.messages import Delegation
from protocol.replies import CAPACITY
from protocol.simulator_link import SimulatorLink

BLOCK = zenoh.CongestionControl.BLOCK


def helpers(sim_id: str) -> list[threading.Thread]:
    return [t for t in threading.enumerate() if t.name == f"{sim_id}-replies"]


def test_a_reply_that_came_while_the_simulator_stepped_is_taken_at_its_wait(
    net: Net, peer: zenoh.Session
) -> None:
    """Replies arrive while the simulator does something else (it steps the other episodes);
    each wait finds its own, whatever order they came in and are waited for in."""
    pub = peer.declare_publisher(net.keys.delegation("sim-a"), congestion_control=BLOCK)
    token = peer.liveliness().declare_token(net.keys.alive_manager("fake"))
    hello = make_test_hello().replace(concurrent=4)
    with SimulatorLink(net.session, net.keys, hello) as sim:
        assert sim.wait_for_manager(5.0)
        for episode in range(4):
            sim.post(make_event(0, episode=episode))
        for episode in (3, 1, 0, 2):
            pub.put(Delegation("sim-a", episode, 0, "ai", "fake", run=sim.hello.run).encode())
        time.sleep(0.2)  # "stepping": every reply is in before the first wait
        for episode in (2, 0, 3, 1):
            assert sim.wait(episode, 0) == Delegation(
                "sim-a", episode, 0, "ai", "fake", run=sim.hello.run
            )
        assert (sim.stats.accepted, sim.stats.stale) == (4, 0)
    token.undeclare()


def test_replies_nobody_waits_for_are_read_and_counted_and_never_stop_the_link(
    net: Net, peer: zenoh.Session
) -> None:
    """More unsolicited replies than the FIFO holds, while the simulator waits for nothing:
    the helper reads them (each counted stale), so Zenoh's reception never stops at a full
    FIFO: a manager that appears after the flood is seen, and its answer taken."""
    pub = peer.declare_publisher(net.keys.delegation("sim-a"), congestion_control=BLOCK)
    n = 3 * CAPACITY
    with SimulatorLink(net.session, net.keys, make_test_hello()) as sim:
        run = sim.hello.run
        for i in range(n):
            pub.put(Delegation("sim-a", 1000 + i, 0, "ai", "fake", run=run).encode())
        token = peer.liveliness().declare_token(net.keys.alive_manager("late"))
        assert sim.wait_for_manager(5.0)
        assert wait_until(lambda: sim.stats.stale == n, timeout_s=10.0)
        sim.post(make_event(0))
        pub.put(Delegation("sim-a", 0, 0, "human", "late", run=run).encode())
        assert sim.wait(0, 0) == Delegation("sim-a", 0, 0, "human", "late", run=run)
        token.undeclare()


def test_the_helper_thread_ends_with_the_link_or_with_its_session(net: Net) -> None:
    with SimulatorLink(net.session, net.keys, make_test_hello(sim_id="sim-h1")):
        assert len(helpers("sim-h1")) == 1
    assert wait_until(lambda: not helpers("sim-h1"))
    session = net.open_peer()
    link = SimulatorLink(session, net.keys, make_test_hello(sim_id="sim-h2"))
    assert len(helpers("sim-h2")) == 1
    session.close()  # under the open link: the helper must not run on (nor hold up the exit)
    assert wait_until(lambda: not helpers("sim-h2"), timeout_s=5.0)
    link.close()
