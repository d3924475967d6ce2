"""Network hosts on one machine: Linux network namespaces joined to a hub by veth pairs.

    with Hosts(["manager", "sim-0", "sim-1"]) as hosts:   # needs root and iproute2
        hosts.wrap("sim-0")              # ["ip", "netns", "exec", NS]: a command prefix
        hosts.hub_address("sim-0")       # the hub's address on sim-0's link (the router's)
        hosts.set_delay(2.0)             # tc netem on every link (where the kernel has netem)

A star: one *hub* namespace (where a router runs) and one namespace per spoke (a host: a
simulator, the manager), each spoke joined to the hub by its own veth pair with its own /24
(``10.<net>.<k>.1`` on the hub, ``.2`` on the host). A spoke has no route but its link and the
hub does not forward, so two hosts can meet only through a program in the hub: that is what
makes the router the only path, as on separate machines. TCP between the namespaces is real
kernel TCP across a veth; only the wire's delay is missing unless ``set_delay`` adds one.

Both ends of every veth are created inside their namespaces, so nothing is added to the root
namespace and deleting the namespaces deletes every link. Names carry this process's pid and a
random tag (unique per run); :meth:`Hosts.close` removes them on every exit path the caller's
``with`` sees (an exception, Ctrl-C), and :func:`sweep_stale` removes those of runs whose
process is gone (a SIGKILL). Used by ``hybrid-bench scale --hosts netns`` and
``tests/deploy/test_deploy_netns.py``.
"""

from __future__ import annotations

import contextlib
import os
import re
import secrets
import shutil
import signal
import subprocess
import threading
from collections.abc import Iterator, Sequence
from dataclasses import dataclass

from protocol.process import pid_alive

#: Every namespace this module makes is named PREFIX<pid>x<tag><role code>.
PREFIX = "hbns"
_NAME = re.compile(rf"^{PREFIX}(\d+)x[0-9a-f]+")


class NetnsUnavailable(RuntimeError):
    """This machine cannot make the hosts (not root, no iproute2, no netem, ...): one line."""


@dataclass(frozen=True)
class Link:
    """One spoke: its namespace and the two ends of its veth pair with their addresses."""

    role: str
    netns: str
    hub_dev: str  # the end inside the hub namespace
    dev: str  # the end inside the spoke's namespace
    hub_ip: str
    ip: str


def plan(roles: Sequence[str], net: int, tag: str) -> list[Link]:
    """The links of a star of ``roles`` around the hub (pure: names and addresses only): the
    k-th role's namespace ``<tag>h<k>``, its subnet ``10.<net>.<k>.0/24``."""
    if not 0 < len(roles) <= 250:
        raise ValueError(f"between 1 and 250 hosts, not {len(roles)}")
    if len(set(roles)) != len(roles):
        raise ValueError(f"host roles must be distinct: {list(roles)}")
    return [
        Link(role, f"{tag}h{k}", f"hub{k}", "eth0", f"10.{net}.{k}.1", f"10.{net}.{k}.2")
        for k, role in enumerate(roles, start=1)
    ]


def setup_commands(hub: str, links: Sequence[Link]) -> list[list[str]]:
    """The ``ip`` argument lists that build the star once the namespaces exist (pure)."""
    steps: list[list[str]] = [["-n", hub, "link", "set", "lo", "up"]]
    for ln in links:
        pair = ("type", "veth", "peer", "name", ln.dev, "netns", ln.netns)
        steps += [
            ["link", "add", ln.hub_dev, "netns", hub, *pair],
            ["-n", hub, "addr", "add", f"{ln.hub_ip}/24", "dev", ln.hub_dev],
            ["-n", ln.netns, "addr", "add", f"{ln.ip}/24", "dev", ln.dev],
            ["-n", hub, "link", "set", ln.hub_dev, "up"],
            ["-n", ln.netns, "link", "set", ln.dev, "up"],
            ["-n", ln.netns, "link", "set", "lo", "up"],
        ]
    return steps


def _run(argv: Sequence[str], timeout_s: float = 10.0) -> subprocess.CompletedProcess[str]:
    """``argv``, its output captured; one that hangs is a RuntimeError naming it."""
    try:
        return subprocess.run(
            list(argv), capture_output=True, text=True, timeout=timeout_s, check=False
        )
    except subprocess.TimeoutExpired:
        raise RuntimeError(f"{' '.join(argv)} did not end within {timeout_s:g} s") from None


def ip(*args: str) -> subprocess.CompletedProcess[str]:
    """One ``ip`` command; the caller reads ``returncode`` and ``stderr``."""
    return _run(["ip", *args])


def _first_line(text: str) -> str:
    return next((line.strip() for line in text.splitlines() if line.strip()), "no message")


def unavailable_reason() -> str | None:
    """Why namespaces cannot be made here, before trying (None: worth a try)."""
    if shutil.which("ip") is None:
        return "network namespaces need iproute2 (`ip`), which is not installed"
    if os.geteuid() != 0:
        return "network namespaces need root (ip netns add); run as root or use --hosts loopback"
    return None


def namespaces() -> list[str]:
    """The names of every network namespace ``ip netns`` knows."""
    r = ip("netns", "list")
    return [line.split()[0] for line in r.stdout.splitlines() if line.strip()]


def owned_by(pid: int) -> list[str]:
    """The namespaces this module made for process ``pid`` (still present)."""
    return [ns for ns in namespaces() if (m := _NAME.match(ns)) and int(m.group(1)) == pid]


def sweep_stale() -> list[str]:
    """Delete the namespaces of earlier runs whose process is gone (killed before it could
    clean up) and that hold no process any more; returns their names."""
    removed = []
    for ns in namespaces():
        m = _NAME.match(ns)
        stale = m and not pid_alive(int(m.group(1))) and not ip("netns", "pids", ns).stdout.strip()
        if stale and ip("netns", "del", ns).returncode == 0:
            removed.append(ns)
    return removed


@contextlib.contextmanager
def _no_interrupts() -> Iterator[None]:
    """Hold SIGINT/SIGTERM off while namespaces are made or removed (main thread only), so
    that a Ctrl-C never leaves one half-made or unrecorded; a signal that came is re-raised
    as KeyboardInterrupt afterwards."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    got: list[int] = []
    old = {
        s: signal.signal(s, lambda n, _f: got.append(n)) for s in (signal.SIGINT, signal.SIGTERM)
    }
    try:
        yield
    finally:
        for s, handler in old.items():
            signal.signal(s, handler)
    if got:
        raise KeyboardInterrupt


class Hosts:
    """A hub namespace and one namespace per role, joined by veth pairs (see the module)."""

    def __init__(self, roles: Sequence[str], *, net: int = 77) -> None:
        self.tag = f"{PREFIX}{os.getpid()}x{secrets.token_hex(3)}"
        self.hub = f"{self.tag}hub"
        self.links = {ln.role: ln for ln in plan(roles, net, self.tag)}
        self.created: list[str] = []
        self.delay_ms = 0.0

    # --- lifetime ------------------------------------------------------------------------------

    def open(self) -> Hosts:
        """Make the namespaces and links; on any failure remove what was made and raise
        :class:`NetnsUnavailable` with the failing command's one-line reason."""
        reason = unavailable_reason()
        if reason:
            raise NetnsUnavailable(reason)
        try:
            with _no_interrupts():
                for ns in [self.hub, *(ln.netns for ln in self.links.values())]:
                    r = ip("netns", "add", ns)
                    if r.returncode != 0:
                        raise NetnsUnavailable(
                            f"cannot create a network namespace: {_first_line(r.stderr)}"
                        )
                    self.created.append(ns)
                for step in setup_commands(self.hub, list(self.links.values())):
                    r = ip(*step)
                    if r.returncode != 0:
                        raise NetnsUnavailable(
                            f"`ip {' '.join(step)}` failed: {_first_line(r.stderr)}"
                        )
        except BaseException:
            self.close()
            raise
        return self

    def close(self) -> None:
        """Delete every namespace made (their veth ends go with them). Call it after the
        programs inside have exited: a namespace lives on while a process is in it."""
        with _no_interrupts():
            while self.created:
                ip("netns", "del", self.created.pop())

    def __enter__(self) -> Hosts:
        return self.open()

    def __exit__(self, *_exc: object) -> None:
        self.close()

    # --- what programs need ----------------------------------------------------------------

    def wrap(self, role: str | None = None) -> list[str]:
        """The command prefix that runs a program on ``role``'s host (None: on the hub)."""
        return ["ip", "netns", "exec", self.hub if role is None else self.links[role].netns]

    def address(self, role: str) -> str:
        """``role``'s own address (on its link to the hub)."""
        return self.links[role].ip

    def hub_address(self, role: str) -> str:
        """The hub's address on ``role``'s link: where a program on that host connects."""
        return self.links[role].hub_ip

    def reachable(self, role: str, address: str) -> bool:
        """Whether ``role``'s host has a route to ``address`` (``ip route get``)."""
        return ip("-n", self.links[role].netns, "route", "get", address).returncode == 0

    def set_delay(self, delay_ms: float) -> None:
        """A one-way delay of ``delay_ms`` on every link, both directions (``tc netem`` on the
        egress of both veth ends; 0 removes it). A message between two hosts crosses two links,
        so a decision's round trip (simulator -> router -> manager and back) gains 4 x delay."""
        if shutil.which("tc") is None:
            raise NetnsUnavailable("a link delay needs `tc` (iproute2), which is not installed")
        for ln in self.links.values():
            for ns, dev in ((self.hub, ln.hub_dev), (ln.netns, ln.dev)):
                if delay_ms > 0:
                    netem = ["netem", "delay", f"{delay_ms}ms"]
                    r = _run(["tc", "-n", ns, "qdisc", "replace", "dev", dev, "root", *netem])
                    if r.returncode != 0:
                        why = _first_line(r.stderr)
                        if "unknown" in why.lower():
                            why = "this kernel has no netem qdisc (CONFIG_NET_SCH_NETEM)"
                        raise NetnsUnavailable(f"cannot add a {delay_ms} ms link delay: {why}")
                else:
                    _run(["tc", "-n", ns, "qdisc", "del", "dev", dev, "root"])
        self.delay_ms = delay_ms


__all__ = [
    "Hosts",
    "Link",
    "NetnsUnavailable",
    "owned_by",
    "plan",
    "setup_commands",
    "sweep_stale",
    "unavailable_reason",
]
