"""Several exchanges in flight on one SimulatorLink (a simulator running K episodes at once,
protocol/README.md "Concurrent episodes"), against a real ManagerLink over real Zenoh sessions."""

from __future__ import annotations

import threading
import time

import pytest
import zenoh
from protocol_testlib import Net, make_event, make_test_hello, wait_until

from protocol.manager_link import ManagerLink
from protocol.messages import Delegation, Hello, Intervention
from protocol.simulator_link import NoManagerError, SimulatorLink

BLOCK = zenoh.CongestionControl.BLOCK


def concurrent_hello(k: int, timeout_s: float = 2.0) -> Hello:
    return make_test_hello(timeout_s=timeout_s).replace(concurrent=k)


def test_the_hello_announces_concurrency_and_one_at_a_time_sends_what_it_always_sent() -> None:
    one = make_test_hello()
    assert one.episodes_at_once == 1
    assert b"concurrent" not in one.encode()  # K = 1: not on the wire, byte for byte as before
    four = concurrent_hello(4)
    assert four.episodes_at_once == 4 and four.to_wire()["concurrent"] == 4


def test_posted_exchanges_are_answered_each_by_its_own_first_valid_delegation(
    net: Net, peer: zenoh.Session
) -> None:
    """Four episodes interleaved, as a concurrent simulator posts them: the manager hands on
    every event (none is taken for a replay), each exchange gets its own answer, whatever
    order it is waited for in; a copy of an event is still a replay."""
    seen: list[tuple[int, int]] = []

    def handler(hello: Hello, event: Intervention) -> str | None:
        seen.append((event.episode, event.seq))
        return None if event.terminal else ("human", "ai")[event.episode % 2]

    with (
        ManagerLink(peer, net.keys, "m1", handler) as manager,
        SimulatorLink(net.session, net.keys, concurrent_hello(4)) as sim,
    ):
        assert sim.wait_for_manager(5.0)
        for seq in (0, 1):
            for episode in range(4):
                sim.post(make_event(seq, episode=episode))
            assert sorted(sim.waiting()) == [(e, seq) for e in range(4)]
            for episode in (2, 0, 3, 1):  # any order
                d = sim.wait(episode, seq)
                assert d == Delegation(
                    "sim-a", episode, seq, ("human", "ai")[episode % 2], "m1", run=sim.hello.run
                )
        with pytest.raises(RuntimeError, match="4 exchange"):
            for episode in range(5):  # one more than the hello allows
                sim.post(make_event(2, episode=episode))
        for episode in range(4):
            assert sim.wait(episode, 2) is not None
        for episode in range(4):
            sim.publish(make_event(3, episode=episode, terminal=True, outcome="goal"))
        sim.publish(make_event(1, episode=0))  # a copy of an event already handed on
        sim.publish(make_event(0, episode=4))  # a new episode: handed on
        assert wait_until(lambda: len(seen) == 17)
        time.sleep(0.1)
        assert manager.stats.replayed == 1
        assert seen[:4] == [(e, 0) for e in range(4)] and seen[-1] == (4, 0)
        st = sim.stats
        # the answer to episode 4's start, published without an exchange, is stale
        assert (st.requests, st.accepted, st.timeouts, st.duplicates, st.stale) == (12, 12, 0, 0, 1)


def test_duplicates_late_and_stale_with_several_in_flight(net: Net, peer: zenoh.Session) -> None:
    """A fake manager answers by hand: the first valid reply per exchange wins, a second one
    is a duplicate, a reply after its exchange gave up is late, one never asked is stale."""
    pub = peer.declare_publisher(net.keys.delegation("sim-a"), congestion_control=BLOCK)
    token = None
    with SimulatorLink(net.session, net.keys, concurrent_hello(3, timeout_s=0.3)) as sim:
        token = peer.liveliness().declare_token(net.keys.alive_manager("fake"))
        assert sim.wait_for_manager(5.0)
        run = sim.hello.run

        def answer(episode: int, driver: str) -> None:
            pub.put(Delegation("sim-a", episode, 0, driver, "fake", run=run).encode())

        for episode in range(3):
            sim.post(make_event(0, episode=episode))
        answer(1, "ai")
        answer(1, "human")  # a second one for the same exchange
        answer(0, "human")
        answer(9, "ai")  # never asked
        assert wait_until(lambda: sim.stats.duplicates == 1 and sim.stats.stale == 1)
        assert sim.wait(1, 0) == Delegation("sim-a", 1, 0, "ai", "fake", run=run)
        assert sim.wait(0, 0) == Delegation("sim-a", 0, 0, "human", "fake", run=run)
        assert sim.wait(2, 0) is None  # its reply timeout (counted from the post) ran out
        answer(2, "ai")  # after the exchange gave up
        assert wait_until(lambda: sim.stats.late == 1)
        with pytest.raises(KeyError):
            sim.wait(2, 0)  # closed
        st = sim.stats
        assert (st.requests, st.accepted, st.timeouts) == (3, 2, 1)
        assert (st.duplicates, st.late, st.stale) == (1, 1, 1)
    token.undeclare()


def test_a_vanished_manager_ends_every_exchange_in_flight(net: Net, peer: zenoh.Session) -> None:
    token = peer.liveliness().declare_token(net.keys.alive_manager("gone"))
    with SimulatorLink(net.session, net.keys, concurrent_hello(3, timeout_s=30.0)) as sim:
        assert sim.wait_for_manager(5.0)
        for episode in range(3):
            sim.post(make_event(0, episode=episode))
        threading.Timer(0.2, token.undeclare).start()
        t0 = time.monotonic()
        for episode in range(3):
            with pytest.raises(NoManagerError, match="vanished"):
                sim.wait(episode, 0)
        assert time.monotonic() - t0 < 5.0, "not the 30 s reply timeout"
        assert sim.stats.no_manager == 3 and sim.waiting() == []
        sim.post(make_event(1, episode=0))  # no manager: published, and raises when waited for
        with pytest.raises(NoManagerError, match="no manager alive"):
            sim.wait(0, 1)
