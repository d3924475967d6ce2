"""The rows of ``hybrid-bench scale`` (``benchmarks/scale.py``): where a measurement runs (an
:class:`Arm`), the order of the runs, the steady rates of one run and the medians over rounds.
Pure: no process, no clock."""

from __future__ import annotations

import statistics
from dataclasses import dataclass
from typing import Any

from experiments.stats import mean_ci


@dataclass(frozen=True)
class Arm:
    """Where one measurement's programs run: all on loopback, or each on its own netns host
    with a one-way delay on every link (``tc netem``, or through the delay relay on the hub
    when ``relay``)."""

    hosts: str = "loopback"
    delay_ms: float = 0.0
    relay: bool = False

    @property
    def label(self) -> str:
        if self.hosts == "loopback":
            return "loopback"
        return f"netns{' relay' if self.relay else ''} {self.delay_ms:g} ms"


#: Every program on this machine's loopback: the baseline of each round.
LOOPBACK = Arm()


def rates(
    total: int, decisions: int, n: int, first: tuple[float, int], end: float
) -> dict[str, float]:
    """Steady rates of a run: episodes and decisions per second after the first recorded
    episode, and each simulator's wall time per decision (pure)."""
    t0, done0 = first
    seconds = end - t0
    eps = (total - done0) / seconds if seconds > 0 else float("nan")
    dps = eps * decisions / max(total, 1)
    return {
        "seconds": round(seconds, 3),
        "episodes_per_s": round(eps, 2),
        "decisions_per_s": round(dps, 1),
        "ms_per_decision": round(1000 * n / dps, 3) if dps > 0 else float("nan"),
    }


def schedule(ns: list[int], arms: list[Arm], rounds: int) -> list[tuple[int, int, Arm]]:
    """(N, round, arm) in run order: for each N, ``rounds`` rounds of every arm, loopback first
    in each round (its row is the round's baseline), the other arms rotating so that none is
    always run right after it (pure)."""
    base, rest = arms[0], arms[1:]
    out = []
    for n in ns:
        for r in range(rounds):
            k = r % len(rest) if rest else 0
            out += [(n, r, a) for a in [base, *rest[k:], *rest[:k]]]
    return out


def against_relay_0(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Each delayed relay row gains ``vs_relay_0`` (its episodes/s over the relay's 0 ms row of
    the same N and round) and ``added_ms_per_decision``: the latency alone, without the relay's
    own forwarding cost (pure: new rows)."""
    zero = {(r["sims"], r["round"]): r for r in rows if r["relay"] and not r["delay_ms"]}
    out = []
    for r in rows:
        z = zero.get((r["sims"], r["round"]))
        if r["relay"] and r["delay_ms"] and z is not None and z["episodes_per_s"]:
            r = r | {
                "vs_relay_0": round(r["episodes_per_s"] / z["episodes_per_s"], 3),
                "added_ms_per_decision": round(r["ms_per_decision"] - z["ms_per_decision"], 3),
            }
        out.append(r)
    return out


def _median(rows: list[dict[str, Any]], key: str) -> float | None:
    values = [r[key] for r in rows if key in r]
    return statistics.median(values) if values else None


def summary(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Per (N, arm): the median over rounds of episodes/s and ms/decision, the median of the
    per-round ratios to loopback and the 95 % t interval of their mean (pure)."""
    groups: dict[tuple[Any, ...], list[dict[str, Any]]] = {}
    for r in rows:
        groups.setdefault((r["sims"], r["hosts"], r["delay_ms"], r["relay"]), []).append(r)
    out = []
    for (n, hosts, delay, relay), rs in groups.items():
        ratios = [r["vs_loopback"] for r in rs if "vs_loopback" in r]
        out.append(
            {
                "sims": n,
                "arm": Arm(hosts, delay, relay).label,
                "rounds": len(rs),
                "episodes_per_s": statistics.median(r["episodes_per_s"] for r in rs),
                "ms_per_decision": statistics.median(r["ms_per_decision"] for r in rs),
                "vs_loopback": statistics.median(ratios) if ratios else None,
                "vs_loopback_ci": list(mean_ci(ratios)) if len(ratios) > 1 else None,
                "vs_relay_0": _median(rs, "vs_relay_0"),
                "added_ms_per_decision": _median(rs, "added_ms_per_decision"),
                "reconciled": all(r["reconciled"] for r in rs),
            }
        )
    return out


def line(r: dict[str, Any], base: dict[str, Any] | None) -> str:
    arm = Arm(str(r["hosts"]), float(r["delay_ms"]), bool(r["relay"])).label
    versus = ""
    if base is not None and base is not r:
        versus = (
            f" [{r['episodes_per_s'] / base['episodes_per_s']:.2f}x episodes/s, "
            f"{r['ms_per_decision'] - base['ms_per_decision']:+.3f} ms/decision vs loopback]"
        )
    return (
        f"N={r['sims']} {arm:19s}: {r['episodes_per_s']:7.2f} episodes/s, "
        f"{r['decisions_per_s']:7.1f} decisions/s, {r['ms_per_decision']:6.3f} ms/decision "
        f"({r['episodes']} episodes in {r['seconds']} s, reconciled={r['reconciled']})" + versus
    )
