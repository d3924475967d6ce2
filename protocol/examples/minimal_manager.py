"""A complete manager in ~100 lines, using nothing but the ``protocol`` package.

    python -m protocol.examples.minimal_manager --prefix hdt --connect tcp/127.0.0.1:7447 \
        --policy random --seed 0

It answers every non-terminal event of every simulator under the prefix, choosing a driver
from that simulator's hello (``first``: always ``drivers[0]``; ``random``: uniformly, with a
per-simulator generator seeded from ``--seed`` and the sim id, so a run is reproducible). It
keeps a tiny per-episode tally from the events' cue onsets, forgets a simulator when its
liveliness token vanishes, and exits cleanly on Ctrl-C or SIGTERM (session closed, so the
process never hangs at exit). Its last line is a JSON summary of the link's counters.
"""

from __future__ import annotations

import argparse
import json
import os
import random
import signal
import sys
import threading
import zlib
from dataclasses import asdict

# Submodule imports: each names where its piece of the contract lives.
from protocol.keys import KeySpace
from protocol.manager_link import ManagerLink
from protocol.messages import Hello, Intervention
from protocol.transport import TransportConfig, open_session


class MinimalPolicy:
    """Chooses a driver; also counts decisions and cue onsets per episode, as a manager would."""

    def __init__(self, policy: str, seed: int) -> None:
        self.policy = policy
        self.seed = seed
        self.rngs: dict[str, random.Random] = {}
        self.onsets: dict[tuple[str, int], dict[str, int]] = {}
        self.episodes_done = 0

    def __call__(self, hello: Hello, event: Intervention) -> str | None:
        tally = self.onsets.setdefault((event.sim_id, event.episode), {})
        for cue, n in event.onsets.items():
            tally[cue] = tally.get(cue, 0) + n
        if event.terminal:
            self.onsets.pop((event.sim_id, event.episode), None)
            self.episodes_done += 1
            return None
        if self.policy == "first":
            return hello.drivers[0]
        rng = self.rngs.get(hello.sim_id)
        if rng is None:
            # A stable per-simulator stream: the same seed gives the same choices per sim.
            rng = random.Random(self.seed * 1_000_003 + zlib.crc32(hello.sim_id.encode()))
            self.rngs[hello.sim_id] = rng
        return rng.choice(hello.drivers)

    def sim_lost(self, sim_id: str) -> None:
        """Drop the half episodes of a simulator that vanished."""
        for key in [k for k in self.onsets if k[0] == sim_id]:
            del self.onsets[key]
        self.rngs.pop(sim_id, None)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--prefix", default="hdt", help="key prefix (default hdt)")
    parser.add_argument("--manager-id", default=None, help="default: minimal-<pid>")
    parser.add_argument("--policy", choices=("first", "random"), default="first")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--sim", default="*", help="serve one sim id only (default: all)")
    TransportConfig.add_arguments(parser)
    args = parser.parse_args(argv)
    manager_id = args.manager_id or f"minimal-{os.getpid()}"

    stop = threading.Event()
    for signum in (signal.SIGINT, signal.SIGTERM):
        signal.signal(signum, lambda *_: stop.set())

    policy = MinimalPolicy(args.policy, args.seed)
    transport = TransportConfig.from_namespace(args)
    with (
        open_session(transport) as session,
        ManagerLink(
            session,
            KeySpace(args.prefix),
            manager_id,
            policy,
            args.sim,
            on_sim_lost=policy.sim_lost,
            signer=transport.signer(),  # --auth-key-file: sign and check every message
        ) as link,
    ):
        print(f"{manager_id}: ready on prefix {args.prefix!r}", flush=True)
        while not stop.wait(0.2):  # timed wait: the signal handler only sets the flag
            pass
        stats = link.stats
    summary = {"manager_id": manager_id, "episodes_done": policy.episodes_done, **asdict(stats)}
    print(json.dumps(summary), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
