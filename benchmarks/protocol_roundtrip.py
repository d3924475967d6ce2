"""What the protocol layer costs on top of bare Zenoh, for one decision round trip.

    hybrid-bench protocol_roundtrip [--n 2000] [--block 100] [--warmup 300] [--check]

Two processes on loopback (this one, the requester, and a responder it starts with
``subprocess``; never a fork of a process with an open session). In the same run, interleaved
in blocks so that machine noise hits both alike:

(a) bare Zenoh: put an intervention-sized payload on an event key; the responder's subscriber
    callback puts a delegation-sized reply on a reply key; the requester waits for it on a
    lock with a timeout (the same wait ``SimulatorLink.request`` uses);
(b) the protocol: ``SimulatorLink.request`` <-> ``ManagerLink`` with a handler that returns
    ``drivers[0]`` (encode, bounded decode, validation and matching on both sides).

Prints p50/p99 of both and the ratio of the p50s; the target is a ratio <= 1.25. ``--check``
makes a missed target the exit status (1).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import socket
import statistics
import subprocess
import sys
import threading
import time
from pathlib import Path

import zenoh

from protocol.keys import KeySpace
from protocol.links import ManagerLink, SimulatorLink
from protocol.messages import Delegation, Hello, Intervention, make_hello
from protocol.transport import TransportConfig, open_session

TARGET_RATIO = 1.25
N_OBS = 48  # an observation vector that makes the event about 600 bytes


def _hello(sim_id: str) -> Hello:
    return make_hello(
        sim_id,
        team="night+colorblind",
        drivers=("human", "ai"),
        tasks=("left", "right", "straight"),
        obs_names=[f"obs{i}" for i in range(N_OBS)],
        obs_units=["m"] * N_OBS,
        reply_timeout_s=2.0,
    )


def _event(sim_id: str, seq: int) -> Intervention:
    return Intervention(
        sim_id=sim_id,
        episode=3,
        seed=123456789,
        task="left",
        seq=seq,
        step=10 + seq,
        t=(10 + seq) * 0.1,
        cues=("start",) if seq == 0 else ("speed", "proximity"),
        onsets={"start": 1} if seq == 0 else {"proximity": 1},
        driver=None if seq == 0 else "ai",
        obs=tuple(0.123456789 * (i + 1) + seq for i in range(N_OBS)),
    )


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


# --- the responder process -------------------------------------------------------------------


def _serve(prefix: str, connect: str, reply_size: int) -> int:
    stop = threading.Event()
    reply = b"r" * reply_size
    with open_session(TransportConfig(connect=(connect,))) as session:
        keys = KeySpace(prefix)
        pub = session.declare_publisher(
            f"{prefix}/bare/reply", congestion_control=zenoh.CongestionControl.BLOCK, express=True
        )
        session.declare_subscriber(f"{prefix}/bare/event", lambda _s: pub.put(reply))
        session.declare_subscriber(f"{prefix}/bare/stop", lambda _s: stop.set())
        with ManagerLink(session, keys, "bench-manager", lambda h, _e: h.drivers[0]):
            print("ready", flush=True)
            stop.wait(600)
    return 0


# --- the requester ---------------------------------------------------------------------------


class _BareRequester:
    """Bare Zenoh with exactly the wait pattern of SimulatorLink.request."""

    def __init__(self, session: zenoh.Session, prefix: str) -> None:
        self._wake = threading.Lock()
        self._wake.acquire()
        self._pub = session.declare_publisher(
            f"{prefix}/bare/event", congestion_control=zenoh.CongestionControl.BLOCK, express=True
        )
        self._sub = session.declare_subscriber(f"{prefix}/bare/reply", self._on_reply)

    def _on_reply(self, _sample: zenoh.Sample) -> None:
        self._wake.release()

    def request(self, payload: bytes, timeout_s: float) -> bool:
        self._pub.put(payload)
        return self._wake.acquire(timeout=timeout_s)


def _pct(values: list[float], q: float) -> float:
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, round(q * (len(ordered) - 1)))]


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="hybrid-bench protocol_roundtrip", description=__doc__)
    parser.add_argument("--n", type=int, default=2000, help="round trips of each kind")
    parser.add_argument("--block", type=int, default=100, help="round trips per block")
    parser.add_argument("--warmup", type=int, default=300, help="warm-up round trips each")
    parser.add_argument("--check", action="store_true", help="exit 1 when the target is missed")
    parser.add_argument("--json", action="store_true", help="also print a JSON line")
    parser.add_argument(
        "--serve", nargs=3, metavar=("PREFIX", "CONNECT", "SIZE"), help=argparse.SUPPRESS
    )
    args = parser.parse_args(argv)
    if args.serve:
        return _serve(args.serve[0], args.serve[1], int(args.serve[2]))

    prefix = f"bench{os.getpid()}"
    port = _free_port()
    sim_id = "bench-sim"
    hello = _hello(sim_id)
    events = [_event(sim_id, seq) for seq in range(2)]
    event_bytes = events[1].encode()
    reply_size = len(Delegation.answer(events[1], "human", "bench-manager").encode())
    root = Path(__file__).resolve().parent.parent
    env = {**os.environ, "PYTHONPATH": f"{root}{os.pathsep}{os.environ.get('PYTHONPATH', '')}"}
    with open_session(TransportConfig(listen=(f"tcp/127.0.0.1:{port}",))) as session:
        child = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "benchmarks.protocol_roundtrip",
                "--serve",
                prefix,
                f"tcp/127.0.0.1:{port}",
                str(reply_size),
            ],
            cwd=root,
            env=env,
            stdout=subprocess.PIPE,
            text=True,
        )
        try:
            assert child.stdout is not None
            child.stdout.readline()  # "ready"
            bare = _BareRequester(session, prefix)
            with SimulatorLink(session, KeySpace(prefix), hello) as link:
                if not link.wait_for_manager(20.0):
                    print("responder did not come up", file=sys.stderr)
                    return 2
                seq = 0

                def proto_once() -> float:
                    nonlocal seq
                    seq += 1
                    ev = dataclasses.replace(events[1], seq=seq)
                    t0 = time.perf_counter()
                    if link.request(ev, 2.0) is None:
                        raise RuntimeError("protocol round trip timed out")
                    return time.perf_counter() - t0

                def bare_once() -> float:
                    t0 = time.perf_counter()
                    if not bare.request(event_bytes, 2.0):
                        raise RuntimeError("bare round trip timed out")
                    return time.perf_counter() - t0

                link.request(events[0], 2.0)  # the start event: the manager fetches the hello
                for _ in range(args.warmup):
                    bare_once()
                    proto_once()
                t_bare: list[float] = []
                t_proto: list[float] = []
                done = 0
                turn = 0
                while done < args.n:
                    k = min(args.block, args.n - done)
                    order = (bare_once, proto_once) if turn % 2 == 0 else (proto_once, bare_once)
                    for fn in order:
                        sink = t_bare if fn is bare_once else t_proto
                        sink.extend(fn() for _ in range(k))
                    done += k
                    turn += 1
                stats = link.stats
            session.put(f"{prefix}/bare/stop", b"")
            child.wait(10)
        finally:
            if child.poll() is None:
                child.kill()
                child.wait()

    us = 1e6
    res = {
        "n": args.n,
        "event_bytes": len(event_bytes),
        "reply_bytes": reply_size,
        "bare_p50_us": _pct(t_bare, 0.5) * us,
        "bare_p99_us": _pct(t_bare, 0.99) * us,
        "protocol_p50_us": _pct(t_proto, 0.5) * us,
        "protocol_p99_us": _pct(t_proto, 0.99) * us,
        "bare_mean_us": statistics.fmean(t_bare) * us,
        "protocol_mean_us": statistics.fmean(t_proto) * us,
    }
    res["p50_ratio"] = res["protocol_p50_us"] / res["bare_p50_us"]
    ok = res["p50_ratio"] <= TARGET_RATIO
    print(f"protocol_roundtrip: {args.n} round trips each, interleaved in blocks of {args.block}")
    print(f"  payloads: event {len(event_bytes)} B, reply {reply_size} B")
    print(f"  bare zenoh : p50 {res['bare_p50_us']:7.1f} us   p99 {res['bare_p99_us']:7.1f} us")
    print(
        f"  protocol   : p50 {res['protocol_p50_us']:7.1f} us   "
        f"p99 {res['protocol_p99_us']:7.1f} us"
    )
    print(
        f"  p50 ratio  : {res['p50_ratio']:.3f} (target <= {TARGET_RATIO}: "
        f"{'met' if ok else 'MISSED'}); accepted {stats.accepted}, timeouts {stats.timeouts}"
    )
    if args.json:
        print(json.dumps(res))
    return 1 if (args.check and not ok) else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
