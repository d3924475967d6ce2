"""Statistics against hand-computed values."""

import pytest

from experiments.stats import mcnemar, summarize, wilson


def test_wilson_known_values():
    lo, hi = wilson(8, 10)
    assert lo == pytest.approx(0.4902, abs=1e-3) and hi == pytest.approx(0.9433, abs=1e-3)
    assert wilson(0, 10)[0] == 0.0 and wilson(10, 10)[1] == pytest.approx(1.0)
    assert wilson(0, 0) == (0.0, 1.0)


def test_mcnemar_exact_binomial():
    a = [True] * 10 + [False] * 2 + [True] * 5
    b = [False] * 10 + [True] * 2 + [True] * 5
    r = mcnemar(a, b)
    assert (r["a_only"], r["b_only"]) == (10, 2)
    # two-sided exact: 2 * P(X <= 2), X ~ Bin(12, 0.5) = 2 * 79 / 4096
    assert r["p_value"] == pytest.approx(2 * 79 / 4096)
    assert r["diff"] == pytest.approx(8 / 17)
    assert mcnemar(a, a)["p_value"] == 1.0
    with pytest.raises(ValueError):
        mcnemar([True], [True, False])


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
