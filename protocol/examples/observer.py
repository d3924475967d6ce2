"""A passive observer: every event and delegation under a prefix, as JSON lines, live.

    python -m protocol.examples.observer --prefix hdt --connect tcp/127.0.0.1:7447 \
        [--out log.jsonl] [--episodes]

It subscribes to every simulator's events and delegations, declares no liveliness token and
never answers: to simulators and managers it does not exist (README.md, "Keys"). Each message
becomes one line, ``{"key", "received_s", "message"}`` with the message as its wire map; one
that does not decode becomes ``{"key", "received_s", "error"}``, logged rather than dropped.
With ``--episodes`` it prints instead one line per finished episode: simulator, episode, seed,
task, outcome, how many delegations it heard and which drivers they named. Ctrl-C or SIGTERM stops it
cleanly (the session closed, so the process never hangs at exit).

Written with the ``protocol`` package alone, like ``minimal_manager``: a logger or dashboard
needs nothing of the simulator.
"""

from __future__ import annotations

import argparse
import json
import signal
import sys
import threading
import time
from collections import Counter
from typing import IO

import zenoh

from protocol.codec import decode
from protocol.errors import ProtocolError
from protocol.keys import KeySpace
from protocol.messages import Delegation, Intervention
from protocol.transport import TransportConfig, open_session


class EpisodeTally:
    """Folds the decisions seen into one summary per episode, printed when it ends."""

    def __init__(self, out: IO[str]) -> None:
        self.out = out
        self.drivers: dict[tuple[str, int], Counter[str]] = {}

    def event(self, ev: Intervention) -> None:
        key = (ev.sim_id, ev.episode)
        if not ev.terminal:
            self.drivers.setdefault(key, Counter())
            return
        named = self.drivers.pop(key, Counter())
        summary = {
            "sim_id": ev.sim_id,
            "episode": ev.episode,
            "seed": ev.seed,
            "task": ev.task,
            "outcome": ev.outcome,
            "decisions": sum(named.values()),
            "drivers": dict(named),
        }
        print(json.dumps(summary), file=self.out, flush=True)

    def delegation(self, sim_id: str, episode: int, driver: str) -> None:
        self.drivers.setdefault((sim_id, episode), Counter())[driver] += 1


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--prefix", default="hdt", help="key prefix (default hdt)")
    parser.add_argument(
        "--out", default=None, help="append the lines to this file (default: stdout)"
    )
    parser.add_argument("--episodes", action="store_true", help="one line per finished episode")
    TransportConfig.add_arguments(parser)
    args = parser.parse_args(argv)
    try:
        keys = KeySpace(args.prefix)
        transport = TransportConfig.from_namespace(args)
    except ValueError as exc:
        print(f"observer: {exc}", file=sys.stderr)
        return 2

    stop = threading.Event()
    for signum in (signal.SIGINT, signal.SIGTERM):
        signal.signal(signum, lambda *_: stop.set())
    out = open(args.out, "a", encoding="utf-8") if args.out else sys.stdout  # noqa: SIM115
    tally = EpisodeTally(out)
    lock = threading.Lock()  # the two subscribers' callbacks run on different threads

    def on_sample(sample: zenoh.Sample) -> None:
        line: dict[str, object] = {"key": str(sample.key_expr), "received_s": time.time()}
        try:
            msg = decode(sample.payload.to_bytes())
        except ProtocolError as exc:
            line["error"] = str(exc)
            msg = None
        with lock:
            if not args.episodes:
                if msg is not None:
                    line["message"] = msg.to_wire()
                print(json.dumps(line, default=list), file=out, flush=True)
            elif isinstance(msg, Intervention):
                tally.event(msg)
            elif isinstance(msg, Delegation):
                tally.delegation(msg.sim_id, msg.episode, msg.driver)

    try:
        with open_session(transport) as session:
            session.declare_subscriber(keys.all_events, on_sample)
            session.declare_subscriber(keys.all_delegations, on_sample)
            print(
                f"observer: listening on {keys.all_events} and {keys.all_delegations}",
                file=sys.stderr,
                flush=True,
            )
            while not stop.wait(0.2):  # timed wait: the signal handler only sets the flag
                pass
    finally:
        if out is not sys.stdout:
            out.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
