"""The statistics against scipy's reference implementations and exact enumeration, never
against a re-typed formula: Wilson, the exact McNemar test, its paired-difference interval
(agreement with the test, range, coverage), verdicts, q-values, t and bootstrap intervals."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from scipy import stats as sps

from experiments.stats import (
    all_of,
    bh_q_values,
    clopper_pearson,
    mcnemar,
    mean_ci,
    paired_difference_ci,
    seeds_bootstrap_ci,
    summarize,
    verdict,
    wilson,
)


def pairs(a_only: int, b_only: int, both: int = 0, neither: int = 0) -> tuple[list, list]:
    """Paired outcomes with the given cell counts of the 2 x 2 table."""
    a = [True] * a_only + [False] * b_only + [True] * both + [False] * neither
    b = [False] * a_only + [True] * b_only + [True] * both + [False] * neither
    return a, b


def test_wilson_matches_published_values():
    # Newcombe (1998), Table I: 81/263 -> 0.2553..0.3662; 15/148 -> 0.0624..0.1605
    assert wilson(81, 263) == pytest.approx((0.2553, 0.3662), abs=1e-4)
    assert wilson(15, 148) == pytest.approx((0.0624, 0.1605), abs=1e-4)
    assert wilson(0, 10)[0] == 0.0 and wilson(10, 10)[1] == 1.0
    assert wilson(0, 0) == (0.0, 1.0)


def test_clopper_pearson_is_scipys_exact_interval():
    for n in range(1, 21):
        for k in range(n + 1):
            ref = sps.binomtest(k, n).proportion_ci(method="exact")
            assert clopper_pearson(k, n) == pytest.approx((ref.low, ref.high), abs=1e-9)
    assert clopper_pearson(0, 0) == (0.0, 1.0)


def test_mcnemar_p_is_scipys_exact_binomial_test():
    r = mcnemar(*pairs(10, 2, both=5))
    assert (r["a_only"], r["b_only"], r["n"]) == (10, 2, 17)
    assert r["p_value"] == pytest.approx(sps.binomtest(10, 12, 0.5).pvalue)
    assert r["p_value"] == pytest.approx(2 * 79 / 4096)  # 2 P(X <= 2), X ~ Bin(12, 1/2)
    assert r["diff"] == pytest.approx(8 / 17)
    with pytest.raises(ValueError, match="differ in length"):
        mcnemar([True], [True, False])


def test_edge_cases_no_pair_all_concordant_all_discordant():
    empty = mcnemar([], [])
    assert (empty["diff"], empty["diff_ci95"], empty["p_value"]) == (0.0, (-1.0, 1.0), 1.0)
    # 0 discordant pairs of 20 is no proof of equality: the interval stays wide, around 0
    same = mcnemar(*pairs(0, 0, both=12, neither=8))
    lo, hi = same["diff_ci95"]
    assert same["p_value"] == 1.0 and lo == pytest.approx(-hi) and 0.15 < hi < 0.2
    # its half-width is the Clopper-Pearson upper bound of 0 discordant in 20
    assert hi == pytest.approx(sps.binomtest(0, 20).proportion_ci(method="exact").high)
    for a_only, b_only in ((20, 0), (0, 20), (13, 7)):
        r = mcnemar(*pairs(a_only, b_only))
        lo, hi = r["diff_ci95"]
        assert -1.0 <= lo <= r["diff"] <= hi <= 1.0
    assert mcnemar(*pairs(20, 0))["diff_ci95"][1] == 1.0
    assert mcnemar(*pairs(0, 20))["diff_ci95"][0] == -1.0


def test_interval_agrees_with_the_exact_test_everywhere():
    """For every table with up to 60 pairs on each side, at several n: the interval excludes 0
    exactly when scipy's exact test gives p < 0.05; it lies in [-1, 1] and holds the estimate."""
    for a_only, b_only in itertools.product(range(61), repeat=2):
        p = sps.binomtest(a_only, a_only + b_only, 0.5).pvalue if a_only + b_only else 1.0
        for n in {a_only + b_only, 150, 1000} - {0}:
            lo, hi = paired_difference_ci(a_only, b_only, n)
            diff = (a_only - b_only) / n
            assert -1.0 <= lo <= diff <= hi <= 1.0, (a_only, b_only, n)
            assert (lo > 0 or hi < 0) == (p < 0.05), (a_only, b_only, n, lo, hi, p)


def test_interval_covers_the_true_difference_at_n_20():
    """Exact coverage, summed over every 2 x 2 table with scipy's multinomial pmf, on a grid of
    true discordant probabilities: at least 95 % (an interval conditional on the discordant
    count alone falls to about 33 % here)."""
    n = 20
    tables = [(b, c) for b in range(n + 1) for c in range(n + 1 - b)]
    cis = {t: paired_difference_ci(*t, n) for t in tables}
    counts = np.array([[b, c, n - b - c] for b, c in tables])
    worst = 1.0
    for p_a, p_b in itertools.product(np.linspace(0.0, 0.5, 11), repeat=2):
        pmf = sps.multinomial.pmf(counts, n, [p_a, p_b, 1 - p_a - p_b])
        inside = [cis[t][0] - 1e-12 <= p_a - p_b <= cis[t][1] + 1e-12 for t in tables]
        worst = min(worst, float(pmf[inside].sum()))
    assert worst >= 0.95


def test_verdicts_met_not_met_undecided():
    assert verdict((-0.04, 0.1), -0.05) == "met"
    assert verdict((-0.2, -0.05), -0.05) == "not met"
    assert verdict((-0.168, 0.168), -0.05) == "undecided"  # n = 20, 0 discordant pairs
    assert all_of(["met", "met"]) == "met"
    assert all_of(["met", "undecided"]) == "undecided"
    assert all_of(["undecided", "not met", "met"]) == "not met"


def test_q_values_are_scipys_benjamini_hochberg():
    ps = [0.001, 0.01, 0.03, 0.04, 0.2, 0.9]
    assert bh_q_values(ps) == pytest.approx(list(sps.false_discovery_control(ps, method="bh")))
    # by hand: q_(i) = min over j >= i of p_(j) m / j
    assert bh_q_values([0.01, 0.04, 0.03]) == pytest.approx([0.03, 0.04, 0.04])
    assert bh_q_values([]) == []


def test_mean_ci_is_scipys_t_interval():
    x = [0, 1, 1, 2, 3, 5, 8, 2, 2, 1]
    ref = sps.ttest_1samp(x, 0.0).confidence_interval(0.95)
    assert mean_ci(x) == pytest.approx((ref.low, ref.high))
    assert mean_ci([4, 4, 4]) == (4.0, 4.0) and mean_ci([3]) == (3.0, 3.0)
    assert mean_ci([0] * 9 + [1])[0] == 0.0  # clipped: a mean of counts is never negative


def test_seed_bootstrap_is_seeded_covers_both_sources_and_holds_the_mean():
    rng = np.random.default_rng(3)
    same = [np.tile(rng.random(60) < 0.6, (3, 1))]  # three seeds, identical episodes
    apart = [np.array([rng.random(60) < p for p in (0.3, 0.6, 0.9)])]  # seeds far apart
    for goals in (same, apart):
        est, (lo, hi) = seeds_bootstrap_ci(goals)
        assert lo <= est <= hi and est == pytest.approx(float(goals[0].mean()))
        assert seeds_bootstrap_ci(goals) == (est, (lo, hi))  # the same seed, the same interval
    # between-seed spread widens the interval beyond the episodes' noise alone
    width = [np.diff(seeds_bootstrap_ci(g)[1])[0] for g in (same, apart)]
    assert width[1] > 1.5 * width[0]
    # stratified: two tasks keep their episode counts, so every resample's mean is 0.25; the
    # interval does not collapse there but is the pooled episodes' Wilson interval
    two = [np.ones((2, 10), bool), np.zeros((2, 30), bool)]
    assert seeds_bootstrap_ci(two) == (0.25, wilson(20, 80))
    assert seeds_bootstrap_ci([np.ones((2, 6), bool)]) == (1.0, wilson(12, 12))


def test_summary_never_counts_an_abort_as_a_success():
    recs = [
        {"task": "left", "outcome": "goal", "onset_counts": {"proximity": 1}, "decisions": ["ai"]},
        {"task": "left", "outcome": "aborted", "onset_counts": {}, "decisions": []},
        {
            "task": "left",
            "outcome": "collision",
            "onset_counts": {"collision": 1},
            "decisions": ["ai", "human"],
        },
    ]
    s = summarize(recs)["left"]
    assert (s["episodes"], s["goals"], s["aborted"]) == (2, 1, 1)
    assert s["mean_decisions"] == 1.5 and s["mean_onsets"] == {"proximity": 0.5, "collision": 0.5}
