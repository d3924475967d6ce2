"""A Zenoh router made of the Python package: the stand-in for ``zenohd`` where it cannot run.

``zenohd`` is on no registry these machines reach, and no Docker engine runs here, so the tests
and local runs open a Python Zenoh session in router mode instead: it routes, authenticates and
applies access control like ``zenohd`` (same library, same JSON5 file).

    python deploy/router.py --config deploy/router.json5 --listen tcp/127.0.0.1:7447

It prints ``router: ready on <endpoints>`` once listening and runs until SIGINT/SIGTERM, then
closes its session (an unclosed session hangs the interpreter at exit).

Relative file paths in the config (the credentials dictionary, TLS keys and certificates) are
resolved from the config file's folder (``protocol.transport.load_config_file``; ``zenohd``
resolves them from its working directory: docker-compose sets that to ``/deploy``), so the
router starts the same from any working directory.
"""

from __future__ import annotations

import argparse
import json
import signal
import sys
import threading

import zenoh

from protocol.transport import load_config_file


def load_config(path: str | None, listen: list[str]) -> zenoh.Config:
    """The router's ``zenoh.Config``: ``path`` (if any) with ``listen`` written over it."""
    if path is None:
        cfg = zenoh.Config()
        cfg.insert_json5("scouting/multicast/enabled", "false")
        cfg.insert_json5("transport/shared_memory/enabled", "false")
    else:
        cfg = load_config_file(path)
    cfg.insert_json5("mode", '"router"')
    if listen:
        cfg.insert_json5("listen/endpoints", json.dumps(listen))
    return cfg


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="router", description=__doc__.split("\n\n")[0])
    ap.add_argument(
        "--config", default=None, help="Zenoh JSON5 router config (deploy/router.json5)"
    )
    ap.add_argument(
        "--listen",
        action="append",
        default=[],
        metavar="ENDPOINT",
        help="endpoint to listen on, written over the config's (repeatable)",
    )
    args = ap.parse_args(argv)
    stop = threading.Event()
    signal.signal(signal.SIGINT, lambda *_: stop.set())
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    zenoh.try_init_log_from_env()
    try:
        session = zenoh.open(load_config(args.config, args.listen))
    except Exception as exc:  # a bad config or a port in use: say so, exit non-zero
        print(f"router: cannot start: {exc}", file=sys.stderr, flush=True)
        return 2
    try:
        endpoints = args.listen or json.loads(session.config.get_json("listen/endpoints") or "[]")
        print(f"router: ready on {endpoints} (zid {session.zid()})", file=sys.stderr, flush=True)
        while not stop.wait(0.2):  # a timed wait: a signal must end it promptly
            pass
    finally:
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
        session.close()
    print("router: stopped", file=sys.stderr, flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
