"""The ``lab`` fixture: real ``sim-server`` / ``manager-agent`` processes on a private network.

Each test gets its own key prefix and fresh loopback ports (multicast scouting stays off, the
programs' default, so tests never see each other or a stray experiment), short timeouts and a
1 s link lease, and every process it started is killed at teardown whatever happened. Output
goes to files, not pipes: a chatty child can never block on a full pipe, and a failing test
prints the tail of every child's stderr.

Everything a test needs is a method of :class:`Lab` (tests never import this module: several
test directories have a ``conftest.py``, so the name is not importable safely).
"""

from __future__ import annotations

import contextlib
import itertools
import json
import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any

import pytest
import zenoh

from experiments.processes import free_port
from experiments.topology import manager_summary, parse_stats
from protocol.codec import decode_error, decode_intervention
from protocol.keys import KeySpace
from protocol.messages import ErrorMessage, Intervention
from protocol.transport import TransportConfig, open_session

ROOT = Path(__file__).resolve().parents[2]
HERE = Path(__file__).resolve().parent
BIN = Path(sys.executable).parent
TEAM = "night1_colorblind1"
_counter = itertools.count()


class Proc:
    """One child process; stdout and stderr go to files in the test's directory."""

    def __init__(
        self, name: str, argv: list[str], log_dir: Path, env: dict[str, str], new_session: bool
    ) -> None:
        self.name = name
        self.argv = argv
        self.out_path = log_dir / f"{name}.out"
        self.err_path = log_dir / f"{name}.err"
        with open(self.out_path, "wb") as out, open(self.err_path, "wb") as err:
            self.popen = subprocess.Popen(
                argv,
                cwd=ROOT,
                env=env,
                stdin=subprocess.DEVNULL,
                stdout=out,
                stderr=err,
                start_new_session=new_session,
            )
        self.new_session = new_session
        self.started = time.monotonic()

    @property
    def pid(self) -> int:
        return self.popen.pid

    def running(self) -> bool:
        return self.popen.poll() is None

    def out(self) -> str:
        return self.out_path.read_text(errors="replace")

    def err(self) -> str:
        return self.err_path.read_text(errors="replace")

    def wait(self, timeout_s: float) -> int:
        """The exit code; a process still running after ``timeout_s`` fails the test."""
        try:
            return self.popen.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            pytest.fail(f"{self.name} still running after {timeout_s} s; stderr:\n{self.tail()}")

    def send(self, sig: int) -> None:
        if self.running():
            self.popen.send_signal(sig)

    def kill(self) -> None:
        """SIGKILL (its whole session when it has one: hybrid-run's children too) and reap."""
        with contextlib.suppress(ProcessLookupError):
            if self.new_session:
                os.killpg(self.pid, signal.SIGKILL)
            else:
                self.popen.kill()
        with contextlib.suppress(subprocess.TimeoutExpired):
            self.popen.wait(timeout=10)

    def tail(self, n: int = 4000) -> str:
        return self.err()[-n:]


class FakeManager:
    """A manager made of a bare Zenoh session, to send what no correct manager would.

    It declares a manager liveliness token (so the simulator publishes), hears one simulator's
    events, and for each non-terminal event publishes the payloads ``respond(event)`` returns,
    in order, on that simulator's delegation key. It also collects the simulator's error
    reports. Exceptions in its callbacks are kept and re-raised by :meth:`check`.
    """

    def __init__(
        self,
        session: zenoh.Session,
        keys: KeySpace,
        sim_id: str,
        manager_id: str,
        respond: Callable[[Intervention], list[bytes]],
    ) -> None:
        self.respond = respond
        self.events: list[Intervention] = []
        self.errors: list[ErrorMessage] = []
        self.failures: list[BaseException] = []
        block = zenoh.CongestionControl.BLOCK
        self._pub = session.declare_publisher(keys.delegation(sim_id), congestion_control=block)
        self._subs = [
            session.declare_subscriber(keys.event(sim_id), self._on_event),
            session.declare_subscriber(keys.sim_error(sim_id), self._on_error),
        ]
        # Last, as ManagerLink does: once the sim sees the token, the subscriber exists.
        self._token = session.liveliness().declare_token(keys.alive_manager(manager_id))

    def _on_event(self, sample: zenoh.Sample) -> None:
        try:
            event = decode_intervention(sample.payload.to_bytes())
            self.events.append(event)
            if not event.terminal:
                for payload in self.respond(event):
                    self._pub.put(payload)
        except BaseException as exc:  # reported by check()
            self.failures.append(exc)

    def _on_error(self, sample: zenoh.Sample) -> None:
        try:
            self.errors.append(decode_error(sample.payload.to_bytes()))
        except BaseException as exc:  # reported by check()
            self.failures.append(exc)

    def check(self) -> None:
        if self.failures:
            raise AssertionError(f"fake manager callbacks failed: {self.failures!r}")


class Lab:
    """One test's private network and processes."""

    def __init__(self, tmp: Path) -> None:
        self.tmp = tmp
        self.prefix = f"proc{os.getpid()}x{next(_counter)}"
        self.keys = KeySpace(self.prefix)
        self.procs: list[Proc] = []
        self.sessions: list[zenoh.Session] = []
        self._names: dict[str, int] = {}
        self.env = {
            **os.environ,
            # tests/process on the path: the children load helper managers from it by import
            # path; ROOT too, for `python -m protocol.examples...` from any install state.
            "PYTHONPATH": os.pathsep.join(
                [str(HERE), str(ROOT), *filter(None, [os.environ.get("PYTHONPATH")])]
            ),
            "PYTHONUNBUFFERED": "1",
        }
        self.env.pop("RUST_LOG", None)

    # --- network ---------------------------------------------------------------------------------
    @staticmethod
    def endpoint() -> str:
        """A fresh loopback endpoint for one listener."""
        return f"tcp/127.0.0.1:{free_port()}"

    def open_session(self, listen: str) -> zenoh.Session:
        """A session in the test process (closed at teardown: an open one hangs pytest's exit)."""
        session = open_session(TransportConfig(listen=(listen,), lease_ms=1000))
        self.sessions.append(session)
        return session

    def fake_manager(
        self,
        respond: Callable[[Intervention], list[bytes]],
        sim_id: str = "sim-a",
        manager_id: str = "fake",
    ) -> tuple[FakeManager, str]:
        """A :class:`FakeManager` listening on a fresh endpoint; returns it and the endpoint."""
        endpoint = self.endpoint()
        fake = FakeManager(self.open_session(endpoint), self.keys, sim_id, manager_id, respond)
        return fake, endpoint

    # --- processes -------------------------------------------------------------------------------
    def start(self, name: str, argv: list[str], *, new_session: bool = False) -> Proc:
        n = self._names.get(name, 0)
        self._names[name] = n + 1
        proc = Proc(f"{name}{n or ''}", argv, self.tmp, self.env, new_session)
        self.procs.append(proc)
        return proc

    def sim(
        self,
        *extra: str,
        sim_id: str = "sim-a",
        connect: Sequence[str] = (),
        listen: Sequence[str] = (),
        results: Path | None = None,
        seeds: str = "0:2",
        tasks: str = "left,right",
        reply_timeout: float = 5.0,
        manager_wait: float = 5.0,
    ) -> Proc:
        """``sim-server`` on this test's prefix (managed unless ``extra`` has ``--solo``)."""
        argv = [str(BIN / "sim-server"), "--team", TEAM, "--prefix", self.prefix]
        argv += ["--sim-id", sim_id, "--seeds", seeds, "--tasks", tasks, "--lease-ms", "1000"]
        argv += ["--reply-timeout", str(reply_timeout), "--manager-wait", str(manager_wait)]
        argv += [f"--connect={e}" for e in connect] + [f"--listen={e}" for e in listen]
        if results is not None:
            argv += ["--results", str(results)]
        return self.start(sim_id, argv + list(extra))

    def manager(
        self,
        manager: str = "random",
        *extra: str,
        manager_id: str = "mgr-a",
        listen: Sequence[str] = (),
        connect: Sequence[str] = (),
        config: dict[str, str | int | float] | None = None,
    ) -> Proc:
        """``manager-agent`` on this test's prefix; ``config`` becomes its --manager-config."""
        argv = [str(BIN / "manager-agent"), "--manager", manager, "--prefix", self.prefix]
        argv += ["--manager-id", manager_id, "--lease-ms", "1000"]
        argv += [f"--connect={e}" for e in connect] + [f"--listen={e}" for e in listen]
        if config:
            path = self.tmp / f"{manager_id}.toml"
            path.write_text("".join(f"{k} = {json.dumps(v)}\n" for k, v in config.items()))
            argv += ["--manager-config", str(path)]
        return self.start(manager_id, argv + list(extra))

    def gate_manager(self, hold_s: float, **kwargs: Any) -> tuple[Proc, Path]:
        """A ``manager-agent`` that stalls ``hold_s`` once mid-episode (process_gate_manager.py),
        and the marker file it writes when it does."""
        marker = self.tmp / "held.json"
        config = {"marker": str(marker), "hold_s": hold_s}
        return self.manager("process_gate_manager:GateManager", config=config, **kwargs), marker

    def wait_ready(self, proc: Proc, text: str, timeout_s: float = 15.0) -> None:
        """Wait until ``text`` appears in the process's stderr or stdout."""
        self.wait_for(
            lambda: text in proc.err() or text in proc.out(),
            timeout_s,
            f"{proc.name} to print {text!r}",
            proc,
        )

    def wait_for(
        self,
        predicate: Callable[[], Any],
        timeout_s: float,
        what: str,
        proc: Proc | None = None,
    ) -> Any:
        """Poll ``predicate`` every 10 ms; fail with ``what`` (and a stderr tail) on timeout."""
        deadline = time.monotonic() + timeout_s
        while True:
            value = predicate()
            if value:
                return value
            if time.monotonic() > deadline:
                tail = f"; {proc.name} stderr:\n{proc.tail()}" if proc else ""
                pytest.fail(f"timed out after {timeout_s} s waiting for {what}{tail}")
            time.sleep(0.01)

    # --- results files and stats -------------------------------------------------------------------
    @staticmethod
    def read_results(path: Path) -> tuple[dict, list[dict]]:
        """(run header, episode records), strictly: every line must be a JSON object."""
        lines = path.read_text(encoding="utf-8").splitlines()
        assert lines, f"{path} is empty"
        records = []
        for i, line in enumerate(lines):
            try:
                records.append(json.loads(line))
            except json.JSONDecodeError as exc:
                pytest.fail(f"{path}:{i + 1} is not valid JSON ({exc}): {line[:120]!r}")
        header, episodes = records[0], records[1:]
        assert header["type"] == "run", header
        assert all(r["type"] == "episode" for r in episodes), [r["type"] for r in episodes]
        return header, episodes

    @staticmethod
    def episodes_so_far(path: Path) -> list[dict]:
        """Complete episode lines written so far (for polling a running simulator)."""
        if not path.exists():
            return []
        out = []
        for line in path.read_text(encoding="utf-8").splitlines():
            with contextlib.suppress(json.JSONDecodeError):
                rec = json.loads(line)
                if rec.get("type") == "episode":
                    out.append(rec)
        return out

    @staticmethod
    def stats(text: str, cls_name: str) -> dict[str, Any]:
        """The fields of the last ``cls_name(...)`` dataclass repr in ``text``."""
        return parse_stats(text, cls_name)

    def sim_stats(self, proc: Proc) -> dict[str, Any]:
        """The SimulatorLink counters sim-server prints when it stops."""
        return self.stats(proc.err(), "SimulatorStats")

    def manager_summary(self, proc: Proc) -> dict[str, Any]:
        """manager-agent's last line: agent counts plus the ManagerLink counters (``link``)."""
        return manager_summary(proc.err())

    # --- teardown ------------------------------------------------------------------------------------
    def close(self, failed: bool) -> None:
        for proc in self.procs:
            if proc.running():
                proc.kill()
        for session in self.sessions:
            with contextlib.suppress(Exception):
                session.close()
        if failed:
            for proc in self.procs:
                print(f"--- {proc.name} (exit {proc.popen.returncode}): {' '.join(proc.argv)}")
                print(proc.tail())


@pytest.fixture
def lab(tmp_path: Path, test_failed: Callable[[], bool]) -> Iterator[Lab]:
    the_lab = Lab(tmp_path)
    try:
        yield the_lab
    finally:
        the_lab.close(test_failed())
