"""Runs: each simulator process picks a run id, puts it in its hello and every event, and a
manager echoes it in its delegation. So a delegation meant for another run of the same sim id
(a process that has since restarted) never applies, and a restarted simulator's episodes,
numbered from 0 again, are not taken for replays. Real Zenoh sessions."""

from __future__ import annotations

import contextlib
import threading

import zenoh
from protocol_testlib import Net, make_event, make_test_hello, wait_until

from protocol.manager_link import ManagerLink
from protocol.messages import Delegation, Hello, Intervention
from protocol.simulator_link import SimulatorLink

BLOCK = zenoh.CongestionControl.BLOCK


def first_exchange(net: Net, peer):
    """A pull-mode manager, a simulator waiting on its first request (in a thread), and a third
    peer that hears them both: what the delegation tests put their answers through."""
    stack = contextlib.ExitStack()
    manager = stack.enter_context(ManagerLink(peer, net.keys, "m1"))
    sim = stack.enter_context(SimulatorLink(net.session, net.keys, make_test_hello()))
    other = stack.enter_context(net.open_peer())
    assert sim.wait_for_manager(5.0)
    answer: list = []
    t = threading.Thread(target=lambda: answer.append(sim.request(make_event(0), 5.0)))
    t.start()
    stack.callback(t.join, 5.0)
    got = manager.recv(5.0)
    assert got is not None and wait_until(lambda: bool(other.info.peers_zid()))
    return stack, manager, sim, other, got, t, answer


def test_every_event_carries_the_run_and_each_process_has_its_own(net: Net, peer) -> None:
    seen: list[Intervention] = []

    def handler(hello: Hello, event: Intervention) -> str | None:
        seen.append(event)
        return None if event.terminal else hello.drivers[0]

    with ManagerLink(peer, net.keys, "m1", handler):
        runs = []
        for _ in range(2):
            with SimulatorLink(net.session, net.keys, make_test_hello()) as sim:
                assert sim.wait_for_manager(5.0)
                reply = sim.request(make_event(0))  # built without a run: the link stamps it
                assert reply is not None and reply.run == sim.hello.run
                runs.append(sim.hello.run)
        assert len(set(runs)) == 2 and all(r and len(r) == 12 for r in runs)
        # The second run's episode 0 is a new episode, not a replay of the first run's.
        assert [e.run for e in seen] == runs


def test_a_delegation_for_another_run_is_never_applied(net: Net, peer) -> None:
    stack, manager, sim, other, got, t, answer = first_exchange(net, peer)
    with stack:
        assert got.event.run == sim.hello.run
        # The same exchange (episode 0, seq 0) answered for an earlier run of this sim id.
        stale = Delegation("sim-a", 0, 0, "ai", "m1", run="earlier0run1")
        other.put(net.keys.delegation("sim-a"), stale.encode(), congestion_control=BLOCK)
        assert wait_until(lambda: sim.stats.stale == 1)
        assert t.is_alive()  # still waiting: the stale answer settled nothing
        manager.reply(got.event, "human")
        t.join(5.0)
        assert answer == [Delegation("sim-a", 0, 0, "human", "m1", run=sim.hello.run)]


def test_a_delegation_without_a_run_is_still_accepted(net: Net, peer) -> None:
    """Managers of earlier releases do not echo the run (an optional field): still answered."""
    stack, _, _, old, _, t, answer = first_exchange(net, peer)
    with stack:
        plain = Delegation("sim-a", 0, 0, "ai", "m1")
        old.put(net.keys.delegation("sim-a"), plain.encode(), congestion_control=BLOCK)
        t.join(5.0)
        assert answer == [plain]


def test_an_event_of_another_run_does_not_fit_the_believed_hello(net: Net, peer) -> None:
    """A forged event with another run is not handed on as this run's (the manager asks the
    simulator's queryable, whose hello it does not fit), and the simulator goes on."""
    seen: list[Intervention] = []

    def handler(hello: Hello, event: Intervention) -> str | None:
        seen.append(event)
        return hello.drivers[0]

    with (
        ManagerLink(peer, net.keys, "m1", handler) as manager,
        SimulatorLink(net.session, net.keys, make_test_hello()) as sim,
        net.open_peer() as forger,
    ):
        assert sim.wait_for_manager(5.0)
        assert sim.request(make_event(0)) is not None
        assert wait_until(lambda: bool(forger.info.peers_zid()))
        fake = make_event(1).replace(run="forged0run00")

        def forged_and_rejected() -> bool:
            # put again until heard: a new peer's first put can precede its routes (the
            # manager's subscription reaching it), and is then dropped, not rejected
            forger.put(net.keys.event("sim-a"), fake.encode(), congestion_control=BLOCK)
            return manager.stats.rejected >= 1

        assert wait_until(forged_and_rejected)
        assert [e.run for e in seen] == [sim.hello.run]
        assert sim.request(make_event(1)) is not None
        assert [e.seq for e in seen] == [0, 1]
