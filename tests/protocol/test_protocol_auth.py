"""Message authentication with a shared secret: links that hold it sign everything and accept
only what is signed, so a peer without it can neither forge, alter nor redirect a message."""

from __future__ import annotations

import time

import pytest
import zenoh
from protocol_testlib import Net, make_event, make_test_hello, wait_until

from protocol.auth import Signer
from protocol.manager_link import ManagerLink
from protocol.messages import Delegation, Hello, Intervention
from protocol.simulator_link import SimulatorLink

BLOCK = zenoh.CongestionControl.BLOCK
SECRET = Signer(b"a fabric secret of 32 bytes.....")


def first_driver(hello: Hello, event: Intervention) -> str | None:
    return None if event.terminal else hello.drivers[0]


def test_the_tag_binds_the_key_and_the_bytes() -> None:
    tag = SECRET.sign("p/sim/a/event", b"payload")
    assert SECRET.verify("p/sim/a/event", b"payload", tag)
    assert not SECRET.verify("p/sim/b/event", b"payload", tag)  # moved to another simulator
    assert not SECRET.verify("p/sim/a/event", b"payloaD", tag)  # altered
    assert not SECRET.verify("p/sim/a/event", b"payload", None)  # unsigned
    assert not Signer(b"another secret of enough bytes!!").verify("p/sim/a/event", b"payload", tag)


def test_a_secret_must_be_long_enough_and_readable(tmp_path) -> None:
    with pytest.raises(ValueError, match="at least 16"):
        Signer(b"short")
    (tmp_path / "k").write_bytes(b"  a long enough secret here \n")
    assert Signer.from_file(tmp_path / "k").verify(
        "k", b"x", Signer(b"a long enough secret here").sign("k", b"x")
    )
    with pytest.raises(ValueError, match="cannot read the shared secret") as info:
        Signer.from_file(tmp_path / "missing")
    assert "\n" not in str(info.value)


def test_signed_links_work_and_a_forger_is_refused(net: Net, peer: zenoh.Session) -> None:
    seen: list[Intervention] = []

    def handler(hello: Hello, event: Intervention) -> str | None:
        seen.append(event)
        return first_driver(hello, event)

    with (
        ManagerLink(peer, net.keys, "m1", handler, signer=SECRET) as manager,
        SimulatorLink(net.session, net.keys, make_test_hello(), signer=SECRET) as sim,
        net.open_peer() as forger,
    ):
        assert sim.wait_for_manager(5.0)
        assert sim.request(make_event(0)) == Delegation(
            "sim-a", 0, 0, "human", "m1", run=sim.hello.run
        )
        assert wait_until(lambda: bool(forger.info.peers_zid()))
        # Without the secret: a delegation that would otherwise be perfect, an event, a hello.
        forged = Delegation("sim-a", 0, 1, "ai", "m1").encode()
        fake_event = make_event(1).encode()
        fake_hello = make_test_hello(n_obs=9).encode()
        for _ in range(5):
            forger.put(net.keys.delegation("sim-a"), forged, congestion_control=BLOCK)
            forger.put(net.keys.event("sim-a"), fake_event, congestion_control=BLOCK)
            forger.put(net.keys.hello("sim-a"), fake_hello, congestion_control=BLOCK)
            time.sleep(0.05)
        assert wait_until(lambda: sim.stats.rejected_by_code.get("auth", 0) >= 1)
        assert wait_until(lambda: manager.stats.rejected_by_code.get("auth", 0) >= 2)
        assert [e.seq for e in seen] == [0]  # the forged event never reached the manager
        assert manager.hellos()["sim-a"] == sim.hello
        # The real exchange goes on, answered by the real manager only.
        assert sim.request(make_event(1)) == Delegation(
            "sim-a", 0, 1, "human", "m1", run=sim.hello.run
        )
        assert sim.stats.accepted == 2


def test_a_link_without_the_secret_is_not_heard(net: Net, peer: zenoh.Session) -> None:
    with (
        ManagerLink(peer, net.keys, "m1", first_driver) as unsigned,  # no secret
        SimulatorLink(net.session, net.keys, make_test_hello(), signer=SECRET) as sim,
    ):
        assert sim.wait_for_manager(5.0)
        assert sim.request(make_event(0), timeout_s=0.5) is None  # its reply is not believed
        assert wait_until(lambda: sim.stats.rejected_by_code.get("auth", 0) == 1)
        assert unsigned.stats.replies == 1  # it did answer: the simulator refused the answer


def test_with_a_secret_a_forged_instance_token_stops_nobody(net: Net, peer: zenoh.Session) -> None:
    with (
        ManagerLink(peer, net.keys, "m1", first_driver, signer=SECRET),
        SimulatorLink(net.session, net.keys, make_test_hello(), signer=SECRET) as sim,
        net.open_peer() as forger,
    ):
        assert sim.wait_for_manager(5.0)
        token = forger.liveliness().declare_token(net.keys.sim_instance("sim-a", "forged"))
        time.sleep(1.5)  # the clash check's query has ended
        assert sim._other_instance is None
        assert sim.request(make_event(0)) is not None
        token.undeclare()


def test_with_a_secret_two_signed_simulators_with_one_id_both_stop(
    net: Net, peer: zenoh.Session
) -> None:
    with ManagerLink(peer, net.keys, "m1", first_driver, signer=SECRET):
        first = SimulatorLink(net.session, net.keys, make_test_hello(), signer=SECRET)
        second = SimulatorLink(peer, net.keys, make_test_hello(), signer=SECRET)
        try:
            for link in (first, second):
                assert wait_until(lambda link=link: link._other_instance is not None), link
        finally:
            first.close()
            second.close()
