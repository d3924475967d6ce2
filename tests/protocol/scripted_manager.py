"""A deliberately misbehaving manager process for the integration tests.

For every non-terminal event it first puts the bad messages named by ``--misbehave`` on the
simulator's delegation key (raw, bypassing the link), optionally sleeps ``--delay`` seconds,
then lets its ManagerLink answer properly. Exits cleanly on SIGTERM, printing its stats as JSON.
"""

from __future__ import annotations

import argparse
import json
import signal
import sys
import threading
import time
from dataclasses import asdict
from pathlib import Path

import msgpack
import zenoh

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from protocol.keys import KeySpace
from protocol.manager_link import ManagerLink
from protocol.messages import Delegation, Hello, Intervention
from protocol.transport import TransportConfig, open_session


def bad_messages(kind: str, event: Intervention, manager_id: str) -> bytes:
    good = Delegation.answer(event, "human", manager_id)
    if kind == "stale":  # a well-formed answer to another exchange
        return Delegation(
            event.sim_id, event.episode + 1000, event.seq, "human", manager_id
        ).encode()
    if kind == "garbage":
        return b"\xc1 this is not msgpack"
    if kind == "version":
        return msgpack.packb({**good.to_wire(), "protocol": 2})
    if kind == "baddriver":
        return msgpack.packb({**good.to_wire(), "driver": "nobody"})
    if kind == "notamap":
        return msgpack.packb([1, 2, 3])
    raise ValueError(kind)


def main() -> int:
    parser = argparse.ArgumentParser()
    parser.add_argument("--prefix", required=True)
    parser.add_argument("--manager-id", default="scripted")
    parser.add_argument("--misbehave", default="", help="comma-separated kinds")
    parser.add_argument("--delay", type=float, default=0.0)
    parser.add_argument("--no-reply", action="store_true", help="abstain on every event")
    TransportConfig.add_arguments(parser)
    args = parser.parse_args()
    kinds = [k for k in args.misbehave.split(",") if k]
    keys = KeySpace(args.prefix)
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    signal.signal(signal.SIGINT, lambda *_: stop.set())

    with open_session(TransportConfig.from_namespace(args)) as session:

        def handler(hello: Hello, event: Intervention) -> str | None:
            if event.terminal:
                return None
            for kind in kinds:
                session.put(
                    keys.delegation(event.sim_id),
                    bad_messages(kind, event, args.manager_id),
                    congestion_control=zenoh.CongestionControl.BLOCK,
                )
            if args.delay:
                time.sleep(args.delay)
            return None if args.no_reply else hello.drivers[0]

        with ManagerLink(session, keys, args.manager_id, handler) as link:
            print("ready", flush=True)
            while not stop.wait(0.1):
                pass
            stats = link.stats
    print(json.dumps(asdict(stats)), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
