"""Scale: episodes/s of N simulators against one manager through one router.

    hybrid-bench scale [--sims 1,2,4] [--episodes-per-sim 90] [--manager random] [--no-acl]
                       [--json]

For each N the deployment topology runs as local processes (``deploy/router.py`` with the
ACL config, one ``manager-agent``, N ``sim-server`` in client mode, each its own seeds). The
rate is measured between the first episode line written by any simulator and the moment the
last simulator exits, so process start-up (imports, Box2D, session opening) is left out: it
is the steady rate at which the manager serves N simulators at once. Every run is also
reconciled exactly (experiments.soak.reconcile), so a fast run that lost messages fails.

What limits it on a small machine: every simulator, the manager and the router are separate
processes, so beyond the core count they share CPU; the manager serves events one at a time
(ManagerLink dispatch lock), so it saturates first when decisions are expensive.
"""

from __future__ import annotations

import json
import sys
import tempfile
import time
from pathlib import Path

from experiments.processes import count_episodes
from experiments.soak import reconcile
from experiments.topology import Stack, manager_summary, parse_stats
from protocol.program import ProgramParser, positive

TASKS = "left,right,straight"


def run_once(
    n: int, per_sim: int, manager: str, acl: bool, log_dir: Path, batch: bool = False
) -> dict[str, object]:
    """One measurement with ``n`` simulators of ``per_sim`` episodes each."""
    seeds_per_sim = per_sim // len(TASKS.split(","))
    results = [log_dir / f"n{n}-sim-{i}.jsonl" for i in range(n)]
    with Stack(log_dir / f"n{n}", acl=acl) as stack:
        stack.router()
        mgr = stack.manager(manager, "--seed", "0", *(["--batch"] if batch else []))
        sims = [
            stack.sim(
                f"sim-{i}",
                "--reply-timeout",
                "10",
                seeds=f"{1000 + i * seeds_per_sim}:{1000 + (i + 1) * seeds_per_sim}",
                tasks=TASKS,
                results=results[i],
            )
            for i in range(n)
        ]
        first = None
        while any(s.running() for s in sims):
            if first is None and any(count_episodes(r) for r in results):
                first = (time.monotonic(), sum(count_episodes(r) for r in results))
            time.sleep(0.01)
        end = time.monotonic()
        codes = [s.popen.wait() for s in sims]
        mgr.stop()
        counts, bad = reconcile(
            results,
            [parse_stats(s.err(), "SimulatorStats") for s in sims],
            manager_summary(mgr.err()),
        )
    total = counts["episodes (results files)"]
    if first is None:
        raise RuntimeError(f"N={n}: no episode was recorded (exit codes {codes})")
    t0, done0 = first
    rate = (total - done0) / (end - t0) if end > t0 else float("nan")
    return {
        "sims": n,
        "episodes": total,
        "decisions": counts["decisions (manager)"],
        "seconds": round(end - t0, 3),
        "episodes_per_s": round(rate, 2),
        "decisions_per_s": round(rate * counts["decisions (manager)"] / max(total, 1), 1),
        "reconciled": not bad and not any(codes),
        "mismatches": bad,
    }


def main(argv: list[str] | None = None) -> int:
    ap = ProgramParser(prog="hybrid-bench scale", description=__doc__)
    ap.add_argument("--sims", default="1,2,4", help="comma list of simulator counts")
    ap.add_argument(
        "--episodes-per-sim", type=positive(int), default=90, help="a multiple of 3 (tasks)"
    )
    ap.add_argument("--manager", default="random", help="the manager-agent's --manager")
    ap.add_argument("--no-acl", action="store_true", help="an open router, no credentials")
    ap.add_argument("--json", action="store_true", help="print the rows as JSON")
    ap.add_argument("--batch", action="store_true", help="the manager decides in batches")
    args = ap.parse_args(argv)
    rows = []
    with tempfile.TemporaryDirectory(prefix="scale") as tmp:
        for n in (int(x) for x in args.sims.split(",")):
            rows.append(
                run_once(
                    n, args.episodes_per_sim, args.manager, not args.no_acl, Path(tmp), args.batch
                )
            )
            if not args.json:
                r = rows[-1]
                print(
                    f"N={r['sims']}: {r['episodes_per_s']:7.2f} episodes/s, "
                    f"{r['decisions_per_s']:7.1f} decisions/s ({r['episodes']} episodes in "
                    f"{r['seconds']} s, reconciled={r['reconciled']})",
                    flush=True,
                )
    if args.json:
        print(json.dumps(rows, indent=2))
    return 0 if all(r["reconciled"] for r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
