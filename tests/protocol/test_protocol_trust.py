"""A hostile or careless peer on the same fabric may spoil only its own messages: a forged hello
does not stop a simulator, and made-up simulators do not stall the manager's event thread."""

from __future__ import annotations

import threading
import time

import zenoh
from protocol_testlib import Net, make_event, make_test_hello, wait_until

from protocol.hellos import MAX_QUERIES, MAX_TRACKED
from protocol.manager_link import ManagerLink
from protocol.messages import Hello, Intervention
from protocol.simulator_link import SimulatorLink

BLOCK = zenoh.CongestionControl.BLOCK


def first_driver(hello: Hello, event: Intervention) -> str | None:
    return None if event.terminal else hello.drivers[0]


def test_a_forged_hello_put_after_the_real_one_is_not_believed(
    net: Net, peer: zenoh.Session
) -> None:
    with (
        ManagerLink(peer, net.keys, "m1", first_driver) as manager,
        SimulatorLink(net.session, net.keys, make_test_hello(n_obs=3)) as sim,
    ):
        assert sim.wait_for_manager(5.0)
        assert sim.request(make_event(0)) is not None
        forged = make_test_hello(n_obs=5)  # another layout, the same sim id
        with net.open_peer() as forger:
            assert wait_until(lambda: bool(forger.info.peers_zid()))
            for _ in range(5):
                forger.put(net.keys.hello("sim-a"), forged.encode(), congestion_control=BLOCK)
                time.sleep(0.1)
            assert wait_until(lambda: manager.stats.hello_conflicts > 0)  # heard, not believed
        for seq in range(1, 6):
            assert sim.request(make_event(seq), timeout_s=2.0) is not None, seq
        assert manager.hellos()["sim-a"] == sim.hello
        assert manager.stats.rejected == 0


def test_a_forged_hello_heard_first_gives_way_to_the_simulators_own(
    net: Net, peer: zenoh.Session
) -> None:
    with ManagerLink(peer, net.keys, "m1", first_driver) as manager, net.open_peer() as forger:
        assert wait_until(lambda: bool(forger.info.peers_zid()))
        forged = make_test_hello(n_obs=5)

        def heard() -> bool:  # put until the manager's subscriber is known to the forger
            forger.put(net.keys.hello("sim-a"), forged.encode(), congestion_control=BLOCK)
            return manager.hellos().get("sim-a") == forged

        assert wait_until(heard, step_s=0.1)
        with SimulatorLink(net.session, net.keys, make_test_hello(n_obs=3)) as sim:
            assert sim.wait_for_manager(5.0)
            # The real events do not fit the forged hello: the simulator's queryable is
            # asked, its hello fits, and it is believed from then on.
            for seq in range(4):
                assert sim.request(make_event(seq), timeout_s=3.0) is not None, seq
            assert manager.hellos()["sim-a"] == sim.hello


def test_ghost_simulators_do_not_stall_the_real_one(net: Net, peer: zenoh.Session) -> None:
    with (
        ManagerLink(peer, net.keys, "m1", first_driver, hello_timeout_s=1.0) as manager,
        SimulatorLink(net.session, net.keys, make_test_hello()) as sim,
        net.open_peer() as ghost,
    ):
        assert sim.wait_for_manager(5.0)
        assert sim.request(make_event(0)) is not None
        # A queryable that answers every hello query with silence, and events from 2,000
        # made-up simulators: each unknown id would cost the manager a 1 s query.
        mute = ghost.declare_queryable(net.keys.all_hellos, lambda _q: None)
        stop = threading.Event()

        def flood() -> None:
            i = 0
            while not stop.is_set():
                sim_id = f"ghost-{i % 2000}"
                ev = make_event(0, sim_id=sim_id)
                ghost.put(net.keys.event(sim_id), ev.encode(), congestion_control=BLOCK)
                i += 1

        flooder = threading.Thread(target=flood)
        flooder.start()
        try:
            assert wait_until(lambda: manager.stats.hello_queries > 1)  # the flood arrives
            waits = []
            for seq in range(1, 21):
                t0 = time.monotonic()
                assert sim.request(make_event(seq), timeout_s=1.0) is not None, seq
                waits.append(time.monotonic() - t0)
            assert max(waits) < 0.5, waits  # never behind a ghost's query
        finally:
            stop.set()
            flooder.join(10)
            mute.undeclare()
        book = manager._hellos
        assert book.queries <= 2000 and len(book.parked) <= MAX_QUERIES
        assert len(book._retry_at) <= MAX_TRACKED
        assert manager.stats.no_hello > 0 and "ghost-0" not in manager.hellos()


def test_a_huge_put_is_dropped_by_the_transport_before_it_is_reassembled(
    net: Net, peer: zenoh.Session
) -> None:
    with (
        ManagerLink(peer, net.keys, "m1", first_driver) as manager,
        SimulatorLink(net.session, net.keys, make_test_hello()) as sim,
        net.open_peer() as flooder,
    ):
        assert sim.wait_for_manager(5.0)
        assert sim.request(make_event(0)) is not None
        flooder.put(net.keys.event("sim-a"), b"\x00" * (8 * 1024 * 1024), congestion_control=BLOCK)
        flooder.put(net.keys.event("sim-a"), b"\x00" * 300_000, congestion_control=BLOCK)
        # The 300 KB one reaches the protocol (oversized); the 8 MB one never arrives.
        assert wait_until(lambda: manager.stats.rejected_by_code.get("oversized") == 1)
        time.sleep(0.3)
        assert manager.stats.rejected == 1
        assert sim.request(make_event(1)) is not None  # the link is up


def test_two_simulators_with_one_sim_id_both_stop(net: Net, peer: zenoh.Session) -> None:
    import pytest

    from protocol.simulator_link import SimIdInUseError

    with ManagerLink(peer, net.keys, "m1", first_driver):
        first = SimulatorLink(net.session, net.keys, make_test_hello())
        assert first.wait_for_manager(5.0)
        assert first.request(make_event(0)) is not None
        second = SimulatorLink(peer, net.keys, make_test_hello())  # the same id
        try:
            for link in (first, second):
                assert wait_until(lambda link=link: link._other_instance is not None), link
                with pytest.raises(SimIdInUseError, match="is used by another simulator"):
                    link.request(make_event(1))
        finally:
            first.close()
            second.close()


def test_a_mute_complete_queryable_does_not_hide_the_simulators_hello(
    net: Net, peer: zenoh.Session
) -> None:
    with (
        SimulatorLink(net.session, net.keys, make_test_hello()) as sim,
        net.open_peer() as ghost,
    ):
        mute = ghost.declare_queryable(net.keys.all_hellos, lambda _q: None, complete=True)
        time.sleep(0.3)
        # A manager that joins late must ask for the hello; the mute queryable is asked too.
        with ManagerLink(peer, net.keys, "m1", first_driver, hello_timeout_s=0.5) as manager:
            assert sim.wait_for_manager(5.0)
            assert sim.request(make_event(0), timeout_s=3.0) is not None
            assert manager.hellos()["sim-a"] == sim.hello
        mute.undeclare()


def test_a_replayed_event_is_handed_on_once(net: Net, peer: zenoh.Session) -> None:
    seen: list[int] = []

    def handler(hello: Hello, event: Intervention) -> str | None:
        seen.append(event.seq)
        return first_driver(hello, event)

    with (
        ManagerLink(peer, net.keys, "m1", handler) as manager,
        SimulatorLink(net.session, net.keys, make_test_hello()) as sim,
        net.open_peer() as replayer,
    ):
        assert sim.wait_for_manager(5.0)
        assert sim.request(make_event(0)) is not None
        assert sim.request(make_event(1)) is not None
        # Linked is not enough: a put made before the manager's subscription has reached the
        # replayer goes nowhere (on a loaded machine it arrives later than the link).
        copies = replayer.declare_publisher(net.keys.event("sim-a"), congestion_control=BLOCK)
        assert wait_until(lambda: copies.matching_status.matching, 30.0)
        for seq in (0, 1, 1):  # copies of what the simulator already sent
            copies.put(make_event(seq).replace(run=sim.hello.run).encode())
        assert wait_until(lambda: manager.stats.replayed == 3)
        assert seen == [0, 1]
        assert sim.request(make_event(2)) is not None and seen == [0, 1, 2]
