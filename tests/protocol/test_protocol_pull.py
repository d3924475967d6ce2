"""The manager link's pull mode (no handler): ``recv`` / ``recv_all`` / ``reply``, on real Zenoh
sessions; the mode ``manager-agent --batch`` and the remote Gymnasium env are built on."""

from __future__ import annotations

import threading

import pytest
import zenoh
from protocol_testlib import Net, make_event, make_test_hello, wait_until

from protocol.link import LinkClosedError
from protocol.manager_link import ManagerLink
from protocol.messages import Delegation, Hello, Intervention
from protocol.simulator_link import SimulatorLink


def _request_in_thread(sim: SimulatorLink, event: Intervention) -> tuple[threading.Thread, list]:
    answer: list = []
    t = threading.Thread(target=lambda: answer.append(sim.request(event, timeout_s=5.0)))
    t.start()
    return t, answer


def test_recv_then_reply_answers_the_request(net: Net, peer: zenoh.Session) -> None:
    with (
        ManagerLink(peer, net.keys, "m1") as manager,
        SimulatorLink(net.session, net.keys, make_test_hello()) as sim,
    ):
        assert sim.wait_for_manager(5.0)
        assert manager.recv(0.05) is None  # nothing yet: a timeout, not an error
        t, answer = _request_in_thread(sim, make_event(0))
        got = manager.recv(5.0)
        assert got is not None and got.event == make_event(0).replace(run=sim.hello.run)
        assert got.hello == sim.hello
        manager.reply(got.event, "human")
        t.join(5.0)
        assert answer == [Delegation("sim-a", 0, 0, "human", "m1", run=sim.hello.run)]
        sim.publish(make_event(1, terminal=True, outcome="goal"))
        end = manager.recv(5.0)
        assert end is not None and end.event.terminal
        manager.reply(end.event, "human")  # a terminal event's answer is only counted
        st = manager.stats
        assert (st.events, st.terminal_events, st.replies, st.pulls) == (2, 1, 1, 2)


def test_reply_with_an_unknown_driver_sends_nothing(net: Net, peer: zenoh.Session) -> None:
    with (
        ManagerLink(peer, net.keys, "m1") as manager,
        SimulatorLink(net.session, net.keys, make_test_hello()) as sim,
    ):
        assert sim.wait_for_manager(5.0)
        t, answer = _request_in_thread(
            sim,
            make_event(
                0,
            ),
        )
        got = manager.recv(5.0)
        assert got is not None
        manager.reply(got.event, "robot")
        manager.reply(got.event, None)  # abstain
        assert manager.stats.handler_errors == 1 and manager.stats.abstained == 1
        t.join(6.0)
        assert answer == [None] and sim.stats.timeouts == 1


def test_recv_all_takes_every_waiting_event_in_arrival_order(net: Net, peer: zenoh.Session) -> None:
    sims = [SimulatorLink(net.session, net.keys, make_test_hello(f"sim-{i}")) for i in range(3)]
    try:
        with ManagerLink(peer, net.keys, "m1") as manager:
            for sim in sims:
                assert sim.wait_for_manager(5.0)
            waiting = [_request_in_thread(s, make_event(0, sim_id=s.hello.sim_id)) for s in sims]
            assert wait_until(lambda: manager.waiting() == 3)
            batch = manager.recv_all(1.0)
            assert sorted(r.event.sim_id for r in batch) == ["sim-0", "sim-1", "sim-2"]
            for got in batch:
                manager.reply(got.event, got.hello.drivers[1])
            for t, answer in waiting:
                t.join(5.0)
                assert answer and answer[0] is not None and answer[0].driver == "ai"
            assert manager.stats.max_pull == 3 and manager.stats.pulls == 1
            assert manager.recv_all(0.0) == []
    finally:
        for sim in sims:
            sim.close()


def test_a_lost_simulator_is_told_in_order_on_the_pulling_thread(
    net: Net, peer: zenoh.Session
) -> None:
    told: list[tuple[str, object, int]] = []

    def lost(sim_id: str) -> None:
        told.append(("lost", sim_id, threading.get_ident()))

    with ManagerLink(peer, net.keys, "m1", on_sim_lost=lost) as manager:
        sim = SimulatorLink(net.session, net.keys, make_test_hello())
        assert sim.wait_for_manager(5.0)
        sim.publish(make_event(1, terminal=True, outcome="goal"))
        sim.close()  # lingers, so the terminal event travels before the token goes
        assert wait_until(lambda: manager.sims_alive() == set())
        assert told == []  # not on Zenoh's thread: it waits for the puller
        got = manager.recv(5.0)
        assert got is not None and got.event.terminal
        told.append(("event", got.event.seq, threading.get_ident()))
        assert manager.recv(0.2) is None  # the loss is delivered inside this call
        me = threading.get_ident()
        assert told == [("event", 1, me), ("lost", "sim-a", me)]
        assert "sim-a" not in manager.hellos()


def test_pull_calls_refused_in_push_mode_and_after_close(net: Net) -> None:
    def handler(_hello: Hello, _event: Intervention) -> str:
        return "ai"

    with ManagerLink(net.session, net.keys, "m1", handler) as push, pytest.raises(RuntimeError):
        push.recv(0.0)
    pull = ManagerLink(net.session, net.keys, "m2")
    closer = threading.Timer(0.1, pull.close)
    closer.start()
    with pytest.raises(LinkClosedError):
        pull.recv(5.0)  # a waiting recv ends when the link closes
    closer.join()


def test_the_inbox_tells_a_loss_only_after_the_events_before_it() -> None:
    from protocol.inbox import Inbox, Received

    hello = make_test_hello()
    inbox, told = Inbox(), []
    inbox.put(Received(hello, make_event(3, terminal=True, outcome="goal")))
    inbox.put("sim-a")
    inbox.put(Received(hello, make_event(0, sim_id="sim-b")))
    first = inbox.take(0.0, 10, told.append)
    assert [r.event.seq for r in first] == [3] and told == []  # the terminal event first
    second = inbox.take(0.0, 10, told.append)
    assert told == ["sim-a"] and [r.event.sim_id for r in second] == ["sim-b"]
