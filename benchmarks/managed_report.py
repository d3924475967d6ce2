"""The figures of ``hybrid-bench managed_episodes``: what each kind of pass summed, the report
(rates, round trips and their ratios, the targets) and how it is printed."""

from __future__ import annotations

import statistics
import threading
from dataclasses import dataclass, field
from typing import Any

from benchmarks import quantile
from benchmarks.managed_links import Played

TARGET_RATIO = 1.5
TARGET_CONCURRENT = 1.0  # remote episodes/s with concurrent episodes / in-process


@dataclass
class Totals:
    """One mode's sums over every timed pass."""

    seconds: float = 0.0
    cpu_s: float = 0.0  # the simulator process's CPU time (all its threads)
    main_s: float = 0.0  # the CPU time of its run loop's thread
    #: the time that thread slept (blocked in a wait, waiting for the GIL, parked in a put):
    #: wall minus on-CPU minus waiting for a CPU (``run_queue_s``); 0 where not measured
    asleep_s: float = 0.0
    episodes: int = 0
    decisions: int = 0
    steps: int = 0
    remote_s: list[float] = field(default_factory=list)
    bare_s: list[float] = field(default_factory=list)
    protocol_s: list[float] = field(default_factory=list)
    wait_s: list[float] = field(default_factory=list)
    played: list[list[Played]] = field(default_factory=list)
    passes_s: list[float] = field(default_factory=list)  # each pass's seconds
    link: Any = None  # the concurrent arms' SimulatorStats

    def add(self, seconds: float, played: list[Played]) -> None:
        self.seconds += seconds
        self.passes_s.append(seconds)
        self.episodes += len(played)
        self.decisions += sum(len(p.decisions) for p in played)
        self.steps += sum(p.steps for p in played)
        self.played.append(played)


def run_queue_s() -> float | None:
    """How long this thread has waited for a CPU while runnable (Linux schedstat), or None.

    What other processes' load adds to a run's wall clock: without it, the run loop's thread
    is on a CPU (``thread_time``) or asleep, and on cores of its own its wall clock would be
    the sum of the two (the "own cores" figures of the report)."""
    try:
        with open(f"/proc/self/task/{threading.get_native_id()}/schedstat") as f:
            return int(f.read().split()[1]) / 1e9
    except (OSError, ValueError, IndexError):
        return None


def report(
    modes: dict[str, Totals],
    link_stats: Any,
    sizes: tuple[int, int],
    *,
    team: str,
    episodes_per_pass: int,
    rounds: int,
    ks: list[int],
) -> dict[str, Any]:
    """The figures of one run: per arm, the rates, the round trips and their ratios."""
    event_size, reply_size = sizes
    # The same episodes in every pass; K > 1 finishes them in another order (the same in
    # every pass of one K).
    reference = sorted(modes["inproc"].played[0])
    identical = all(
        sorted(p) == reference and p == t.played[0] for t in modes.values() for p in t.played
    )
    us = 1e6
    paired = modes["paired"]
    res: dict[str, Any] = {
        "team": team,
        "episodes_per_pass": episodes_per_pass,
        "rounds": rounds,
        "event_bytes": event_size,
        "reply_bytes": reply_size,
        "identical_episodes": identical,
        "link": {
            "accepted": link_stats.accepted,
            "timeouts": link_stats.timeouts,
            "no_manager": link_stats.no_manager,
            "rejected": link_stats.rejected,
        },
    }
    for name, t in modes.items():
        res[f"{name}_episodes_per_s"] = t.episodes / t.seconds
        res[f"{name}_decisions"] = t.decisions
        res[f"{name}_ms_per_episode"] = 1e3 * t.seconds / t.episodes
        res[f"{name}_cpu_ms_per_episode"] = 1e3 * t.cpu_s / t.episodes
        res[f"{name}_best_pass_episodes_per_s"] = len(t.played[0]) / min(t.passes_s)
        res[f"{name}_main_cpu_ms_per_episode"] = 1e3 * t.main_s / t.episodes
        res[f"{name}_asleep_ms_per_episode"] = 1e3 * t.asleep_s / t.episodes
    res["episodes_per_s_ratio"] = res["remote_episodes_per_s"] / res["inproc_episodes_per_s"]
    remote, inproc = modes["remote"], modes["inproc"]
    res["own_cores_ratio"] = (inproc.main_s + inproc.asleep_s) / (remote.main_s + remote.asleep_s)
    res["throughput_cost_per_decision_us"] = (
        us * (remote.seconds - inproc.seconds) / remote.decisions
    )
    res["remote_decision_p50_us"] = quantile(remote.remote_s, 0.5) * us
    res["paired_remote_p50_us"] = quantile(paired.remote_s, 0.5) * us
    res["paired_remote_p99_us"] = quantile(paired.remote_s, 0.99) * us
    res["paired_remote_mean_us"] = statistics.fmean(paired.remote_s) * us
    res["paired_bare_p50_us"] = quantile(paired.bare_s, 0.5) * us
    res["paired_bare_p99_us"] = quantile(paired.bare_s, 0.99) * us
    res["paired_bare_mean_us"] = statistics.fmean(paired.bare_s) * us
    res["paired_protocol_only_p50_us"] = quantile(paired.protocol_s, 0.5) * us
    res["paired_protocol_only_mean_us"] = statistics.fmean(paired.protocol_s) * us
    res["decision_p50_ratio"] = res["paired_remote_p50_us"] / res["paired_bare_p50_us"]
    res["decision_mean_ratio"] = res["paired_remote_mean_us"] / res["paired_bare_mean_us"]
    res["protocol_only_p50_ratio"] = res["paired_protocol_only_p50_us"] / res["paired_bare_p50_us"]
    res["target_met"] = res["decision_p50_ratio"] <= TARGET_RATIO
    res["concurrent"] = {}
    for k in ks:
        t = modes[f"remote-k{k}"]
        res["concurrent"][k] = {
            "episodes_per_s": t.episodes / t.seconds,
            "ratio_to_inproc": t.episodes / t.seconds / res["inproc_episodes_per_s"],
            "ms_per_episode": 1e3 * t.seconds / t.episodes,
            "cpu_ms_per_episode": 1e3 * t.cpu_s / t.episodes,
            "best_pass_ratio_to_inproc": len(t.played[0])
            / min(t.passes_s)
            / res["inproc_best_pass_episodes_per_s"],
            "main_cpu_ms_per_episode": 1e3 * t.main_s / t.episodes,
            "asleep_ms_per_episode": 1e3 * t.asleep_s / t.episodes,
            # on cores of its own (no other process's load): run loop on-CPU + asleep
            "own_cores_ratio_to_inproc": (inproc.main_s + inproc.asleep_s)
            / (t.main_s + t.asleep_s),
            "decisions": t.decisions,
            "blocked_per_decision_mean_us": statistics.fmean(t.wait_s) * us,
            "blocked_per_decision_p50_us": quantile(t.wait_s, 0.5) * us,
            "timeouts": t.link.timeouts,
            "no_manager": t.link.no_manager,
        }
    best = max(res["concurrent"].values(), key=lambda c: c["ratio_to_inproc"], default=None)
    res["concurrent_target_met"] = best is not None and best["ratio_to_inproc"] >= TARGET_CONCURRENT
    return res


def print_report(res: dict[str, Any]) -> None:
    n = res["episodes_per_pass"]
    print(
        f"managed_episodes: team {res['team']}, {n} episodes per pass, {res['rounds']} rounds "
        f"of inproc/remote/paired (event {res['event_bytes']} B, reply {res['reply_bytes']} B)"
    )
    print(f"  identical episodes in every pass: {'yes' if res['identical_episodes'] else 'NO'}")
    for mode in ("inproc", "remote", "paired"):
        print(
            f"  {mode:<7}: {res[f'{mode}_episodes_per_s']:7.1f} episodes/s "
            f"({res[f'{mode}_ms_per_episode']:6.2f} ms/episode; CPU "
            f"{res[f'{mode}_cpu_ms_per_episode']:6.2f}, run loop "
            f"{res[f'{mode}_main_cpu_ms_per_episode']:6.2f}, asleep "
            f"{res[f'{mode}_asleep_ms_per_episode']:5.2f} ms/episode; "
            f"{res[f'{mode}_decisions']} decisions)"
        )
    print(
        f"  episodes/s remote / in-process: {res['episodes_per_s_ratio']:.3f} "
        f"(throughput cost {res['throughput_cost_per_decision_us']:.0f} us per remote decision; "
        f"on cores of its own {res['own_cores_ratio']:.3f})"
    )
    print(
        f"  per decision, paired: remote p50 {res['paired_remote_p50_us']:6.1f} us "
        f"(p99 {res['paired_remote_p99_us']:6.1f}, mean {res['paired_remote_mean_us']:6.1f})"
    )
    print(
        f"                        bare   p50 {res['paired_bare_p50_us']:6.1f} us "
        f"(p99 {res['paired_bare_p99_us']:6.1f}, mean {res['paired_bare_mean_us']:6.1f})"
    )
    print(
        f"               protocol-only   p50 {res['paired_protocol_only_p50_us']:6.1f} us "
        f"(mean {res['paired_protocol_only_mean_us']:6.1f}; ratio to bare "
        f"{res['protocol_only_p50_ratio']:.3f}: the links without manager_agent)"
    )
    print(
        f"  remote decision / bare round trip: p50 {res['decision_p50_ratio']:.3f}, "
        f"mean {res['decision_mean_ratio']:.3f} (target p50 <= {TARGET_RATIO}: "
        f"{'met' if res['target_met'] else 'MISSED'}); link {res['link']}"
    )
    for k, c in res["concurrent"].items():
        print(
            f"  K = {k:<2} at once: {c['episodes_per_s']:7.1f} episodes/s "
            f"({c['ratio_to_inproc']:.3f} of in-process, best passes "
            f"{c['best_pass_ratio_to_inproc']:.3f}; {c['ms_per_episode']:6.2f} ms/episode, "
            f"CPU {c['cpu_ms_per_episode']:6.2f}, run loop {c['main_cpu_ms_per_episode']:6.2f}, "
            f"asleep {c['asleep_ms_per_episode']:5.2f}), "
            f"blocked in wait per decision: mean {c['blocked_per_decision_mean_us']:6.1f} us, "
            f"p50 {c['blocked_per_decision_p50_us']:6.1f} us; on cores of its own "
            f"{c['own_cores_ratio_to_inproc']:.3f} of in-process"
        )
    if res["concurrent"]:
        met = "met" if res["concurrent_target_met"] else "MISSED"
        print(f"  concurrent episodes >= {TARGET_CONCURRENT}x in-process: {met}")
