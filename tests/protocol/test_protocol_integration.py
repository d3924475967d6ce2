"""Two (or three) real processes over Zenoh on loopback: this test process is the simulator,
the managers are separate processes (the protocol's own example, or a misbehaving script).

Multicast is off and every test has its own key prefix and port (the ``net`` fixture).
"""

from __future__ import annotations

import signal
import time

import msgpack
import pytest
import zenoh
from protocol_testlib import Net, make_event, make_test_hello, stop, wait_until

from protocol.codec import decode_delegation, decode_error
from protocol.messages import ErrorMessage
from protocol.simulator_link import NoManagerError, SimulatorLink
from protocol.transport import TransportConfig, open_session

BLOCK = zenoh.CongestionControl.BLOCK


def test_episode_with_the_minimal_manager(net: Net) -> None:
    """hello; start (seq 0) -> delegation; ...; terminal event, no reply; clean exit."""
    replies: list[int] = []
    net.session.declare_subscriber(
        net.keys.delegation("sim-a"),
        lambda s: replies.append(decode_delegation(s.payload.to_bytes()).seq),
    )
    proc = net.spawn("--policy", "random", "--seed", "3", "--manager-id", "mini")
    with SimulatorLink(net.session, net.keys, make_test_hello()) as sim:
        assert sim.wait_for_manager(15.0), proc.stderr
        drivers = []
        for seq in range(6):
            d = sim.request(make_event(seq, episode=2))
            assert d is not None and (d.episode, d.seq, d.manager_id) == (2, seq, "mini")
            drivers.append(d.driver)
        assert set(drivers) <= {"human", "ai"}
        sim.publish(make_event(6, episode=2, terminal=True, outcome="collision"))
        time.sleep(0.5)  # long enough for a (forbidden) reply to the terminal event
        assert replies == list(range(6))
        assert sim.stats.accepted == 6 and sim.stats.rejected == 0
        code, summary, err = stop(proc)
    assert code == 0, err
    assert summary["episodes_done"] == 1 and summary["terminal_events"] == 1
    assert summary["replies"] == 6 and summary["rejected"] == 0


def test_random_policy_is_reproducible(net: Net) -> None:
    runs = []
    for _ in range(2):
        proc = net.spawn("--policy", "random", "--seed", "11", "--manager-id", "rnd")
        with SimulatorLink(net.session, net.keys, make_test_hello()) as sim:
            assert sim.wait_for_manager(15.0)
            runs.append([sim.request(make_event(s)).driver for s in range(12)])  # type: ignore[union-attr]
        assert stop(proc)[0] == 0
    assert runs[0] == runs[1] and len(set(runs[0])) == 2


def test_manager_started_before_the_simulator_listens(net: Net) -> None:
    """The manager's connect endpoint is not up yet: it keeps retrying, then works."""
    port = net.port
    net.session.close()  # free the port: nothing listens there now
    proc = net.spawn("--manager-id", "early")
    time.sleep(1.5)
    assert proc.poll() is None  # did not give up
    net.session = open_session(TransportConfig(listen=(f"tcp/127.0.0.1:{port}",)))
    with SimulatorLink(net.session, net.keys, make_test_hello()) as sim:
        assert sim.wait_for_manager(10.0)
        assert sim.request(make_event(0)) is not None
        assert stop(proc)[0] == 0


def test_stale_malformed_wrong_version_and_bad_driver_replies(net: Net) -> None:
    """Every bad reply is rejected or ignored; the simulator keeps going and gets the good one."""
    reported: list[ErrorMessage] = []
    net.session.declare_subscriber(
        net.keys.sim_error("sim-a"),
        lambda s: reported.append(decode_error(s.payload.to_bytes())),
    )
    proc = net.spawn(
        "--manager-id",
        "rogue",
        "--misbehave",
        "stale,garbage,version,baddriver,notamap",
        script="scripted",
    )
    n = 4
    with SimulatorLink(net.session, net.keys, make_test_hello()) as sim:
        assert sim.wait_for_manager(15.0)
        for seq in range(n):
            d = sim.request(make_event(seq))
            assert d is not None and d.driver == "human" and d.seq == seq
        assert wait_until(lambda: sim.stats.rejected == 4 * n and sim.stats.stale == n)
        st = sim.stats
        assert st.rejected_by_code == {"malformed": 2 * n, "version": n, "field": n}
        assert st.accepted == n and st.duplicates == 0
        assert wait_until(lambda: len(reported) == 4 * n)
        version = [e for e in reported if e.code == "version"]
        assert version[0].message == "protocol version 2 received, this side speaks 1"
        assert version[0].target == "rogue" and version[0].seq == 0
        bad_driver = [e for e in reported if e.code == "field"]
        assert "delegation.driver: 'nobody' is not one of ['human', 'ai']" in bad_driver[0].message
        code, summary, err = stop(proc)
    assert code == 0, err
    # The rogue heard about the rejections that name it (version, driver: 2 per event).
    assert summary["errors_received"] >= 2 * n


def test_wrong_version_event_is_reported_and_the_manager_survives(net: Net) -> None:
    proc = net.spawn("--manager-id", "mini")
    with SimulatorLink(net.session, net.keys, make_test_hello()) as sim:
        assert sim.wait_for_manager(15.0)
        assert sim.request(make_event(0)) is not None
        v2 = {**make_event(1).to_wire(), "protocol": 2}
        net.session.put(net.keys.event("sim-a"), msgpack.packb(v2), congestion_control=BLOCK)
        assert wait_until(lambda: sim.stats.errors_received == 1)
        err = sim.received_errors()[0]
        assert (err.code, err.sender, err.target) == ("version", "mini", "sim-a")
        assert err.message == "protocol version 2 received, this side speaks 1"
        assert sim.request(make_event(1)) is not None
        code, summary, _ = stop(proc)
    assert code == 0 and summary["rejected_by_code"] == {"version": 1}


def test_two_managers_one_accepted_one_duplicate(net: Net) -> None:
    a = net.spawn("--manager-id", "mgr-a", "--policy", "first")
    b = net.spawn("--manager-id", "mgr-b", "--policy", "first")
    with SimulatorLink(net.session, net.keys, make_test_hello()) as sim:
        assert wait_until(lambda: sim.managers_alive() == {"mgr-a", "mgr-b"}, 15.0)
        n = 5
        for seq in range(n):
            d = sim.request(make_event(seq))
            assert d is not None and d.manager_id in {"mgr-a", "mgr-b"}
        assert wait_until(lambda: sim.stats.duplicates == n)
        assert sim.stats.accepted == n and sim.stats.stale == 0
        a.send_signal(signal.SIGINT)  # Ctrl-C exits cleanly too
        assert stop(a)[0] == 0 and stop(b)[0] == 0


def test_killed_manager_is_seen_at_once(net: Net) -> None:
    proc = net.spawn("--manager-id", "victim")
    with SimulatorLink(net.session, net.keys, make_test_hello()) as sim:
        assert sim.wait_for_manager(15.0)
        assert sim.request(make_event(0)) is not None
        t0 = time.monotonic()
        proc.kill()
        assert wait_until(lambda: sim.managers_alive() == set(), 5.0)
        assert time.monotonic() - t0 < 2.0
        with pytest.raises(NoManagerError):
            sim.request(make_event(1), timeout_s=10.0)
        assert sim.stats.managers_lost == 1


def test_manager_killed_while_the_simulator_waits(net: Net) -> None:
    proc = net.spawn("--manager-id", "sleepy", "--delay", "30", script="scripted")
    with SimulatorLink(net.session, net.keys, make_test_hello()) as sim:
        assert sim.wait_for_manager(15.0)
        t0 = time.monotonic()
        import threading

        threading.Timer(0.5, proc.kill).start()
        with pytest.raises(NoManagerError, match="sleepy vanished"):
            sim.request(make_event(0), timeout_s=20.0)
        assert time.monotonic() - t0 < 3.0


@pytest.mark.skipif(not hasattr(signal, "SIGSTOP"), reason="POSIX only")
def test_hung_manager_is_dropped_after_the_lease(net: Net) -> None:
    """A frozen process keeps its TCP link open; only the 2 s lease reveals it."""
    proc = net.spawn("--manager-id", "frozen")
    with SimulatorLink(net.session, net.keys, make_test_hello()) as sim:
        assert sim.wait_for_manager(15.0)
        t0 = time.monotonic()
        proc.send_signal(signal.SIGSTOP)
        try:
            assert wait_until(lambda: sim.managers_alive() == set(), 8.0)
            elapsed = time.monotonic() - t0
            assert 1.0 < elapsed < 5.0, elapsed
        finally:
            proc.send_signal(signal.SIGCONT)
            proc.kill()
