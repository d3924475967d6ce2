"""The deployment topology as local processes: a router, one manager, N simulators, all clients.

This is what docker-compose.yml runs, minus Docker: ``deploy/router.py`` stands in for
``zenohd`` (the same library in router mode, the same JSON5 config), and every program joins in
client mode through it, with the identity's credentials when access control is on. Used by
``benchmarks/scale.py``, ``experiments/soak.py`` and the tests in ``tests/deploy``; each stack
has its own key prefix and a free port, and :meth:`Stack.close` kills whatever it started.
"""

from __future__ import annotations

import ast
import contextlib
import os
import re
import signal
import subprocess
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from experiments.processes import free_port, program, stop

ROOT = Path(__file__).resolve().parents[1]
DEPLOY = ROOT / "deploy"


def client_config(identity: str, deploy: Path = DEPLOY) -> Path:
    """The client JSON5 file of one identity (user/password for the router's ACL) in a
    deployment folder (``deploy/generate.py`` writes one for any number of simulators)."""
    return deploy / "clients" / f"{identity}.json5"


def rss_kib(pid: int) -> int:
    """Resident set size of a live process, KiB (``VmRSS`` of /proc; 0 once it is gone)."""
    try:
        with open(f"/proc/{pid}/status", encoding="ascii") as f:
            for line in f:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1])
    except OSError:
        pass
    return 0


def parse_stats(text: str, cls_name: str) -> dict[str, Any]:
    """The fields of the last ``cls_name(...)`` dataclass repr the programs print at exit."""
    start = text.rfind(f"{cls_name}(")
    if start < 0:
        raise ValueError(f"no {cls_name}(...) in:\n{text[-2000:]}")
    depth, end = 0, start
    for end in range(start + len(cls_name), len(text)):
        depth += {"(": 1, ")": -1}.get(text[end], 0)
        if depth == 0:
            break
    call = ast.parse(text[start : end + 1], mode="eval").body
    assert isinstance(call, ast.Call)
    return {kw.arg: ast.literal_eval(kw.value) for kw in call.keywords if kw.arg}


def manager_summary(text: str) -> dict[str, Any]:
    """manager-agent's last line: agent counts plus its ManagerLink counters (``link``)."""
    m = re.search(
        r"done: (\d+) decisions, (\d+) episodes ended \((\d+) goals\), (\d+) dropped", text
    )
    if not m:
        raise ValueError(f"no summary line in manager stderr:\n{text[-2000:]}")
    decisions, ended, goals, dropped = map(int, m.groups())
    return {
        "decisions": decisions,
        "ended": ended,
        "goals": goals,
        "dropped": dropped,
        "link": parse_stats(text, "ManagerStats"),
    }


class Proc:
    """One child; stdout and stderr go to files (a chatty child never blocks on a pipe)."""

    def __init__(self, name: str, argv: list[str], log_dir: Path, env: dict[str, str]) -> None:
        self.name = name
        self.argv = argv
        self.err_path = log_dir / f"{name}.err"
        self.out_path = log_dir / f"{name}.out"
        with open(self.out_path, "wb") as out, open(self.err_path, "wb") as err:
            self.popen = subprocess.Popen(
                argv, cwd=ROOT, env=env, stdin=subprocess.DEVNULL, stdout=out, stderr=err
            )

    @property
    def pid(self) -> int:
        return self.popen.pid

    def running(self) -> bool:
        return self.popen.poll() is None

    def err(self) -> str:
        return self.err_path.read_text(errors="replace")

    def wait_text(self, text: str, timeout_s: float) -> None:
        """Wait until ``text`` is in the child's stderr; raise (with its tail) otherwise."""
        deadline = time.monotonic() + timeout_s
        while text not in self.err():
            if not self.running() or time.monotonic() > deadline:
                raise RuntimeError(
                    f"{self.name} did not print {text!r} (exit {self.popen.poll()}):\n"
                    f"{self.err()[-3000:]}"
                )
            time.sleep(0.02)

    def stop(self, timeout_s: float = 20.0) -> int:
        """SIGINT (the programs' clean stop), then SIGKILL if it does not exit in time."""
        return stop(self.popen, signal.SIGINT, timeout_s)


class Stack:
    """A router and the programs of one deployment, on ``host`` and a free port.

    ``acl``: the router runs ``<deploy>/router.json5`` (user/password + access control) and each
    program authenticates with its identity's client config; otherwise an open router.
    ``deploy``: the deployment folder (default: the checked-in ``deploy/``); ``proto``: its
    endpoints' protocol (``tls`` for one that ``deploy/generate.py --tls`` wrote).
    ``wrap``: a command prefix (``ip netns exec NS``) per program name (``sim-3``) or per role
    (``router``, ``manager``, ``sim``; a name's entry wins): the programs on network hosts
    (``experiments/netns.py``).
    """

    def __init__(
        self,
        log_dir: Path,
        *,
        acl: bool = True,
        prefix: str | None = None,
        host: str = "127.0.0.1",
        port: int | None = None,
        wrap: dict[str, Sequence[str]] | None = None,
        env: dict[str, str] | None = None,
        deploy: Path = DEPLOY,
        proto: str = "tcp",
    ) -> None:
        self.log_dir = Path(log_dir)
        self.deploy = Path(deploy)
        self.proto = proto
        self.log_dir.mkdir(parents=True, exist_ok=True)
        self.acl = acl
        self.port = port or free_port()
        self.prefix = prefix or f"stack{os.getpid()}p{self.port}"
        self.host = host
        self.wrap = wrap or {}
        self.env = {**os.environ, "PYTHONUNBUFFERED": "1", **(env or {})}
        self.env.pop("RUST_LOG", None)
        self.procs: list[Proc] = []

    def endpoint(self, host: str | None = None) -> str:
        return f"{self.proto}/{host or self.host}:{self.port}"

    def start(self, name: str, argv: list[str], role: str | None = None) -> Proc:
        prefix = self.wrap.get(name, self.wrap.get(role or name, ()))
        proc = Proc(name, [*prefix, *argv], self.log_dir, self.env)
        self.procs.append(proc)
        return proc

    def router(self, listen_host: str | None = None) -> Proc:
        """The router stand-in; returns once it listens."""
        argv = [sys.executable, str(DEPLOY / "router.py")]
        argv += ["--listen", self.endpoint(listen_host)]
        if self.acl:
            argv += ["--config", str(self.deploy / "router.json5")]
        proc = self.start("router", argv)
        proc.wait_text("router: ready", 20.0)
        return proc

    def _client_args(self, identity: str, connect_host: str | None) -> list[str]:
        args = [
            "--mode",
            "client",
            "--connect",
            self.endpoint(connect_host),
            "--prefix",
            self.prefix,
        ]
        if self.acl:
            args += ["--zenoh-config", str(client_config(identity, self.deploy))]
        return args

    def manager(
        self,
        manager: str = "random",
        *extra: str,
        manager_id: str = "manager-0",
        identity: str = "manager",
        connect_host: str | None = None,
        ready: bool = True,
    ) -> Proc:
        """``manager-agent`` in client mode; returns once it serves (unless ``ready=False``)."""
        argv = [program("manager-agent"), "--manager", manager, "--manager-id", manager_id]
        argv += self._client_args(identity, connect_host) + list(extra)
        proc = self.start(manager_id, argv, role="manager")
        if ready:
            proc.wait_text(" serving ", 30.0)
        return proc

    def sim(
        self,
        sim_id: str,
        *extra: str,
        seeds: str = "0:2",
        tasks: str = "left,right,straight",
        results: Path | None = None,
        identity: str | None = None,
        accept_from: str | None = "manager-0",
        connect_host: str | None = None,
    ) -> Proc:
        """``sim-server`` in client mode, authenticating as ``identity`` (default: its id)."""
        argv = [program("sim-server"), "--sim-id", sim_id, "--seeds", seeds, "--tasks", tasks]
        argv += ["--team", "night1_colorblind1"]
        argv += self._client_args(identity or sim_id, connect_host)
        if results is not None:
            argv += ["--results", str(results)]
        if accept_from:
            argv += ["--accept-from", accept_from]
        return self.start(sim_id, argv + list(extra), role="sim")

    def close(self) -> None:
        """Stop every child still running (SIGINT, then SIGKILL): nothing outlives the stack."""
        for proc in reversed(self.procs):
            with contextlib.suppress(Exception):
                proc.stop(timeout_s=10.0)

    def __enter__(self) -> Stack:
        return self

    def __exit__(self, *_exc: object) -> None:
        self.close()

    def tails(self, n: int = 1500) -> str:
        """The last lines of every child's stderr, for a failure message."""
        return "\n".join(f"--- {p.name}: {' '.join(p.argv)}\n{p.err()[-n:]}" for p in self.procs)
