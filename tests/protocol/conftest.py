"""The ``net`` fixture: one test's private Zenoh network (helpers in protocol_testlib.py)."""

from __future__ import annotations

import contextlib
from collections.abc import Iterator

import pytest
import zenoh
from protocol_testlib import Net, unique_prefix, wait_until

from experiments.processes import free_port
from protocol.keys import KeySpace
from protocol.transport import TransportConfig, open_session


@pytest.fixture
def net() -> Iterator[Net]:
    port = free_port()
    prefix = unique_prefix()
    session = open_session(TransportConfig(listen=(f"tcp/127.0.0.1:{port}",)))
    n = Net(prefix, port, KeySpace(prefix), session)
    try:
        yield n
    finally:
        for proc in n.procs:
            if proc.poll() is None:
                proc.kill()
            with contextlib.suppress(Exception):
                proc.communicate(timeout=5)
        session.close()


@pytest.fixture
def peer(net: Net) -> Iterator[zenoh.Session]:
    """A second session, connected to the test's first one."""
    session = net.open_peer()
    assert wait_until(lambda: bool(net.session.info.peers_zid()), 5.0)
    yield session
    session.close()
