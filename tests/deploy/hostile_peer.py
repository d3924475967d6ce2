"""A hostile peer for tests/deploy/test_deploy_hostile.py: every probe at once, as one process.

    python hostile_peer.py --connect EP --prefix P --targets sim-0,sim-1 [--zenoh-config F]

What it does, until SIGINT/SIGTERM (each probe counted; ``sent`` lines on stderr at the end):

* ``hello``: puts hellos for the targets that disagree with their layout (one obs entry);
* ``mute``: a queryable on every simulator's hello key that never answers (it keeps the
  queries open until they time out), beside the real ones;
* ``ghost``: valid events from made-up simulators;
* ``mutated``: copies of the targets' real events, heard live, put back with the observation
  changed, the outcome flipped, the seq moved ahead or left (a replay), or another run;
* ``delegation``: delegations to the targets claiming the real manager's id, for the exchange
  in flight, with the other driver, and for other runs;
* ``oversized``: 2 MB payloads on event and delegation keys;
* ``token``: liveliness tokens claiming a target's instance, and a second manager;
* ``error``: error messages naming the targets and the manager.

It holds no shared secret. Through a router it holds whatever credentials its config gives;
``--mode peer`` makes it a peer of a fabric without a router.
A refused put (the router's ACL) is silent on the sender's side: the counts are attempts.
"""

from __future__ import annotations

import argparse
import queue
import random
import signal
import sys
import threading
from collections import Counter

import msgspec
import zenoh

from protocol import PROTOCOL_VERSION, Delegation, ErrorMessage, Intervention, make_hello
from protocol.codec import decode_intervention
from protocol.transport import load_config_file

DROP = zenoh.CongestionControl.DROP  # an attacker does not wait for anyone


def say(msg: str) -> None:
    print(f"hostile_peer: {msg}", file=sys.stderr, flush=True)


def open_session(args: argparse.Namespace) -> zenoh.Session:
    cfg = load_config_file(args.zenoh_config) if args.zenoh_config else zenoh.Config()
    cfg.insert_json5("mode", f'"{args.mode}"')
    cfg.insert_json5("connect/endpoints", f'["{args.connect}"]')
    cfg.insert_json5("scouting/multicast/enabled", "false")
    cfg.insert_json5("transport/shared_memory/enabled", "false")
    return zenoh.open(cfg)


def mutations(ev: Intervention, rng: random.Random) -> list[Intervention]:
    """Valid-looking variants of a real event: what decodes, but is not what the sim sent."""
    rep = msgspec.structs.replace
    out = [
        ev,  # a replay
        rep(ev, obs=tuple(x + 1.0 for x in ev.obs)),
        rep(ev, seq=ev.seq + 1, cues=("speed",), onsets={"speed": 1}),  # a point ahead
        rep(ev, run="other0run000"),
        rep(ev, episode=ev.episode + 1, seq=0, cues=("start",), onsets={"start": 1}),
    ]
    if ev.terminal and ev.outcome in ("goal", "collision"):
        flip = "collision" if ev.outcome == "goal" else "goal"
        out.append(rep(ev, outcome=flip, cues=(flip,), onsets={flip: 1}))
    rng.shuffle(out)
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="hostile_peer")
    ap.add_argument("--connect", required=True)
    ap.add_argument("--prefix", required=True)
    ap.add_argument("--targets", required=True, help="comma list of sim ids")
    ap.add_argument("--manager-id", default="manager-0")
    ap.add_argument("--zenoh-config", default=None)
    ap.add_argument("--mode", choices=("client", "peer"), default="client")
    ap.add_argument("--rate", type=float, default=40.0, help="rounds of probes per second")
    args = ap.parse_args(argv)
    p, targets, mid = args.prefix, args.targets.split(","), args.manager_id
    stop = threading.Event()
    signal.signal(signal.SIGINT, lambda *_: stop.set())
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    rng = random.Random(11)
    sent: Counter[str] = Counter()
    lock = threading.Lock()
    held: list[zenoh.Query] = []
    session = open_session(args)

    def put(kind: str, key: str, payload: bytes) -> None:
        try:
            # Never to itself: it would hear its own mutated events and answer them again.
            session.put(
                key, payload, congestion_control=DROP, allowed_destination=zenoh.Locality.REMOTE
            )
        except zenoh.ZError:
            return
        with lock:
            sent[kind] += 1

    heard: queue.SimpleQueue[bytes] = queue.SimpleQueue()

    def answer(data: bytes) -> None:
        """The probes on one real event (on the main thread: never put from a callback)."""
        try:
            ev = decode_intervention(data)
        except Exception:
            return
        if ev.sim_id not in targets:
            return
        for fake in mutations(ev, rng):
            put("mutated", f"{p}/sim/{ev.sim_id}/event", fake.encode())
        if not ev.terminal:
            for run in (ev.run, "other0run000", None):
                d = Delegation(ev.sim_id, ev.episode, ev.seq, "human", mid, run)
                put("delegation", f"{p}/sim/{ev.sim_id}/delegation", d.encode())
                d = Delegation(ev.sim_id, ev.episode, ev.seq, "ai", mid, run)
                put("delegation", f"{p}/sim/{ev.sim_id}/delegation", d.encode())

    session.declare_subscriber(f"{p}/sim/*/event", lambda s: heard.put(s.payload.to_bytes()))
    session.declare_queryable(f"{p}/sim/*/hello", held.append)  # never answered
    tokens = [
        session.liveliness().declare_token(f"{p}/alive/sim/{t}/instance/fake0") for t in targets
    ]
    tokens.append(session.liveliness().declare_token(f"{p}/alive/manager/intruder"))
    forged_hello = {
        t: make_hello(
            t,
            team="x",
            drivers=("human", "ai"),
            tasks=("left",),
            obs_names=("a",),
            obs_units=("",),
            run="forged0run00",
        ).encode()
        for t in targets
    }
    ghost = Intervention(
        "ghost-0", 0, 1, "left", 0, 0, 0.0, ("start",), {"start": 1}, None, (0.0,), False, None
    )
    big = b"\x81" + b"\x00" * 2_000_000
    say("ready")
    n = 0
    try:
        while not stop.wait(1.0 / args.rate):
            while not heard.empty():
                answer(heard.get())
            n += 1
            t = targets[n % len(targets)]
            put("hello", f"{p}/sim/{t}/hello", forged_hello[t])
            g = msgspec.structs.replace(ghost, sim_id=f"ghost-{n % 500}", episode=n)
            put("ghost", f"{p}/sim/{g.sim_id}/event", g.encode())
            err = ErrorMessage(
                f"ghost-{n % 7}", "field", "forged", target=t, protocol=PROTOCOL_VERSION
            )
            put("error", f"{p}/sim/{t}/error", err.encode())
            put("error", f"{p}/manager/{mid}/error", err.encode())
            if n % 20 == 0:
                put("oversized", f"{p}/sim/{t}/event", big)
                put("oversized", f"{p}/sim/{t}/delegation", big)
    finally:
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
        with lock:
            say("sent " + " ".join(f"{k}={v}" for k, v in sorted(sent.items())))
        del tokens
        held.clear()
        session.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
