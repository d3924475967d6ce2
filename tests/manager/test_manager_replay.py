"""The sum tree's invariants and prioritized sampling: frequencies proportional to p^alpha."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from manager_agent.replay import PrioritizedReplay, SumTree


def check_tree(tree: SumTree) -> None:
    n = tree._leaves
    for node in range(1, n):
        assert tree.nodes[node] == pytest.approx(tree.nodes[2 * node] + tree.nodes[2 * node + 1])
    assert tree.total == pytest.approx(sum(tree.get(i) for i in range(tree.capacity)))


@settings(max_examples=60, deadline=None)
@given(
    st.integers(1, 37).flatmap(
        lambda cap: st.tuples(
            st.just(cap),
            st.lists(
                st.tuples(st.integers(0, cap - 1), st.floats(0.0, 100.0)), min_size=1, max_size=80
            ),
        )
    )
)
def test_sum_tree_invariants(case) -> None:
    cap, writes = case
    tree = SumTree(cap)
    values = [0.0] * cap
    for i, v in writes:
        tree.set(i, v)
        values[i] = v
    check_tree(tree)
    assert [tree.get(i) for i in range(cap)] == pytest.approx(values)
    # find(m) returns the leaf whose cumulative interval holds m (zero-mass leaves are skipped)
    cum = np.cumsum(values)
    for i, v in enumerate(values):
        if v > 1e-9:
            lo = cum[i] - v
            assert tree.find(lo + 0.5 * v) == i


@settings(max_examples=60, deadline=None)
@given(
    st.integers(1, 70).flatmap(
        lambda cap: st.tuples(
            st.just(cap),
            st.lists(
                st.lists(
                    st.tuples(st.integers(0, cap - 1), st.floats(0.0, 1e3)), min_size=1, max_size=20
                ),
                min_size=1,
                max_size=6,
            ),
            st.lists(st.floats(0.0, 1.0), min_size=1, max_size=30),
        )
    )
)
def test_the_batch_forms_are_the_scalar_ones_bit_for_bit(case) -> None:
    """set_many = set in turn (repeated indices included), find_many = find, exactly: the SAC
    update uses the batch forms, and a trained manager must not depend on which is used."""
    cap, batches, fractions = case
    one_by_one, at_once = SumTree(cap), SumTree(cap)
    for batch in batches:
        for i, v in batch:
            one_by_one.set(i, v)
        idx, vals = zip(*batch, strict=True)
        at_once.set_many(np.array(idx), np.array(vals))
        assert np.array_equal(one_by_one.nodes, at_once.nodes)
    for node in range(1, at_once._leaves):  # every node is exactly the sum of its children
        assert at_once.nodes[node] == at_once.nodes[2 * node] + at_once.nodes[2 * node + 1]
    masses = np.array(fractions) * at_once.total
    assert at_once.find_many(masses).tolist() == [at_once.find(m) for m in masses]


def test_set_many_rejects_what_set_rejects() -> None:
    tree = SumTree(4)
    for idx, vals, err in (
        ([0, 1], [1.0, -1.0], ValueError),
        ([2], [float("inf")], ValueError),
        ([4], [1.0], IndexError),
        ([-1], [1.0], IndexError),
    ):
        with pytest.raises(err):
            tree.set_many(np.array(idx), np.array(vals))
    assert tree.total == 0.0  # a refused batch changes nothing


def test_sum_tree_rejects_bad_priorities() -> None:
    tree = SumTree(4)
    with pytest.raises(ValueError):
        tree.set(0, -1.0)
    with pytest.raises(ValueError):
        tree.set(0, float("nan"))
    with pytest.raises(IndexError):
        tree.set(4, 1.0)


def filled(n: int, alpha: float, seed: int = 7, **kw) -> PrioritizedReplay:
    buf = PrioritizedReplay(64, 3, alpha=alpha, eps=0.0, seed=seed, **kw)
    for i in range(n):
        buf.add(np.full(3, i, np.float32), i % 2, float(i), np.zeros(3, np.float32), True)
    return buf


def test_new_transitions_enter_at_max_priority() -> None:
    buf = filled(3, alpha=0.5)
    buf.update_priorities(np.array([0, 1]), np.array([4.0, 0.25]))
    i = buf.add(np.zeros(3, np.float32), 0, 0.0, np.zeros(3, np.float32), True)
    assert buf.tree.get(i) == pytest.approx(4.0**0.5)
    assert buf.max_priority == 4.0


def test_sampling_frequencies_follow_priority_to_the_alpha() -> None:
    """Chi-square goodness of fit of 40,000 draws with a fixed seed."""
    alpha = 0.7
    prios = np.array([1.0, 2.0, 3.0, 8.0, 0.5])
    buf = filled(len(prios), alpha=alpha, seed=123)
    buf.update_priorities(np.arange(len(prios)), prios)
    counts = np.zeros(len(prios))
    for _ in range(1250):
        batch = buf.sample(32)
        counts += np.bincount(batch["idx"], minlength=len(prios))
        assert (batch["obs"][:, 0] == batch["idx"]).all()  # the rows belong to the indices
    expected_p = prios**alpha / (prios**alpha).sum()
    expected = expected_p * counts.sum()
    chi2 = float(((counts - expected) ** 2 / expected).sum())
    assert chi2 < 18.47  # df = 4, p = 0.001
    assert counts / counts.sum() == pytest.approx(expected_p, abs=0.01)


def test_importance_weights_and_beta_annealing() -> None:
    buf = filled(4, alpha=1.0, beta0=0.4, beta_steps=10)
    prios = np.array([1.0, 2.0, 3.0, 4.0])
    buf.update_priorities(np.arange(4), prios)
    assert buf.beta == pytest.approx(0.4)
    batch = buf.sample(16)
    p = prios[batch["idx"]] / prios.sum()
    w = (4 * p) ** -0.4
    assert batch["weights"] == pytest.approx(w / w.max(), rel=1e-5)
    for _ in range(20):
        buf.sample(4)
    assert buf.beta == 1.0
