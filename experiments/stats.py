"""Summaries of results files: n_g with a 95 % Wilson interval, interventions, cue onsets."""

from __future__ import annotations

import math
from collections import defaultdict
from collections.abc import Iterable

from protocol import CUE_COSTS


def wilson(k: int, n: int, z: float = 1.959964) -> tuple[float, float]:
    """Wilson score interval for k successes in n trials (honest near 0 and 1, unlike Wald)."""
    if n == 0:
        return (0.0, 1.0)
    p = k / n
    denom = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    return (max(0.0, centre - half), min(1.0, centre + half))


def summarize(episodes: Iterable[dict]) -> dict[str, dict]:
    """Per task (and "all"): episodes, goals, n_g and its interval, mean decisions, mean onsets.
    Aborted attempts are counted apart and never as successes."""
    groups: dict[str, list[dict]] = defaultdict(list)
    aborted: dict[str, int] = defaultdict(int)
    for rec in episodes:
        if rec.get("outcome") == "aborted":
            aborted[rec["task"]] += 1
            aborted["all"] += 1
            continue
        groups[rec["task"]].append(rec)
        groups["all"].append(rec)
    out = {}
    for task, recs in sorted(groups.items()):
        n = len(recs)
        k = sum(r["outcome"] == "goal" for r in recs)
        onsets: dict[str, float] = defaultdict(float)
        for r in recs:
            for cue, c in r["onset_counts"].items():
                if cue in CUE_COSTS:
                    onsets[cue] += c / n
        out[task] = {
            "episodes": n,
            "goals": k,
            "n_g": k / n,
            "n_g_ci95": wilson(k, n),
            "mean_decisions": sum(len(r["decisions"]) for r in recs) / n,
            "mean_onsets": dict(onsets),
            "aborted": aborted.get(task, 0),
        }
    return out


def format_summary(summary: dict[str, dict]) -> str:
    lines = [f"{'task':<9} {'n':>5} {'n_g':>6}  {'95% CI':<15} {'decisions/ep':>12}  onsets/ep"]
    for task, s in summary.items():
        lo, hi = s["n_g_ci95"]
        ons = ", ".join(f"{k} {v:.2f}" for k, v in sorted(s["mean_onsets"].items()))
        lines.append(
            f"{task:<9} {s['episodes']:>5} {s['n_g']:>6.3f}  [{lo:.3f}, {hi:.3f}]  "
            f"{s['mean_decisions']:>12.2f}  {ons}"
            + (f"  (aborted {s['aborted']})" if s["aborted"] else "")
        )
    return "\n".join(lines)


def mcnemar(a: list[bool], b: list[bool]) -> dict[str, float]:
    """Exact McNemar test of two control cases on the same seeds (paired outcomes).

    Returns the discordant counts (a only, b only), the difference of success rates with a
    95 % interval (Wald on paired differences, Agresti-Min adjusted), and the two-sided p-value
    of the exact binomial test on the discordant pairs."""
    if len(a) != len(b):
        raise ValueError(f"paired outcomes differ in length: {len(a)} vs {len(b)}")
    n = len(a)
    a_only = sum(x and not y for x, y in zip(a, b, strict=True))
    b_only = sum(y and not x for x, y in zip(a, b, strict=True))
    m = a_only + b_only
    k = min(a_only, b_only)
    p = 1.0 if m == 0 else min(1.0, 2.0 * sum(math.comb(m, i) for i in range(k + 1)) / 2.0**m)
    # Agresti-Min: add 0.5 to every cell of the 2x2 table before the Wald interval.
    n_adj = n + 2.0
    pa, pb = (a_only + 0.5) / n_adj, (b_only + 0.5) / n_adj
    diff = (a_only - b_only) / n if n else 0.0
    d_adj = pa - pb
    se = math.sqrt(max(0.0, (pa + pb - d_adj * d_adj) / n_adj))
    return {
        "n": n,
        "a_only": a_only,
        "b_only": b_only,
        "diff": diff,
        "diff_ci95": (d_adj - 1.959964 * se, d_adj + 1.959964 * se),
        "p_value": p,
    }
