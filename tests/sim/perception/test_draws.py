"""Counter-based draws: determinism, uniformity, independence, glances, and `perceive`."""

from __future__ import annotations

import itertools
import math
import random

import pytest

from sim_server.perception import CarView, detects, make_context, uniform
from sim_server.perception.draws import fmix64

SEED = 20240611


def draws(n: int, **fixed: int) -> list[float]:
    """n draws over consecutive steps, two observers and three targets."""
    args = {"seed": SEED, "observer": 0, "target": 1} | fixed
    return [uniform(args["seed"], step, args["observer"], args["target"]) for step in range(n)]


def chi_square(values: list[float], bins: int) -> float:
    counts = [0] * bins
    for u in values:
        counts[int(u * bins)] += 1
    expected = len(values) / bins
    return sum((c - expected) ** 2 / expected for c in counts)


def correlation(a: list[float], b: list[float]) -> float:
    n = len(a)
    ma, mb = sum(a) / n, sum(b) / n
    cov = sum((x - ma) * (y - mb) for x, y in zip(a, b, strict=True))
    va = sum((x - ma) ** 2 for x in a)
    vb = sum((y - mb) ** 2 for y in b)
    return cov / math.sqrt(va * vb)


def test_deterministic_and_pinned() -> None:
    assert uniform(1, 2, 3, 4) == uniform(1, 2, 3, 4)
    # Pinned values: changing the hash changes every recorded episode, so it must be deliberate.
    assert uniform(0, 0, 0, 0) == pytest.approx(0.718761290426, abs=1e-12)
    assert uniform(7, 42, 1, 2) == pytest.approx(0.97303318406, abs=1e-11)


def test_every_counter_matters() -> None:
    base = uniform(5, 100, 1, 2)
    assert len({base, uniform(6, 100, 1, 2), uniform(5, 101, 1, 2), uniform(5, 100, 0, 2),
                uniform(5, 100, 1, 3), uniform(5, 100, 2, 1)}) == 6  # fmt: skip


def test_no_collisions_over_a_grid_of_counters() -> None:
    values = {
        uniform(seed, step, obs, tgt)
        for seed in range(4)
        for step in range(500)
        for obs in range(3)
        for tgt in range(4)
    }
    assert len(values) == 4 * 500 * 3 * 4


def test_range_and_large_or_negative_seeds() -> None:
    for seed in (0, 1, 2**32 - 1, 2**32, 2**32 + 1, 2**64 + 5, -1, -(2**40)):
        u = uniform(seed, 3, 0, 1)
        assert 0.0 <= u < 1.0
    assert uniform(2**32 + 1, 3, 0, 1) != uniform(1, 3, 0, 1)
    assert uniform(-1, 3, 0, 1) != uniform(1, 3, 0, 1)


def test_uniformity_chi_square_and_ks() -> None:
    values = [
        uniform(SEED, step, obs, tgt) for step in range(20000) for obs in (0, 1) for tgt in (1, 2)
    ]
    n = len(values)
    # 100 bins, 99 degrees of freedom: the 0.1 % critical value is 148.2.
    assert chi_square(values, 100) < 148.2
    values.sort()
    d = max(max((i + 1) / n - u, u - i / n) for i, u in enumerate(values))
    assert d < 1.95 / math.sqrt(n)  # Kolmogorov-Smirnov at 0.1 %
    assert sum(values) / n == pytest.approx(0.5, abs=4 * math.sqrt(1 / 12 / n))


def test_neighbouring_counters_are_uncorrelated() -> None:
    n = 20000
    limit = 4.0 / math.sqrt(n)
    a = draws(n + 1)
    assert abs(correlation(a[:-1], a[1:])) < limit  # step and step + 1
    assert abs(correlation(a[:-1], draws(n, target=2))) < limit  # neighbouring cars
    assert abs(correlation(a[:-1], draws(n, observer=1))) < limit  # the two drivers
    assert abs(correlation(a[:-1], draws(n, seed=SEED + 1))) < limit  # neighbouring seeds
    # Joint uniformity of consecutive pairs on a 10x10 grid (99 dof, 0.1 %: 148.2).
    pairs = [int(x * 10) * 10 + int(y * 10) for x, y in itertools.pairwise(a)]
    counts = [pairs.count(k) for k in range(100)]
    assert sum((c - n / 100) ** 2 / (n / 100) for c in counts) < 148.2


def test_low_bits_of_the_mixer_are_balanced() -> None:
    n = 20000
    words = [fmix64(k) for k in range(n)]
    for bit in (0, 1, 11, 31, 52, 63):
        ones = sum((w >> bit) & 1 for w in words)
        assert abs(ones - n / 2) < 4 * math.sqrt(n / 4)


def test_detects_edges_and_rate() -> None:
    rng = random.Random(3)
    counters = [(rng.randrange(2**32), rng.randrange(10**6), rng.randrange(4), rng.randrange(9))
                for _ in range(5000)]  # fmt: skip
    assert all(detects(1.0, *c) for c in counters)
    assert all(detects(1.5, *c) for c in counters)
    assert not any(detects(0.0, *c) for c in counters)
    assert not any(detects(-0.1, *c) for c in counters)
    rate = sum(detects(0.65, SEED, step, 0, 1) for step in range(20000)) / 20000
    assert rate == pytest.approx(0.65, abs=4 * math.sqrt(0.65 * 0.35 / 20000))


def test_glance_holds_the_uniform_for_k_steps() -> None:
    k = 5
    for step in range(0, 200):
        assert detects(0.5, SEED, step, 0, 1, k) == detects(0.5, SEED, step - step % k, 0, 1, k)
        assert detects(0.5, SEED, step, 0, 1, k) == (uniform(SEED, step // k, 0, 1) < 0.5)
    # Held outcomes make long miss streaks k times longer; independent draws rarely miss 5 times.
    misses_1 = [not detects(0.65, SEED, s, 0, 1) for s in range(50000)]
    misses_k = [not detects(0.65, SEED, s, 0, 1, k) for s in range(50000)]

    def streak5(m: list[bool]) -> float:
        return sum(all(m[i : i + 5]) for i in range(len(m) - 5)) / (len(m) - 5)

    assert streak5(misses_1) == pytest.approx(0.35**5, abs=0.002)
    # With k = 5, one window in five is a single glance (0.35), the others span two (0.35²).
    assert streak5(misses_k) == pytest.approx((0.35 + 4 * 0.35**2) / 5, abs=0.01)
    # Headlights: a change of p acts within a glance (the uniform is held, not the outcome).
    step = next(s for s in range(1000) if not detects(0.3, SEED, s, 0, 1, k))
    assert detects(1.0, SEED, step, 0, 1, k)


def test_a_drivers_detections_ignore_the_order_of_the_cars_and_differ_between_drivers() -> None:
    ctx = make_context({"kind": "fog", "x_tau": 20, "y_tau": 0.5})
    me = CarView(0.0, 0.0, 0.0, id=0)
    cars = [CarView(10.0 * i, 3.0, 0.0, id=i) for i in range(1, 6)]

    def seen(observer: int, step: int, order: list[CarView]) -> dict[int, bool]:
        return {
            c.id: detects(ctx.detection_probability(me, c), SEED, step, observer, c.id, 3)
            for c in order
        }

    for step in range(50):
        assert seen(1, step, cars) == seen(1, step, cars[::-1])
    # The human (0) and the AI (1) draw differently for the same car and step.
    assert sum(seen(0, s, cars) != seen(1, s, cars) for s in range(100)) > 10
