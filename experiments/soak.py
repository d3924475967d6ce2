"""Soak: many episodes with a random manager over Zenoh, then an exact reconciliation.

    python -m experiments.soak                       # 10,000 episodes, 2 simulators (~6 min)
    python -m experiments.soak --episodes 300        # the CI size

The deployment topology runs as local processes (router stand-in with user/password and ACL,
one ``manager-agent --manager random``, N ``sim-server``, all clients). Afterwards the counts
must agree *exactly* between the simulators' results files, the simulators' link counters and
the manager's counters: every event published was heard once, every request was answered
once and accepted, every episode ended on both sides (nothing lost, nothing doubled). RSS of
the manager, the simulators and the router is sampled during the run: the figure of merit is
its growth between the end of the warm-up and the end of the run.
"""

from __future__ import annotations

import json
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from experiments.processes import count_episodes
from experiments.topology import Stack, manager_summary, parse_stats, rss_kib
from protocol.program import ProgramParser, positive

TASKS = "left,right"


@dataclass
class SoakReport:
    """What a soak measured; ``mismatches`` is empty when everything reconciles."""

    episodes: int
    sims: int
    seconds: float
    counts: dict[str, int]
    mismatches: list[str]
    #: process name -> (RSS KiB after the warm-up, RSS KiB at the end of the run)
    rss_kib: dict[str, tuple[int, int]] = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        return not self.mismatches

    def rss_growth_kib(self) -> dict[str, int]:
        return {name: end - start for name, (start, end) in self.rss_kib.items()}


def reconcile(
    results: list[Path], sim_stats: list[dict[str, Any]], mgr: dict[str, Any]
) -> tuple[dict[str, int], list[str]]:
    """Compare every count that must be equal; returns (the counts, the mismatches)."""
    episodes = []
    for path in results:
        for line in path.read_text(encoding="utf-8").splitlines():
            rec = json.loads(line)
            if rec["type"] == "episode":
                episodes.append(rec)
    link = mgr["link"]
    c = {
        "episodes (results files)": len(episodes),
        "episodes aborted (results)": sum(e["outcome"] == "aborted" for e in episodes),
        "events (results: points)": sum(e["points"] for e in episodes),
        "decisions (results)": sum(len(e["decisions"]) for e in episodes),
        "events published (sims)": sum(s["events_published"] for s in sim_stats),
        "requests (sims)": sum(s["requests"] for s in sim_stats),
        "accepted (sims)": sum(s["accepted"] for s in sim_stats),
        "events heard (manager)": link["events"],
        "terminal events (manager)": link["terminal_events"],
        "replies (manager)": link["replies"],
        "decisions (manager)": mgr["decisions"],
        "episodes ended (manager)": mgr["ended"],
        "goals (results)": sum(e["outcome"] == "goal" for e in episodes),
        "goals (manager)": mgr["goals"],
    }
    bad: list[str] = []

    def same(*names: str) -> None:
        values = {n: c[n] for n in names}
        if len(set(values.values())) != 1:
            bad.append(f"differ: {values}")

    same("episodes (results files)", "terminal events (manager)", "episodes ended (manager)")
    same("events (results: points)", "events published (sims)", "events heard (manager)")
    same(
        "decisions (results)",
        "requests (sims)",
        "accepted (sims)",
        "replies (manager)",
        "decisions (manager)",
    )
    same("goals (results)", "goals (manager)")
    for name in ("timeouts", "no_manager", "duplicates", "late", "stale", "foreign", "rejected"):
        total = sum(s[name] for s in sim_stats)
        c[f"{name} (sims)"] = total
        if total:
            bad.append(f"simulators counted {total} {name}")
    for name in ("rejected", "no_hello", "handler_errors", "abstained"):
        c[f"{name} (manager)"] = link[name]
        if link[name]:
            bad.append(f"manager counted {link[name]} {name}")
    c["dropped (manager)"] = mgr["dropped"]
    if mgr["dropped"] or c["episodes aborted (results)"]:
        bad.append(f"{mgr['dropped']} dropped, {c['episodes aborted (results)']} aborted")
    return c, bad


def run_soak(
    episodes: int, sims: int, log_dir: Path, *, acl: bool = True, warmup: float = 0.1
) -> SoakReport:
    """Run ``episodes`` split over ``sims`` simulators and reconcile; always stops everything."""
    n_tasks = len(TASKS.split(","))
    if episodes % (n_tasks * sims):
        raise ValueError(f"episodes must be a multiple of {n_tasks * sims} (tasks x simulators)")
    per_sim = episodes // (n_tasks * sims)
    results = [log_dir / f"sim-{i}.jsonl" for i in range(sims)]
    for path in results:
        path.unlink(missing_ok=True)
    samples: list[tuple[int, dict[str, int]]] = []
    with Stack(log_dir, acl=acl) as stack:
        router = stack.router()
        mgr = stack.manager("random", "--seed", "0")
        procs = [
            stack.sim(
                f"sim-{i}",
                "--reply-timeout",
                "10",
                seeds=f"{i * per_sim}:{(i + 1) * per_sim}",
                tasks=TASKS,
                results=results[i],
            )
            for i in range(sims)
        ]
        watched = {"router": router, "manager": mgr} | {p.name: p for p in procs}
        t0 = time.monotonic()
        while any(p.running() for p in procs):
            done = sum(count_episodes(r) for r in results)
            rss = {name: rss_kib(p.pid) for name, p in watched.items()}
            if all(rss.values()):  # every process still alive: a comparable sample
                samples.append((done, rss))
            time.sleep(0.5)
        seconds = time.monotonic() - t0
        codes = [p.popen.wait() for p in procs]
        mgr.stop()
        sim_stats = [parse_stats(p.err(), "SimulatorStats") for p in procs]
        summary = manager_summary(mgr.err())
    counts, bad = reconcile(results, sim_stats, summary)
    if any(codes):
        bad.append(f"simulator exit codes {codes}")
    if counts["episodes (results files)"] != episodes:
        bad.append(f"{counts['episodes (results files)']} episodes recorded, {episodes} planned")
    rss: dict[str, tuple[int, int]] = {}
    warm = [s for s in samples if s[0] >= warmup * episodes]
    if warm:
        first, last = warm[0][1], samples[-1][1]
        rss = {name: (first[name], last[name]) for name in first}
    return SoakReport(episodes, sims, seconds, counts, bad, rss)


def main(argv: list[str] | None = None) -> int:
    ap = ProgramParser(prog="soak", description=__doc__.split("\n\n")[0])
    ap.add_argument("--episodes", type=positive(int), default=10_000)
    ap.add_argument("--sims", type=positive(int), default=2)
    ap.add_argument("--no-acl", action="store_true", help="an open router, no credentials")
    ap.add_argument(
        "--logs", default=None, help="folder for logs and results (default: a temp dir)"
    )
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="soak") as tmp:
        log_dir = Path(args.logs or tmp)
        rep = run_soak(args.episodes, args.sims, log_dir, acl=not args.no_acl)
    print(
        f"soak: {rep.episodes} episodes, {rep.sims} simulators, {rep.seconds:.1f} s "
        f"({rep.episodes / rep.seconds:.1f} episodes/s)"
    )
    for name, value in rep.counts.items():
        print(f"  {name:32s} {value}")
    for name, (start, end) in rep.rss_kib.items():
        print(
            f"  RSS {name:10s} {start / 1024:7.1f} MiB -> {end / 1024:7.1f} MiB "
            f"({(end - start) / 1024:+.1f})"
        )
    if rep.ok:
        print("soak: every count reconciles exactly")
        return 0
    print("soak: MISMATCH\n  " + "\n  ".join(rep.mismatches))
    return 1


if __name__ == "__main__":
    sys.exit(main())
