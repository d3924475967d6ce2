"""SimulatorLink and ManagerLink on real Zenoh sessions inside one test process.

Two sessions connected over loopback (or the two links on one session) exercise every rule
quickly; the cross-process behaviour is in test_protocol_integration.py.
"""

from __future__ import annotations

import dataclasses
import threading
import time

import msgpack
import pytest
import zenoh
from protocol_testlib import Net, make_event, make_test_hello, wait_until

from protocol.codec import decode_error, decode_hello
from protocol.errors import ProtocolError
from protocol.link import LinkClosedError
from protocol.manager_link import ManagerLink
from protocol.messages import Delegation, ErrorMessage, Hello, Intervention
from protocol.simulator_link import NoManagerError, SimulatorLink

BLOCK = zenoh.CongestionControl.BLOCK


def first_driver(hello: Hello, event: Intervention) -> str | None:
    return None if event.terminal else hello.drivers[0]


def test_request_reply_and_terminal(net: Net, peer: zenoh.Session) -> None:
    seen: list[Intervention] = []

    def handler(hello: Hello, event: Intervention) -> str | None:
        seen.append(event)
        return None if event.terminal else "ai"

    with (
        ManagerLink(peer, net.keys, "m1", handler) as manager,
        SimulatorLink(net.session, net.keys, make_test_hello()) as sim,
    ):
        assert sim.wait_for_manager(5.0)
        assert sim.managers_alive() == {"m1"}
        d0 = sim.request(make_event(0))
        assert d0 == Delegation("sim-a", 0, 0, "ai", "m1", run=sim.hello.run)
        assert sim.request(make_event(1)) == Delegation(
            "sim-a", 0, 1, "ai", "m1", run=sim.hello.run
        )
        sim.publish(make_event(2, terminal=True, outcome="goal"))
        assert wait_until(lambda: manager.stats.terminal_events == 1)
        time.sleep(0.1)
        st, mt = sim.stats, manager.stats
        assert (st.requests, st.accepted, st.events_published, st.timeouts) == (2, 2, 3, 0)
        assert (mt.events, mt.replies, mt.terminal_events, mt.rejected) == (3, 2, 1, 0)
        assert [e.seq for e in seen] == [0, 1, 2]
        assert manager.hellos()["sim-a"] == sim.hello
        assert manager.sims_alive() == {"sim-a"}


def test_terminal_and_mismatched_events_are_refused_by_the_sender(net: Net) -> None:
    with SimulatorLink(net.session, net.keys, make_test_hello()) as sim:
        with pytest.raises(ValueError, match="terminal"):
            sim.request(make_event(3, terminal=True, outcome="goal"))
        with pytest.raises(ProtocolError, match="obs"):
            sim.request(make_event(1, n_obs=5))
        with pytest.raises(ProtocolError, match="sim_id"):
            sim.publish(make_event(1, sim_id="sim-b"))
        for bad in (-1.0, float("nan"), float("inf")):
            with pytest.raises(ValueError, match="timeout_s"):
                sim.request(make_event(1), timeout_s=bad)
        assert sim.stats.events_published == 0


def test_no_manager_raises_at_once(net: Net) -> None:
    with SimulatorLink(net.session, net.keys, make_test_hello()) as sim:
        assert not sim.wait_for_manager(0.2)
        t0 = time.monotonic()
        with pytest.raises(NoManagerError, match="no manager alive"):
            sim.request(make_event(0), timeout_s=10.0)
        assert time.monotonic() - t0 < 1.0
        assert sim.stats.no_manager == 1 and sim.stats.events_published == 1


def test_timeout_then_late_reply(net: Net, peer: zenoh.Session) -> None:
    def slow(hello: Hello, event: Intervention) -> str | None:
        time.sleep(0.4)
        return hello.drivers[1]

    with (
        ManagerLink(peer, net.keys, "slow", slow),
        SimulatorLink(net.session, net.keys, make_test_hello()) as sim,
    ):
        assert sim.wait_for_manager(5.0)
        t0 = time.monotonic()
        assert sim.request(make_event(0), timeout_s=0.1) is None
        assert 0.09 < time.monotonic() - t0 < 0.35
        assert wait_until(lambda: sim.stats.late == 1, 3.0)
        assert sim.stats.timeouts == 1 and sim.stats.accepted == 0
        # The next exchange is unaffected by the late answer to the previous one.
        assert sim.request(make_event(1), timeout_s=2.0) == Delegation(
            "sim-a", 0, 1, "ai", "slow", run=sim.hello.run
        )


def test_abstain_failing_handler_and_bad_driver(net: Net, peer: zenoh.Session) -> None:
    calls = {"n": 0}

    def moody(hello: Hello, event: Intervention) -> str | None:
        calls["n"] += 1
        if event.seq == 1:
            return None
        if event.seq == 2:
            raise RuntimeError("manager bug")
        if event.seq == 3:
            return "robot"
        return "human"

    with (
        ManagerLink(peer, net.keys, "moody", moody) as manager,
        SimulatorLink(net.session, net.keys, make_test_hello()) as sim,
    ):
        assert sim.wait_for_manager(5.0)
        assert sim.request(make_event(0)) is not None
        for seq in (1, 2, 3):
            assert sim.request(make_event(seq), timeout_s=0.2) is None
        assert sim.request(make_event(4)) is not None  # the link survived its handler
        mt = manager.stats
        assert (mt.abstained, mt.handler_errors, mt.replies) == (1, 2, 2)
        assert sim.stats.timeouts == 3


def test_two_managers_first_wins_second_is_duplicate(net: Net, peer: zenoh.Session) -> None:
    with (
        ManagerLink(peer, net.keys, "m1", first_driver),
        ManagerLink(peer, net.keys, "m2", lambda h, e: None if e.terminal else "ai"),
        SimulatorLink(net.session, net.keys, make_test_hello()) as sim,
    ):
        assert wait_until(lambda: sim.managers_alive() == {"m1", "m2"})
        winners = {sim.request(make_event(seq)).manager_id for seq in range(6)}  # type: ignore[union-attr]
        assert winners <= {"m1", "m2"}
        assert wait_until(lambda: sim.stats.duplicates == 6)
        assert sim.stats.accepted == 6 and sim.stats.stale == 0


def test_accept_from_ignores_other_managers(net: Net, peer: zenoh.Session) -> None:
    with (
        ManagerLink(peer, net.keys, "fast", first_driver),
        ManagerLink(peer, net.keys, "chosen", lambda h, e: (time.sleep(0.05), "ai")[1]),
        SimulatorLink(net.session, net.keys, make_test_hello(), accept_from="chosen") as sim,
    ):
        assert sim.wait_for_manager(5.0)
        assert wait_until(lambda: sim.managers_alive() == {"fast", "chosen"})
        for seq in range(3):
            d = sim.request(make_event(seq))
            assert d is not None and d.manager_id == "chosen" and d.driver == "ai"
        assert wait_until(lambda: sim.stats.foreign == 3)


def test_manager_vanishing_ends_the_wait_early(net: Net, peer: zenoh.Session) -> None:
    manager = ManagerLink(peer, net.keys, "doomed", lambda h, e: None)  # never answers
    with SimulatorLink(net.session, net.keys, make_test_hello()) as sim:
        assert sim.wait_for_manager(5.0)
        threading.Timer(0.3, manager.close).start()
        t0 = time.monotonic()
        with pytest.raises(NoManagerError, match="doomed vanished"):
            sim.request(make_event(0), timeout_s=10.0)
        assert time.monotonic() - t0 < 2.0
        assert sim.stats.managers_lost == 1 and sim.managers_alive() == set()


def test_close_during_request(net: Net, peer: zenoh.Session) -> None:
    with ManagerLink(peer, net.keys, "mute", lambda h, e: None):
        sim = SimulatorLink(net.session, net.keys, make_test_hello())
        assert sim.wait_for_manager(5.0)
        threading.Timer(0.2, sim.close).start()
        with pytest.raises(LinkClosedError):
            sim.request(make_event(0), timeout_s=10.0)
        sim.close()  # idempotent
        with pytest.raises(LinkClosedError):
            sim.request(make_event(1))


def test_garbage_flood_is_counted_reported_rate_limited_and_survived(
    net: Net, peer: zenoh.Session
) -> None:
    errors: list[ErrorMessage] = []
    net.session.declare_subscriber(
        net.keys.sim_error("sim-a"),
        lambda s: errors.append(decode_error(s.payload.to_bytes())),
    )
    with (
        ManagerLink(peer, net.keys, "m1", first_driver),
        SimulatorLink(net.session, net.keys, make_test_hello(), max_errors_per_s=10) as sim,
    ):
        assert sim.wait_for_manager(5.0)
        key = net.keys.delegation("sim-a")
        for i in range(200):
            peer.put(key, bytes([0xC1, i % 256]), congestion_control=BLOCK)
        assert wait_until(lambda: sim.stats.rejected == 200, 5.0)
        st = sim.stats
        assert st.rejected_by_code == {"malformed": 200}
        assert 10 <= st.errors_sent <= 13 and st.errors_sent + st.errors_suppressed == 200
        assert sim.request(make_event(0)) is not None  # still working
        assert wait_until(lambda: len(errors) == st.errors_sent)
        assert all(e.code == "malformed" and e.sender == "sim-a" for e in errors)


def test_sim_reports_bad_delegations_to_their_manager(net: Net, peer: zenoh.Session) -> None:
    got: list[ErrorMessage] = []
    with (
        ManagerLink(peer, net.keys, "m1", first_driver, on_error=got.append) as manager,
        SimulatorLink(net.session, net.keys, make_test_hello()) as sim,
    ):
        assert sim.wait_for_manager(5.0)
        key = net.keys.delegation("sim-a")
        good = Delegation("sim-a", 0, 0, "human", "m1").to_wire()
        peer.put(key, msgpack.packb({**good, "protocol": 2}), congestion_control=BLOCK)
        peer.put(key, msgpack.packb({**good, "driver": "robot"}), congestion_control=BLOCK)
        peer.put(key, msgpack.packb({**good, "sim_id": "sim-z"}), congestion_control=BLOCK)
        assert wait_until(lambda: len(got) == 3)
        assert [e.code for e in got] == ["version", "field", "field"]
        assert got[0].message == "protocol version 2 received, this side speaks 1"
        assert "delegation.driver: 'robot'" in got[1].message
        assert "sim-z" in got[2].message
        assert all(e.target == "m1" and e.sender == "sim-a" for e in got)
        assert manager.stats.errors_received == 3
        assert sim.stats.rejected_by_code == {"version": 1, "field": 2}


def test_manager_reports_bad_events_to_the_sim(net: Net, peer: zenoh.Session) -> None:
    with (
        ManagerLink(peer, net.keys, "m1", first_driver) as manager,
        SimulatorLink(net.session, net.keys, make_test_hello()) as sim,
    ):
        assert sim.wait_for_manager(5.0)
        assert sim.request(make_event(0)) is not None  # the manager knows the hello now
        key = net.keys.event("sim-a")
        good = make_event(1).replace(run=sim.hello.run).to_wire()
        net.session.put(key, msgpack.packb({**good, "protocol": 2}), congestion_control=BLOCK)
        net.session.put(key, msgpack.packb({**good, "obs": [1.0]}), congestion_control=BLOCK)
        net.session.put(key, msgpack.packb({**good, "sim_id": "sim-b"}), congestion_control=BLOCK)
        net.session.put(key, b"\x00\x01", congestion_control=BLOCK)
        assert wait_until(lambda: len(sim.received_errors()) == 4)
        # The event that does not fit the hello is judged once the simulator's queryable has
        # confirmed the hello (a hello heard by put may be forged), so its error may come last.
        errs = sim.received_errors()
        assert sorted(e.code for e in errs) == ["field", "field", "malformed", "version"]
        [version] = [e for e in errs if e.code == "version"]
        assert version.message == "protocol version 2 received, this side speaks 1"
        assert (version.episode, version.seq) == (0, 1)
        messages = [e.message for e in errs if e.code == "field"]
        assert any("1 value(s), the hello declares 3" in m for m in messages)
        assert any("published on key" in m for m in messages)
        assert all(e.sender == "m1" and e.target == "sim-a" for e in errs)
        assert manager.stats.rejected == 4 and sim.stats.errors_received == 4
        assert sim.request(make_event(2)) is not None


def test_late_manager_fetches_the_hello_by_query(net: Net, peer: zenoh.Session) -> None:
    with SimulatorLink(net.session, net.keys, make_test_hello()) as sim:
        time.sleep(0.2)  # the hello put is long gone when the manager arrives
        with ManagerLink(peer, net.keys, "late", first_driver) as manager:
            assert sim.wait_for_manager(5.0)
            assert sim.request(make_event(0)) is not None
            assert manager.stats.hello_queries == 1 and sim.stats.hello_queries == 1
            assert sim.request(make_event(1)) is not None
            assert manager.stats.hello_queries == 1  # cached


def test_hello_queryable_serves_anyone(net: Net, peer: zenoh.Session) -> None:
    hello = make_test_hello()
    with SimulatorLink(net.session, net.keys, hello) as sim:
        # The queryable's declaration reaches the peer asynchronously: ask until it is there.
        deadline = time.monotonic() + 3.0
        while True:
            replies = list(peer.get(net.keys.hello("sim-a"), timeout=2.0))
            if replies or time.monotonic() > deadline:
                break
            time.sleep(0.05)
        assert len(replies) == 1 and replies[0].ok is not None
        assert decode_hello(replies[0].ok.payload.to_bytes()) == hello.replace(run=sim.hello.run)


def test_passive_observer_sees_every_event(net: Net, peer: zenoh.Session) -> None:
    seen: list[tuple[str, int, bool]] = []
    peer.declare_subscriber(
        net.keys.all_events,
        lambda s: seen.append(
            (
                str(s.key_expr),
                msgpack.unpackb(s.payload.to_bytes())["seq"],
                msgpack.unpackb(s.payload.to_bytes())["terminal"],
            )
        ),
    )
    with (
        ManagerLink(peer, net.keys, "m1", first_driver),
        SimulatorLink(net.session, net.keys, make_test_hello()) as sim,
    ):
        assert sim.wait_for_manager(5.0)
        sim.request(make_event(0))
        sim.publish(make_event(1, terminal=True, outcome="aborted"))
        assert wait_until(lambda: len(seen) == 2)
        assert seen == [
            (net.keys.event("sim-a"), 0, False),
            (net.keys.event("sim-a"), 1, True),
        ]


def test_sim_lost_callback_and_restart_with_a_new_hello(net: Net, peer: zenoh.Session) -> None:
    lost: list[str] = []
    with ManagerLink(peer, net.keys, "m1", first_driver, on_sim_lost=lost.append) as manager:
        sim = SimulatorLink(net.session, net.keys, make_test_hello(n_obs=3))
        assert sim.wait_for_manager(5.0)
        assert wait_until(lambda: manager.sims_alive() == {"sim-a"})
        assert sim.request(make_event(0, n_obs=3)) is not None
        sim.close()
        assert wait_until(lambda: lost == ["sim-a"])
        assert manager.sims_alive() == set() and "sim-a" not in manager.hellos()
        # Same id, another observation layout: the manager must use the new hello.
        with SimulatorLink(net.session, net.keys, make_test_hello(n_obs=5)) as sim2:
            assert sim2.wait_for_manager(5.0)
            assert sim2.request(make_event(0, n_obs=5)) is not None
        assert manager.stats.sims_lost >= 1 and manager.stats.rejected == 0


def test_manager_for_one_sim_ignores_the_others(net: Net, peer: zenoh.Session) -> None:
    with (
        ManagerLink(peer, net.keys, "only-b", first_driver, sims="sim-b") as manager,
        SimulatorLink(net.session, net.keys, make_test_hello("sim-a")) as sim_a,
        SimulatorLink(net.session, net.keys, make_test_hello("sim-b")) as sim_b,
    ):
        assert sim_b.wait_for_manager(5.0)
        assert sim_b.request(make_event(0, sim_id="sim-b")) is not None
        assert sim_a.request(make_event(0, sim_id="sim-a"), timeout_s=0.2) is None
        assert manager.sims_alive() == {"sim-b"} and set(manager.hellos()) == {"sim-b"}


def test_one_manager_serves_many_simulators_concurrently(net: Net, peer: zenoh.Session) -> None:
    def by_sim(hello: Hello, event: Intervention) -> str | None:
        return None if event.terminal else hello.drivers[int(hello.sim_id[-1]) % 2]

    sims = [SimulatorLink(net.session, net.keys, make_test_hello(f"sim-{i}")) for i in range(4)]
    failures: list[str] = []
    with ManagerLink(peer, net.keys, "hub", by_sim) as manager:

        def run(link: SimulatorLink, i: int) -> None:
            for episode in range(3):
                for seq in range(10):
                    ev = make_event(seq, sim_id=f"sim-{i}", episode=episode)
                    d = link.request(ev, timeout_s=3.0)
                    want = ("human", "ai")[i % 2]
                    if d is None or (d.sim_id, d.episode, d.seq, d.driver) != (
                        f"sim-{i}",
                        episode,
                        seq,
                        want,
                    ):
                        failures.append(f"sim-{i} {episode}/{seq}: {d}")
                link.publish(make_event(10, sim_id=f"sim-{i}", episode=episode, terminal=True))

        for link in sims:
            assert link.wait_for_manager(5.0)
        threads = [threading.Thread(target=run, args=(s, i)) for i, s in enumerate(sims)]
        for t in threads:
            t.start()
        for t in threads:
            t.join(30)
        assert not failures
        # The counter is raised after the reply is put, so the last one may still be on its way.
        assert wait_until(lambda: manager.stats.replies == 4 * 3 * 10), manager.stats
        assert wait_until(lambda: manager.stats.terminal_events == 12), manager.stats
    for link in sims:
        assert link.stats.duplicates == 0 and link.stats.stale == 0
        link.close()


def test_links_share_one_session(net: Net) -> None:
    """The embedded case: simulator and manager in one process, on one session."""
    with (
        ManagerLink(net.session, net.keys, "local", first_driver),
        SimulatorLink(net.session, net.keys, make_test_hello()) as sim,
    ):
        assert sim.wait_for_manager(5.0)
        assert sim.request(make_event(0)) == Delegation(
            "sim-a", 0, 0, "human", "local", run=sim.hello.run
        )


def test_links_owning_their_session(net: Net) -> None:
    from protocol.transport import TransportConfig

    cfg = TransportConfig(connect=(net.endpoint,))
    with ManagerLink.open(cfg, net.keys, "own", first_driver) as manager:
        with SimulatorLink.open(cfg, net.keys, make_test_hello()) as sim:
            assert sim.wait_for_manager(5.0)
            assert sim.request(make_event(0)) is not None
        assert sim._session.is_closed()
    assert manager._session.is_closed()


def test_stats_are_snapshots(net: Net) -> None:
    with SimulatorLink(net.session, net.keys, make_test_hello()) as sim:
        snap = sim.stats
        snap.rejected_by_code["x"] = 1
        snap.accepted = 99
        assert sim.stats.accepted == 0 and sim.stats.rejected_by_code == {}
        assert dataclasses.asdict(sim.stats)["requests"] == 0


@pytest.mark.parametrize("link", ["simulator", "manager"])
def test_a_stop_as_the_session_opens_closes_it(net: Net, monkeypatch, link: str) -> None:
    """A SIGINT whose KeyboardInterrupt would be raised as ``zenoh.open`` returns (before the
    session is assigned) must not lose the session: an unclosed one hangs the process at exit.
    The stop is deferred until the link holds the session, then raised, and the session closed."""
    import os
    import signal

    import protocol.link
    from protocol.process import StopSignals
    from protocol.transport import TransportConfig, open_session

    opened: list[zenoh.Session] = []

    def open_then_stopped(cfg: TransportConfig) -> zenoh.Session:
        opened.append(open_session(cfg))
        os.kill(os.getpid(), signal.SIGINT)  # handled at the next bytecode: still in here
        return opened[-1]

    monkeypatch.setattr(protocol.link, "open_session", open_then_stopped)
    before = signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGTERM)
    cfg = TransportConfig(connect=(net.endpoint,))
    try:
        StopSignals().arm()
        with pytest.raises(KeyboardInterrupt):
            if link == "simulator":
                SimulatorLink.open(cfg, net.keys, make_test_hello())
            else:
                ManagerLink.open(cfg, net.keys, "mgr-stopped", first_driver)
    finally:
        signal.signal(signal.SIGINT, before[0])
        signal.signal(signal.SIGTERM, before[1])
    assert len(opened) == 1 and opened[0].is_closed()
