"""The paper's perception equations against values computed by hand."""

from __future__ import annotations

import math

import pytest

from sim_server.perception import (
    REDMEAN_MAX,
    color_miss_probability,
    exp_decay,
    redmean_distance,
    tau_from_severity,
)


def test_tau_for_half_detection_at_20_m() -> None:
    # τ = -20 / ln 0.5 = 20 / ln 2
    assert tau_from_severity(20, 0.5) == pytest.approx(28.853900817779268, rel=1e-12)


def test_decay_passes_through_the_severity_point() -> None:
    for x_tau, y_tau in [(20, 0.5), (20, 0.3), (35, 0.1), (5, 0.99)]:
        tau = tau_from_severity(x_tau, y_tau)
        assert exp_decay(x_tau, tau) == pytest.approx(y_tau, rel=1e-12)
    assert exp_decay(0.0, 10.0) == 1.0
    assert exp_decay(10.0, 10.0) == pytest.approx(math.exp(-1))
    assert exp_decay(1e6, math.inf) == 1.0


def test_smaller_y_tau_decays_faster() -> None:
    assert tau_from_severity(20, 0.3) < tau_from_severity(20, 0.5)
    # The paper's "5 % faster decay" step at the same x_tau: y' = y ** 1.05 gives τ' = τ / 1.05.
    tau = tau_from_severity(20, 0.3)
    assert tau_from_severity(20, 0.3**1.05) == pytest.approx(tau / 1.05)


@pytest.mark.parametrize(
    ("x_tau", "y_tau"),
    [(20, 0.0), (20, 1.0), (20, 1.5), (20, -0.2), (0, 0.5), (-5, 0.5), (math.inf, 0.5)],
)
def test_tau_rejects_invalid_severity(x_tau: float, y_tau: float) -> None:
    with pytest.raises(ValueError, match=r"x_tau|y_tau"):
        tau_from_severity(x_tau, y_tau)


def test_redmean_black_white_is_the_maximum() -> None:
    # r̄ = 127.5: (2 + 127.5/256) + 4 + (2 + 127.5/256) = 8 + 255/256, times 255².
    d = redmean_distance((0, 0, 0), (255, 255, 255))
    assert d == pytest.approx(255 * math.sqrt(8 + 255 / 256))
    assert d == pytest.approx(764.8339663572415)
    assert pytest.approx(d) == REDMEAN_MAX


@pytest.mark.parametrize(
    ("c1", "c2", "expected"),
    [
        ((10, 20, 30), (10, 20, 30), 0.0),
        ((0, 0, 0), (0, 10, 0), 20.0),  # green weight 4: sqrt(4·100)
        ((255, 0, 0), (0, 0, 0), 255 * math.sqrt(2 + 127.5 / 256)),
        ((0, 0, 255), (0, 0, 0), 255 * math.sqrt(2 + (255 - 0) / 256)),  # r̄ = 0: blue weight 3
        ((200, 0, 0), (100, 0, 0), 100 * math.sqrt(2 + 150 / 256)),  # r̄ = 150
        ((255, 0, 0), (0, 0, 255), 255 * math.sqrt(2 * (2 + 127.5 / 256))),
        (
            (200, 30, 30),
            (220, 20, 60),
            math.sqrt((2 + 210 / 256) * 400 + 4 * 100 + (2 + 45 / 256) * 900),
        ),
    ],
)
def test_redmean_known_pairs(
    c1: tuple[int, int, int], c2: tuple[int, int, int], expected: float
) -> None:
    assert redmean_distance(c1, c2) == pytest.approx(expected, rel=1e-12)
    assert redmean_distance(c2, c1) == pytest.approx(expected, rel=1e-12)


def test_redmean_weights_red_more_for_reddish_pairs() -> None:
    # The same ΔR counts more between two reddish colours than between two bluish ones.
    reddish = redmean_distance((250, 0, 0), (200, 0, 0))
    dark = redmean_distance((50, 0, 0), (0, 0, 0))
    assert reddish > dark


def test_color_miss_probability() -> None:
    # The paper's severities: 65 % and 75 % detection at exactly the blindness colour.
    assert 1 - color_miss_probability(0.0, 0.35, 120.0) == pytest.approx(0.65)
    assert 1 - color_miss_probability(0.0, 0.25, 120.0) == pytest.approx(0.75)
    assert color_miss_probability(60.0, 0.35, 120.0) == pytest.approx(0.175)
    assert color_miss_probability(120.0, 0.35, 120.0) == 0.0
    assert color_miss_probability(500.0, 0.35, 120.0) == 0.0
