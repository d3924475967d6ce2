"""Transport: the Zenoh config built from TransportConfig, CLI flags, and connection behaviour."""

from __future__ import annotations

import argparse
import json
import threading
import time
from pathlib import Path

import pytest
import zenoh
from protocol_testlib import wait_until

from experiments.processes import free_port
from protocol.transport import DEFAULT_LISTEN, TransportConfig, open_session


def cfg_json(cfg: zenoh.Config, key: str) -> object:
    return json.loads(cfg.get_json(key))


def test_defaults_are_a_quiet_loopback_peer() -> None:
    z = TransportConfig().to_zenoh_config()
    assert cfg_json(z, "mode") == "peer"
    assert cfg_json(z, "listen/endpoints") == list(DEFAULT_LISTEN) == ["tcp/127.0.0.1:0"]
    assert cfg_json(z, "scouting/multicast/enabled") is False
    assert cfg_json(z, "transport/shared_memory/enabled") is False
    assert cfg_json(z, "transport/link/tx/lease") == 2000
    retry = cfg_json(z, "connect/retry")
    assert retry["period_init_ms"] == 250 and retry["period_max_ms"] == 1000


def test_explicit_fields() -> None:
    cfg = TransportConfig(
        mode="client",
        connect=("tcp/127.0.0.1:7447",),
        multicast_scouting=True,
        lease_ms=5000,
        connect_retry_ms=(100, 400),
    )
    z = cfg.to_zenoh_config()
    assert cfg_json(z, "mode") == "client"
    assert cfg_json(z, "connect/endpoints") == ["tcp/127.0.0.1:7447"]
    assert cfg_json(z, "scouting/multicast/enabled") is True
    assert cfg_json(z, "transport/link/tx/lease") == 5000
    assert cfg_json(z, "connect/retry")["period_max_ms"] == 400


@pytest.mark.parametrize(
    "kwargs",
    [
        {"mode": "server"},
        {"listen": "tcp/127.0.0.1:1"},
        {"connect": ("",)},
        {"lease_ms": 10},
        {"connect_retry_ms": (500, 100)},
    ],
)
def test_invalid_configs(kwargs: dict) -> None:
    with pytest.raises(ValueError):
        TransportConfig(**kwargs)


def test_from_args_reads_only_its_flags() -> None:
    cfg = TransportConfig.from_args(
        [
            "--policy",
            "x",
            "--mode",
            "peer",
            "--listen",
            "tcp/127.0.0.1:1",
            "--listen",
            "tcp/127.0.0.1:2",
            "--connect",
            "tcp/127.0.0.1:3",
            "--lease-ms",
            "3000",
            "--seed",
            "4",
        ]
    )
    assert cfg.mode == "peer"
    assert cfg.listen == ("tcp/127.0.0.1:1", "tcp/127.0.0.1:2")
    assert cfg.connect == ("tcp/127.0.0.1:3",)
    assert cfg.lease_ms == 3000 and cfg.config_file is None
    assert TransportConfig.from_args([]) == TransportConfig()


def test_add_arguments_and_namespace() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--seed", type=int)
    TransportConfig.add_arguments(parser)
    ns = parser.parse_args(["--seed", "1", "--zenoh-config", "z.json5", "--multicast-scouting"])
    cfg = TransportConfig.from_namespace(ns)
    assert cfg.config_file == "z.json5" and cfg.multicast_scouting is True and cfg.mode is None


def test_config_file_is_the_base(tmp_path: Path) -> None:
    path = tmp_path / "z.json5"
    path.write_text(
        '{ mode: "client", connect: { endpoints: ["tcp/127.0.0.1:9"] }, '
        "  transport: { link: { tx: { lease: 9000 } } } }"
    )
    z = TransportConfig(config_file=str(path)).to_zenoh_config()
    assert cfg_json(z, "mode") == "client"  # kept: mode is None
    assert cfg_json(z, "connect/endpoints") == ["tcp/127.0.0.1:9"]  # kept: connect empty
    assert cfg_json(z, "transport/link/tx/lease") == 2000  # written over
    assert cfg_json(z, "scouting/multicast/enabled") is False
    z = TransportConfig(config_file=str(path), mode="peer", connect=("tcp/127.0.0.1:8",))
    assert cfg_json(z.to_zenoh_config(), "mode") == "peer"
    assert cfg_json(z.to_zenoh_config(), "connect/endpoints") == ["tcp/127.0.0.1:8"]


def test_peer_open_does_not_wait_for_an_absent_endpoint_and_connects_later() -> None:
    """The simulator may start before its manager: open returns, the link comes up later."""
    port = free_port()
    t0 = time.monotonic()
    early = open_session(TransportConfig(connect=(f"tcp/127.0.0.1:{port}",)))
    try:
        assert time.monotonic() - t0 < 3.0  # measured: about 0.5 s
        got = threading.Event()
        early.declare_subscriber("probe/x", lambda _s: got.set())
        time.sleep(0.3)
        with open_session(TransportConfig(listen=(f"tcp/127.0.0.1:{port}",))) as late:
            # The retry period is at most 1 s; the subscription then propagates.
            assert wait_until(
                lambda: bool(late.put("probe/x", b"1")) or got.is_set(), timeout_s=6.0, step_s=0.1
            )
    finally:
        early.close()


def test_client_open_fails_at_once_without_a_router() -> None:
    port = free_port()
    t0 = time.monotonic()
    with pytest.raises(zenoh.ZError):
        open_session(TransportConfig(mode="client", connect=(f"tcp/127.0.0.1:{port}",)))
    assert time.monotonic() - t0 < 3.0


@pytest.mark.parametrize("host", ["127.0.0.1", "0.0.0.0", "::1"])
def test_a_free_port_is_held_from_other_choices_until_a_listener_takes_it(host: str) -> None:
    """What a second pytest-xdist worker or a suite's parallel cells need: between free_port()
    and the child's bind, no other process is handed the same port by the OS (a bind without
    SO_REUSEADDR is refused), while Zenoh's listener binds it at once."""
    import socket

    from protocol.transport import free_port as free_port_on

    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    with socket.socket(family) as probe:
        try:
            probe.bind((host, 0))
        except OSError:
            pytest.skip(f"{host} cannot be bound here")
    port = free_port_on(host, "tcp")
    assert port is not None
    with socket.socket(family) as other, pytest.raises(OSError, match="in use"):
        other.bind((host, port))
    endpoint = f"tcp/[{host}]:{port}" if ":" in host else f"tcp/{host}:{port}"
    with (
        open_session(TransportConfig(listen=(endpoint,))) as session,
        open_session(TransportConfig(connect=(endpoint,))) as peer,
    ):
        assert wait_until(lambda: bool(session.info.peers_zid()), 5.0)
        assert peer.info.peers_zid()
    assert free_port_on("192.0.2.1", "tcp") is None  # not this host's: no port, no exception
