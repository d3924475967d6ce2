"""What the protocol layer costs on top of bare Zenoh, for one decision round trip.

    hybrid-bench protocol_roundtrip [--n 2000] [--block 100] [--warmup 300] [--check] [--json]

Two processes on loopback (this one, the requester, and a responder it starts with
``subprocess``; never a fork of a process with an open session). In the same run, interleaved
in blocks (the order rotates each block) so that machine noise hits every kind alike:

(a) ``bare`` (``benchmarks.bare``): an intervention-sized payload and a delegation-sized
    reply over the protocol's keys and Zenoh calls, with the same timed lock wait as
    ``SimulatorLink.request``. Each side reads what it receives as the protocol's links do
    (the responder the sample's key, which says which simulator sent the event, and both
    the payload's bytes); nothing is encoded, validated or matched.
(b) ``protocol``: ``SimulatorLink.request`` <-> ``ManagerLink`` with a handler that returns
    ``drivers[0]`` (encode, bounded decode, validation and matching on both sides).
(c) ``msgpack``, for reference: like (a), but each side msgpack-encodes what it sends and
    decodes what it receives, with no validation and no link logic: the floor of any
    msgpack-over-Zenoh protocol written in Python.
(d) ``bare-noread``, for reference: (a) without reading anything it receives (the responder
    answers a fixed key): the reference of the project's earlier measurements.

Prints p50/p99 of each and the ratio of the p50s to bare; the target is protocol/bare <= 1.25
(protocol/bare-noread is printed beside it).
``--check`` makes a missed target the exit status (1).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time
from collections.abc import Callable
from pathlib import Path

import msgpack

from benchmarks import quantile
from benchmarks.bare import (
    SIM_ID,
    BareRequester,
    declare_echo,
    responder_process,
    serve_until_stopped,
)
from experiments.processes import free_port
from protocol.keys import KeySpace
from protocol.manager_link import ManagerLink
from protocol.messages import Delegation, Hello, Intervention, make_hello
from protocol.program import ProgramParser, positive
from protocol.simulator_link import SimulatorLink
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
        terminal=False,
        outcome=None,
    )


# --- the responder process -------------------------------------------------------------------


def _raw_answer(data: bytes) -> bytes:
    """The msgpack arm's responder: unpack the event, pack a delegation (no validation)."""
    m = msgpack.unpackb(data)
    return msgpack.packb(
        {
            "protocol": 1,
            "type": "delegation",
            "sim_id": m["sim_id"],
            "episode": m["episode"],
            "seq": m["seq"],
            "driver": "human",
            "manager_id": "bench-manager",
        }
    )


def _serve(prefix: str, connect: str, reply_size: int) -> int:
    with open_session(TransportConfig(connect=(connect,))) as session:
        declare_echo(session, KeySpace(f"{prefix}/bare"), b"r" * reply_size)
        declare_echo(session, KeySpace(f"{prefix}/noread"), b"r" * reply_size, reads=False)
        declare_echo(session, KeySpace(f"{prefix}/raw"), _raw_answer)
        with ManagerLink(session, KeySpace(prefix), "bench-manager", lambda h, _e: h.drivers[0]):
            serve_until_stopped(session, f"{prefix}/stop", limit_s=600)
    return 0


# --- the requester ---------------------------------------------------------------------------


def main(argv: list[str]) -> int:
    parser = ProgramParser(prog="hybrid-bench protocol_roundtrip", description=__doc__)
    parser.add_argument("--n", type=positive(int), default=2000, help="round trips of each kind")
    parser.add_argument("--block", type=positive(int), default=100, help="round trips per block")
    parser.add_argument(
        "--warmup", type=positive(int), default=300, help="warm-up round trips each"
    )
    parser.add_argument("--check", action="store_true", help="exit 1 when the target is missed")
    parser.add_argument("--json", action="store_true", help="also print a JSON line")
    parser.add_argument(
        "--serve", nargs=3, metavar=("PREFIX", "CONNECT", "SIZE"), help=argparse.SUPPRESS
    )
    args = parser.parse_args(argv)
    if args.serve:
        return _serve(args.serve[0], args.serve[1], int(args.serve[2]))

    prefix = f"bench{os.getpid()}"
    port = free_port()
    sim_id = SIM_ID
    hello = _hello(sim_id)
    template = _event(sim_id, 1)
    event_bytes = template.encode()
    event_wire = template.to_wire()
    reply_size = len(Delegation.answer(template, "human", "bench-manager").encode())
    root = Path(__file__).resolve().parent.parent
    env = {**os.environ, "PYTHONPATH": f"{root}{os.pathsep}{os.environ.get('PYTHONPATH', '')}"}
    cmd = [sys.executable, "-m", "benchmarks.protocol_roundtrip", "--serve", prefix]
    cmd += [f"tcp/127.0.0.1:{port}", str(reply_size)]
    names = ("bare", "msgpack", "protocol", "bare-noread")
    samples: dict[str, list[float]] = {name: [] for name in names}
    with (
        open_session(TransportConfig(listen=(f"tcp/127.0.0.1:{port}",))) as session,
        responder_process(cmd, session, f"{prefix}/stop", root, env),
    ):
        bare = BareRequester(session, KeySpace(f"{prefix}/bare"))
        noread = BareRequester(session, KeySpace(f"{prefix}/noread"), reads=False)
        raw = BareRequester(session, KeySpace(f"{prefix}/raw"), read=msgpack.unpackb)
        with SimulatorLink(session, KeySpace(prefix), hello) as link:
            if not link.wait_for_manager(20.0):
                print("responder did not come up", file=sys.stderr)
                return 2
            seq = 0

            def protocol_once() -> float:
                nonlocal seq
                seq += 1
                event = template.replace(seq=seq)  # built outside the timing
                t0 = time.perf_counter()
                if link.request(event, 2.0) is None:
                    raise RuntimeError("protocol round trip timed out")
                return time.perf_counter() - t0

            def bare_arm(requester: BareRequester) -> Callable[[], float]:
                def once() -> float:
                    t0 = time.perf_counter()
                    if not requester.request(event_bytes, 2.0):
                        raise RuntimeError("bare round trip timed out")
                    return time.perf_counter() - t0

                return once

            def msgpack_once() -> float:
                t0 = time.perf_counter()
                if not raw.request(msgpack.packb(event_wire), 2.0):
                    raise RuntimeError("msgpack round trip timed out")
                return time.perf_counter() - t0

            kinds: list[tuple[str, Callable[[], float]]] = [
                ("bare", bare_arm(bare)),
                ("protocol", protocol_once),
                ("msgpack", msgpack_once),
                ("bare-noread", bare_arm(noread)),
            ]
            link.request(_event(sim_id, 0), 2.0)  # the start event: the hello is fetched
            for _ in range(args.warmup):
                for _name, once in kinds:
                    once()
            done = 0
            while done < args.n:
                k = min(args.block, args.n - done)
                for name, once in kinds:
                    samples[name].extend(once() for _ in range(k))
                kinds.append(kinds.pop(0))  # rotate: nobody always runs first
                done += k
            stats = link.stats

    us = 1e6
    res: dict[str, float | int] = {
        "n": args.n,
        "event_bytes": len(event_bytes),
        "reply_bytes": reply_size,
    }
    for name, values in samples.items():
        res[f"{name}_p50_us"] = quantile(values, 0.5) * us
        res[f"{name}_p99_us"] = quantile(values, 0.99) * us
        res[f"{name}_mean_us"] = statistics.fmean(values) * us
    bare_p50 = float(res["bare_p50_us"])
    res["p50_ratio"] = float(res["protocol_p50_us"]) / bare_p50
    res["msgpack_p50_ratio"] = float(res["msgpack_p50_us"]) / bare_p50
    res["p50_ratio_to_noread"] = float(res["protocol_p50_us"]) / float(res["bare-noread_p50_us"])
    ok = res["p50_ratio"] <= TARGET_RATIO
    print(
        f"protocol_roundtrip: {args.n} round trips of each kind, interleaved in blocks of {args.block}"
    )
    print(f"  payloads: event {len(event_bytes)} B, reply {reply_size} B")
    for name in names:
        ratio = float(res[f"{name}_p50_us"]) / bare_p50
        print(
            f"  {name:11s}: p50 {res[f'{name}_p50_us']:7.1f} us   p99 {res[f'{name}_p99_us']:7.1f} us"
            f"   p50/bare {ratio:.3f}"
        )
    print(
        f"  target protocol/bare <= {TARGET_RATIO}: {'met' if ok else 'MISSED'} "
        f"({res['p50_ratio']:.3f}; protocol/bare-noread {res['p50_ratio_to_noread']:.3f}); "
        f"requests accepted {stats.accepted}, timeouts {stats.timeouts}"
    )
    if args.json:
        print(json.dumps(res))
    return 1 if (args.check and not ok) else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
