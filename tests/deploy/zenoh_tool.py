"""A third process for the deployment tests: it sends what no correct program would.

    python zenoh_tool.py forge   --sim-id sim-0 --as-manager manager-0 --driver ai  [common]
    python zenoh_tool.py publish --key K --count N                                   [common]
    python zenoh_tool.py garbage --sim-id sim-3 --manager-id manager-0 --rate 500    [common]
    common: --zenoh-config FILE --connect ENDPOINT --prefix P

``forge`` hears a simulator's events and answers each with a delegation claiming to come from
``--as-manager`` (what an intruder with stolen keys, but not the manager's credentials, would
try). ``publish`` puts a valid intervention event on a key. ``garbage`` floods the simulator's
and the manager's keys with random bytes and mutated valid messages. Each prints ``ready``
once declared and, on SIGINT/SIGTERM (or when done), ``sent N``. A separate process on
purpose: the tests must show the programs survive a real peer, not a call in their process.
"""

from __future__ import annotations

import argparse
import json
import random
import signal
import sys
import threading
import time

import zenoh

from experiments.fuzz import VALID, _event
from protocol.codec import decode_intervention
from protocol.messages import Delegation


def say(msg: str) -> None:
    print(f"zenoh_tool: {msg}", file=sys.stderr, flush=True)


def open_client(args: argparse.Namespace) -> zenoh.Session:
    cfg = zenoh.Config.from_file(args.zenoh_config) if args.zenoh_config else zenoh.Config()
    cfg.insert_json5("mode", '"client"')
    cfg.insert_json5("connect/endpoints", json.dumps([args.connect]))
    cfg.insert_json5("scouting/multicast/enabled", "false")
    cfg.insert_json5("transport/shared_memory/enabled", "false")
    return zenoh.open(cfg)


def garbage(rng: random.Random) -> bytes:
    """Random bytes, or a valid message with a few bytes flipped, cut or inserted."""
    if rng.random() < 0.3:
        return rng.randbytes(rng.randint(0, 600))
    data = bytearray(rng.choice(VALID))
    for _ in range(rng.randint(1, 4)):
        pos = rng.randrange(len(data)) if data else 0
        op = rng.random()
        if op < 0.5 and data:
            data[pos] ^= 1 << rng.randrange(8)
        elif op < 0.7:
            del data[pos:]
        else:
            data[pos:pos] = rng.randbytes(rng.randint(1, 8))
    return bytes(data)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="zenoh_tool")
    ap.add_argument("action", choices=("forge", "publish", "garbage"))
    ap.add_argument("--zenoh-config", default=None)
    ap.add_argument("--connect", required=True)
    ap.add_argument("--prefix", required=True)
    ap.add_argument("--sim-id", default="sim-0")
    ap.add_argument("--as-manager", default="manager-0")
    ap.add_argument("--manager-id", default="manager-0")
    ap.add_argument("--driver", default="ai")
    ap.add_argument("--key", default=None)
    ap.add_argument("--count", type=int, default=20)
    ap.add_argument("--rate", type=float, default=500.0, help="garbage messages per second")
    args = ap.parse_args(argv)
    stop = threading.Event()
    signal.signal(signal.SIGINT, lambda *_: stop.set())
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    sent = 0
    session = open_client(args)
    try:
        if args.action == "forge":
            key = f"{args.prefix}/sim/{args.sim_id}/delegation"
            pub = session.declare_publisher(key, congestion_control=zenoh.CongestionControl.BLOCK)

            def on_event(sample: zenoh.Sample) -> None:
                nonlocal sent
                try:
                    ev = decode_intervention(sample.payload.to_bytes())
                except Exception:
                    return
                if not ev.terminal:
                    d = Delegation(ev.sim_id, ev.episode, ev.seq, args.driver, args.as_manager)
                    pub.put(d.encode())
                    sent += 1

            session.declare_subscriber(f"{args.prefix}/sim/{args.sim_id}/event", on_event)
            say("ready")
            while not stop.wait(0.05):
                pass
        elif args.action == "publish":
            say("ready")
            payload = _event(1).encode()
            for _ in range(args.count):
                session.put(args.key, payload, congestion_control=zenoh.CongestionControl.BLOCK)
                sent += 1
                time.sleep(0.01)
        else:
            rng = random.Random(7)
            p, s, m = args.prefix, args.sim_id, args.manager_id
            keys = [
                f"{p}/sim/{s}/event",
                f"{p}/sim/{s}/delegation",
                f"{p}/sim/{s}/hello",
                f"{p}/sim/{s}/error",
                f"{p}/manager/{m}/error",
            ]
            say("ready")
            period = 1.0 / args.rate
            while not stop.is_set():
                session.put(rng.choice(keys), garbage(rng))
                sent += 1
                time.sleep(period)
    finally:
        say(f"sent {sent}")
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
        session.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
