"""Health check of a service: is its liveliness token visible through the router?

    python deploy/healthcheck.py --zenoh-config deploy/clients/observer.json5 \
        --prefix hdt --alive manager/manager-0

Exit 0 when ``{prefix}/alive/{kind}/{id}`` answers a liveliness query, 1 when it does not, 2
when no session opens (router down, credentials refused). Why liveliness rather than "the
process runs": a token is what the peers actually rely on, and it only exists once the
program's link is fully declared, so "healthy" means "ready to serve". It runs with the
observer's credentials, which the router's ACL lets query liveliness and nothing more.
"""

from __future__ import annotations

import argparse
import json
import sys

import zenoh

from protocol.transport import load_config_file


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="healthcheck", description=__doc__.split("\n\n")[0])
    ap.add_argument("--zenoh-config", default=None, help="client JSON5 config (credentials)")
    ap.add_argument("--connect", action="append", default=[], metavar="ENDPOINT")
    ap.add_argument("--prefix", default="hdt")
    ap.add_argument("--alive", required=True, metavar="KIND/ID", help="e.g. manager/manager-0")
    ap.add_argument("--timeout", type=float, default=2.0)
    args = ap.parse_args(argv)
    cfg = load_config_file(args.zenoh_config) if args.zenoh_config else zenoh.Config()
    cfg.insert_json5("mode", '"client"')
    cfg.insert_json5("scouting/multicast/enabled", "false")
    if args.connect:
        cfg.insert_json5("connect/endpoints", json.dumps(args.connect))
    key = f"{args.prefix}/alive/{args.alive}"
    try:
        session = zenoh.open(cfg)
    except Exception as exc:
        print(f"healthcheck: no session: {exc}", file=sys.stderr)
        return 2
    try:
        found = any(r.ok is not None for r in session.liveliness().get(key, timeout=args.timeout))
    finally:
        session.close()
    print(f"healthcheck: {key} {'alive' if found else 'NOT alive'}", file=sys.stderr)
    return 0 if found else 1


if __name__ == "__main__":
    sys.exit(main())
