"""The bare TCP round trip between two hosts: what the network path alone costs a decision.

``hybrid-bench scale --hosts netns`` measures it before its runs, on loopback (both ends on
this machine's loopback) and across a veth (an echo server on the hub, the client on a
simulator's host), with an intervention-sized payload (600 bytes) answered by a
delegation-sized one (100 bytes), one at a time, TCP_NODELAY on both ends: no Zenoh, no
Python beyond a socket call each way, so the difference between the two is the kernel's path
(veth and a second network stack against loopback), not the programs'.

    python -m benchmarks.tcp_rtt serve HOST PORT      # answers until its client hangs up
    python -m benchmarks.tcp_rtt ping HOST PORT N     # prints the p50 and p99 in us

(Not a ``hybrid-bench`` command of its own: it has no ``main``.)
"""

from __future__ import annotations

import socket
import subprocess
import sys
import time
from collections.abc import Sequence

EVENT_BYTES = 600
REPLY_BYTES = 100


def _recv_exactly(conn: socket.socket, n: int) -> bytes:
    data = b""
    while len(data) < n:
        chunk = conn.recv(n - len(data))
        if not chunk:
            raise ConnectionError("peer closed")
        data += chunk
    return data


def serve(host: str, port: int) -> None:
    with socket.create_server((host, port)) as server:
        print("ready", flush=True)
        conn, _ = server.accept()
        with conn:
            conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            reply = b"r" * REPLY_BYTES
            try:
                while True:
                    _recv_exactly(conn, EVENT_BYTES)
                    conn.sendall(reply)
            except ConnectionError:
                return


def ping(host: str, port: int, n: int) -> tuple[float, float]:
    """p50 and p99 of ``n`` round trips after 50 of warm-up, in microseconds."""
    event = b"e" * EVENT_BYTES
    times = []
    with socket.create_connection((host, port), timeout=10) as conn:
        conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        for k in range(n + 50):
            t0 = time.perf_counter()
            conn.sendall(event)
            _recv_exactly(conn, REPLY_BYTES)
            if k >= 50:
                times.append(time.perf_counter() - t0)
    times.sort()
    return times[len(times) // 2] * 1e6, times[min(len(times) - 1, int(0.99 * len(times)))] * 1e6


def measure(
    server_wrap: Sequence[str], client_wrap: Sequence[str], host: str, port: int, n: int = 500
) -> tuple[float, float]:
    """One probe: the server under ``server_wrap`` (e.g. ``ip netns exec HUB``) listening on
    ``host:port``, the client under ``client_wrap``; returns (p50, p99) in microseconds."""
    me = [sys.executable, "-m", "benchmarks.tcp_rtt"]
    server = subprocess.Popen(
        [*server_wrap, *me, "serve", host, str(port)], stdout=subprocess.PIPE, text=True
    )
    try:
        assert server.stdout is not None
        if server.stdout.readline().strip() != "ready":
            raise RuntimeError(f"the TCP echo server did not start on {host}:{port}")
        try:
            done = subprocess.run(
                [*client_wrap, *me, "ping", host, str(port), str(n)],
                capture_output=True,
                text=True,
                timeout=120,
                check=False,
            )
        except subprocess.TimeoutExpired:
            raise RuntimeError(f"the TCP round-trip probe to {host}:{port} hung") from None
        if done.returncode != 0:
            why = (done.stderr.strip().splitlines() or ["no message"])[-1]
            raise RuntimeError(f"the TCP round-trip probe to {host}:{port} failed: {why}")
        p50, p99 = done.stdout.split()
        return float(p50), float(p99)
    finally:
        server.kill()
        server.wait()


if __name__ == "__main__":
    cmd, host, port = sys.argv[1], sys.argv[2], int(sys.argv[3])
    if cmd == "serve":
        serve(host, port)
    else:
        p50, p99 = ping(host, port, int(sys.argv[4]))
        print(f"{p50:.1f} {p99:.1f}")
