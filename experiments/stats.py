"""The statistics of the experiments: n_g with a 95 % Wilson interval, exact McNemar tests with
a paired-difference interval that agrees with them, target verdicts, Benjamini-Hochberg
q-values, and intervals of mean decisions. docs/statistics.md gives every choice and why.

Every interval and test comes from scipy.stats, so that the numbers can be checked against a
reference implementation rather than against a formula of ours."""

from __future__ import annotations

import math
from collections import defaultdict
from collections.abc import Iterable, Sequence
from functools import lru_cache
from typing import Literal

import numpy as np
from scipy import stats as sps

from protocol import CUE_COSTS

BOOTSTRAP_RESAMPLES = 4000  # percentile intervals: Monte Carlo error small beside their width
BOOTSTRAP_SEED = 0  # the aggregate's resampling is seeded: a report is reproducible
CONFIDENCE = 0.95  # every interval of the project
ALPHA = 1.0 - CONFIDENCE  # every test's level: an interval excludes a value iff p < ALPHA

Verdict = Literal["met", "not met", "undecided"]


def wilson(k: int, n: int) -> tuple[float, float]:
    """Wilson score interval for k successes in n trials (honest near 0 and 1, unlike Wald);
    (0, 1) when there is no trial."""
    if n == 0:
        return (0.0, 1.0)
    ci = sps.binomtest(k, n).proportion_ci(confidence_level=CONFIDENCE, method="wilson")
    return (max(0.0, float(ci.low)), min(1.0, float(ci.high)))


@lru_cache(maxsize=65536)
def clopper_pearson(k: int, n: int) -> tuple[float, float]:
    """Exact (Clopper-Pearson) interval for k of n: the inversion of the exact binomial test,
    hence its agreement with it; (0, 1) when there is no trial. Its bounds are beta quantiles,
    the values ``binomtest(k, n).proportion_ci(method="exact")`` finds by root search (the
    tests check they agree), computed directly because the search is about 50 times slower."""
    if n == 0:
        return (0.0, 1.0)
    lo = 0.0 if k == 0 else float(sps.beta.ppf(ALPHA / 2, k, n - k + 1))
    hi = 1.0 if k == n else float(sps.beta.ppf(1 - ALPHA / 2, k + 1, n - k))
    return (lo, hi)


@lru_cache(maxsize=65536)
def exact_binomial_p(k: int, n: int) -> float:
    """Two-sided p of the exact binomial test of k of n against 1/2 (1 with no trial)."""
    return 1.0 if n == 0 else float(sps.binomtest(k, n, 0.5).pvalue)


def paired_difference_ci(a_only: int, b_only: int, n: int) -> tuple[float, float]:
    """95 % interval of the paired difference p_a - p_b from the discordant counts.

    p_a - p_b = pi (2 theta - 1), with pi the share of discordant pairs and theta the share of
    the discordant pairs that favour a. Both get a Clopper-Pearson interval (pi from m of n,
    theta from a_only of m) and the difference is the range of pi (2 theta - 1) over them.
    Its sign is theta's alone, so it excludes 0 exactly when theta's interval excludes 1/2,
    i.e. when the exact McNemar p < 0.05; it lies in [-1, 1] and holds the estimate. Unlike an
    interval conditional on m alone it stays wide when few pairs are discordant (0 of 20 is
    not proof of equality). docs/statistics.md gives its measured coverage."""
    if n == 0:
        return (-1.0, 1.0)
    m = a_only + b_only
    t_lo, t_hi = clopper_pearson(a_only, m)
    p_lo, p_hi = clopper_pearson(m, n)
    lo = (2 * t_lo - 1) * (p_hi if t_lo < 0.5 else p_lo)
    hi = (2 * t_hi - 1) * (p_hi if t_hi > 0.5 else p_lo)
    return (max(-1.0, lo), min(1.0, hi))


def mcnemar(a: Sequence[bool], b: Sequence[bool]) -> dict[str, float]:
    """Exact McNemar test of two control cases on the same seeds (paired outcomes).

    Returns the discordant counts (a only, b only), the difference of success rates with its
    95 % interval (``paired_difference_ci``), and the two-sided p of the exact binomial test
    on the discordant pairs."""
    if len(a) != len(b):
        raise ValueError(f"paired outcomes differ in length: {len(a)} vs {len(b)}")
    n = len(a)
    a_only = sum(x and not y for x, y in zip(a, b, strict=True))
    b_only = sum(y and not x for x, y in zip(a, b, strict=True))
    return {
        "n": n,
        "a_only": a_only,
        "b_only": b_only,
        "diff": (a_only - b_only) / n if n else 0.0,
        "diff_ci95": paired_difference_ci(a_only, b_only, n),
        "p_value": exact_binomial_p(a_only, a_only + b_only),
    }


def verdict(ci: Sequence[float], threshold: float) -> Verdict:
    """Whether a paired difference is above ``threshold``: met when the whole interval is above
    it, not met when none of it is, undecided (the sample is too small to tell) otherwise."""
    lo, hi = ci
    if lo > threshold:
        return "met"
    if hi <= threshold:
        return "not met"
    return "undecided"


def all_of(verdicts: Iterable[Verdict]) -> Verdict:
    """A target made of several parts: not met if one part is not, met if every part is."""
    vs = list(verdicts)
    if "not met" in vs:
        return "not met"
    return "met" if all(v == "met" for v in vs) else "undecided"


def bh_q_values(p_values: Sequence[float]) -> list[float]:
    """Benjamini-Hochberg adjusted p-values (q-values) of one family of tests."""
    if not p_values:
        return []
    return [float(q) for q in sps.false_discovery_control(list(p_values), method="bh")]


def mean_ci(values: Sequence[float]) -> tuple[float, float]:
    """95 % Student t interval of a mean, clipped at 0 (decisions are counts). With fewer than
    two values or no spread, the interval is the mean itself: nothing estimates a spread."""
    n = len(values)
    if n == 0:
        return (0.0, 0.0)
    mean = sum(values) / n
    sd = math.sqrt(sum((v - mean) ** 2 for v in values) / (n - 1)) if n > 1 else 0.0
    if sd == 0.0:
        return (mean, mean)
    lo, hi = sps.t.interval(CONFIDENCE, n - 1, loc=mean, scale=sd / math.sqrt(n))
    return (max(0.0, float(lo)), float(hi))


def seeds_bootstrap_ci(
    goals: Sequence[np.ndarray],
    resamples: int = BOOTSTRAP_RESAMPLES,
    seed: int = BOOTSTRAP_SEED,
) -> tuple[float, tuple[float, float]]:
    """Mean n_g over training seeds, with a 95 % percentile bootstrap interval.

    ``goals`` holds one array per task (stratum), of shape (training seeds, test episodes):
    goal or not, every seed on the same test episodes. Each resample draws the training seeds
    with replacement and, within every task, the test episodes with replacement, shared by the
    drawn seeds (the design is crossed: every seed meets the same episodes); the statistic is
    the mean over drawn seeds of the goal share over every task's drawn episodes. Both sources
    of chance, a new training run and new test episodes, so widen the interval.

    A percentile bootstrap collapses at 0 and 1 (every resample of all-goal episodes is all
    goals), so the interval is never narrower than the Wilson interval of every seed's episodes
    pooled, what the episodes alone would give were they all independent."""
    rng = np.random.default_rng(seed)
    blocks = [np.asarray(g, dtype=float) for g in goals]
    k = blocks[0].shape[0]
    n = sum(g.shape[1] for g in blocks)
    seed_w = rng.multinomial(k, [1.0 / k] * k, size=resamples)  # (B, k): times drawn
    total = np.zeros(resamples)
    for g in blocks:
        m = g.shape[1]
        ep_w = rng.multinomial(m, [1.0 / m] * m, size=resamples)  # (B, m), within the task
        total += np.einsum("bk,km,bm->b", seed_w, g, ep_w)
    stats = total / (k * n)
    goals_all = int(sum(g.sum() for g in blocks))
    lo, hi = np.quantile(stats, [ALPHA / 2, 1 - ALPHA / 2])
    w_lo, w_hi = wilson(goals_all, k * n)
    return goals_all / (k * n), (min(float(lo), w_lo), max(float(hi), w_hi))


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
