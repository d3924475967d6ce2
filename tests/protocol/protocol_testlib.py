"""Helpers of the protocol tests (a uniquely named module: ``conftest`` is not importable
safely when several test directories have one). Free ports, private key prefixes, sample
messages, and manager processes started with ``subprocess`` (never a fork of a process
holding a session).
"""

from __future__ import annotations

import itertools
import json
import os
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import msgpack
import pytest
import zenoh

from protocol.codec import decode
from protocol.errors import CODES, ProtocolError
from protocol.keys import KeySpace
from protocol.messages import Delegation, ErrorMessage, Hello, Intervention, make_hello
from protocol.transport import TransportConfig, open_session

ROOT = Path(__file__).resolve().parents[2]
SCRIPTED_MANAGER = Path(__file__).with_name("scripted_manager.py")
_counter = itertools.count()


def unique_prefix() -> str:
    return f"test{os.getpid()}x{next(_counter)}"


def make_test_hello(sim_id: str = "sim-a", n_obs: int = 3, timeout_s: float = 2.0) -> Hello:
    return make_hello(
        sim_id,
        team="night+ai",
        drivers=("human", "ai"),
        tasks=("left", "right", "straight"),
        obs_names=[f"x{i}" for i in range(n_obs)],
        obs_units=["m"] * n_obs,
        reply_timeout_s=timeout_s,
    )


def make_event(
    seq: int,
    *,
    sim_id: str = "sim-a",
    episode: int = 0,
    n_obs: int = 3,
    terminal: bool = False,
    outcome: str | None = None,
    driver: str | None = "ai",
) -> Intervention:
    if terminal:
        cues: tuple[str, ...] = () if outcome == "aborted" else (outcome or "goal",)
        outcome = outcome or "goal"
    else:
        cues = ("start",) if seq == 0 else ("speed",)
    return Intervention(
        sim_id=sim_id,
        episode=episode,
        seed=1234 + episode,
        task="left",
        seq=seq,
        step=seq * 7,
        t=seq * 0.7,
        cues=cues,
        onsets={cues[0]: 1} if cues else {},
        driver=None if seq == 0 else driver,
        obs=tuple(float(i) + 0.5 * seq for i in range(n_obs)),
        terminal=terminal,
        outcome=outcome,
    )


def wait_until(predicate: Callable[[], bool], timeout_s: float = 5.0, step_s: float = 0.01) -> bool:
    """Poll ``predicate`` until it holds (timed: a test never hangs on a lost message)."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(step_s)
    return predicate()


@dataclass
class Net:
    """One test's private network: a prefix, a port the test's own session listens on."""

    prefix: str
    port: int
    keys: KeySpace
    session: zenoh.Session
    procs: list[subprocess.Popen[str]] = field(default_factory=list)

    @property
    def endpoint(self) -> str:
        return f"tcp/127.0.0.1:{self.port}"

    def open_peer(self) -> zenoh.Session:
        """A second in-process session connected to the first (for in-process link tests)."""
        return open_session(TransportConfig(connect=(self.endpoint,)))

    def spawn(self, *args: str, script: str = "minimal") -> subprocess.Popen[str]:
        """Start a manager process connecting to this test's session."""
        if script == "minimal":
            cmd = [sys.executable, "-m", "protocol.examples.minimal_manager"]
        else:
            cmd = [sys.executable, str(SCRIPTED_MANAGER)]
        cmd += ["--prefix", self.prefix, "--connect", self.endpoint, *args]
        env = {**os.environ, "PYTHONPATH": f"{ROOT}{os.pathsep}{os.environ.get('PYTHONPATH', '')}"}
        proc = subprocess.Popen(
            cmd, cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
        )
        self.procs.append(proc)
        return proc


def stop(proc: subprocess.Popen[str], timeout_s: float = 10.0) -> tuple[int, dict, str]:
    """SIGTERM a manager, wait for a clean exit; return (code, JSON summary, stderr)."""
    if proc.poll() is None:
        proc.terminate()
    out, err = proc.communicate(timeout=timeout_s)
    lines = [ln for ln in out.splitlines() if ln.startswith("{")]
    return proc.returncode, (json.loads(lines[-1]) if lines else {}), err


# --- messages and rejections, for the message tests ------------------------------------------

HELLO = make_test_hello()
EVENT = make_event(3)
START = make_event(0)
TERMINAL = make_event(9, terminal=True, outcome="collision")
DELEGATION = Delegation.answer(EVENT, "human", "mgr-1")
ERROR = ErrorMessage("sim-a", "field", "delegation.driver: bad", 0, 3, "mgr-1")
ALL = [HELLO, EVENT, START, TERMINAL, DELEGATION, ERROR]
#: Stands for "remove this field" in ``wire``.
DEL = object()


def wire(msg: object, /, **changes: object) -> bytes:
    """The message's wire map with some fields changed (or removed, with ``DEL``)."""
    m = msg.to_wire()  # type: ignore[attr-defined]
    for key, value in changes.items():
        if value is DEL:
            m.pop(key)
        else:
            m[key] = value
    return msgpack.packb(m)


def rejects(data: bytes, code: str, *fragments: str, decoder=decode) -> ProtocolError:
    """Decoding ``data`` fails with ``code``, one line, naming every fragment."""
    with pytest.raises(ProtocolError) as info:
        decoder(data)
    err = info.value
    assert err.code == code, err
    assert err.code in CODES
    assert "\n" not in str(err) and "\r" not in str(err)
    for fragment in fragments:
        assert fragment in err.message, (fragment, err.message)
    return err
