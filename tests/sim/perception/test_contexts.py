"""Each context's geometry and severity, and its parameter validation."""

from __future__ import annotations

import math

import pytest

from sim_server.perception import (
    CarView,
    ColorBlindContext,
    DistractedContext,
    FogContext,
    NightContext,
    NoneContext,
    Sector,
    make_context,
    tau_from_severity,
)

ME = CarView(0.0, 0.0, 0.0, id=0)
RED = (200, 30, 30)


def at(deg: float, dist: float, color: tuple[int, int, int] = (128, 128, 128)) -> CarView:
    b = math.radians(deg)
    return CarView(dist * math.cos(b), dist * math.sin(b), 0.0, color=color, id=1)


ALL_DEFAULTS = [
    NoneContext(),
    NightContext(),
    FogContext(),
    DistractedContext(masks=(Sector(30, 150),)),
    ColorBlindContext(),
]


@pytest.mark.parametrize("ctx", ALL_DEFAULTS, ids=lambda c: c.kind)
def test_sensing_radius_cuts_every_context(ctx: object) -> None:
    assert ctx.sensing_radius == 50.0
    for deg in (0, 90, 180, -90):
        assert ctx.detection_probability(ME, at(deg, 50.01, RED)) == 0.0
        assert ctx.detection_probability(ME, at(deg, 200.0, RED)) == 0.0
    assert ctx.detection_probability(ME, at(0, 49.9, RED)) > 0.0


@pytest.mark.parametrize("ctx", ALL_DEFAULTS, ids=lambda c: c.kind)
def test_probabilities_are_probabilities(ctx: object) -> None:
    for deg in range(-180, 180, 15):
        for dist in (0.0, 3.0, 10.0, 25.0, 40.0, 49.0):
            p = ctx.detection_probability(ME, at(deg, dist, RED))
            assert 0.0 <= p <= 1.0


def test_none_detects_everything_in_range() -> None:
    ctx = NoneContext(sensing_radius=30)
    assert ctx.detection_probability(ME, at(123, 30.0)) == 1.0  # radius inclusive
    assert ctx.detection_probability(ME, at(123, 30.1)) == 0.0
    assert all(ctx.detection_probability(ME, at(d, 20)) == 1.0 for d in range(-180, 180, 10))


def test_fog_is_the_decay_and_symmetric() -> None:
    ctx = FogContext(x_tau=20, y_tau=0.5)
    assert ctx.tau == pytest.approx(tau_from_severity(20, 0.5))
    assert ctx.detection_probability(ME, at(0, 20)) == pytest.approx(0.5)
    assert ctx.detection_probability(ME, at(0, 40)) == pytest.approx(0.25)
    assert ctx.detection_probability(ME, at(0, 0)) == 1.0
    for dist in (5.0, 17.0, 33.0):
        ps = [ctx.detection_probability(ME, at(deg, dist)) for deg in range(-180, 180, 30)]
        assert max(ps) - min(ps) < 1e-12
        turned = CarView(0.0, 0.0, 2.1, id=0)
        assert ctx.detection_probability(turned, at(0, dist)) == pytest.approx(ps[0])


def test_night_headlights_ahead_decay_behind() -> None:
    ctx = NightContext(x_tau=20, y_tau=0.3, headlight_range=30, headlight_half_angle_deg=20)
    # Ahead, lit.
    assert ctx.detection_probability(ME, at(0, 20)) == 1.0
    assert ctx.detection_probability(ME, at(19.9, 29.9)) == 1.0
    assert ctx.in_headlights(ME, at(-15, 10))
    # Same distance behind, or just outside the cone: the decay, y_tau at x_tau.
    assert ctx.detection_probability(ME, at(180, 20)) == pytest.approx(0.3)
    assert ctx.detection_probability(ME, at(25, 20)) == pytest.approx(0.3)
    assert ctx.detection_probability(ME, at(90, 20)) == pytest.approx(0.3)
    # Ahead but beyond the beam's range.
    assert ctx.detection_probability(ME, at(0, 35)) == pytest.approx(math.exp(-35 / ctx.tau))
    assert not ctx.in_headlights(ME, at(0, 35))


def test_night_beam_follows_the_heading() -> None:
    ctx = NightContext()
    north = CarView(10.0, 10.0, math.pi / 2, id=0)
    ahead = CarView(10.0, 30.0, 0.0, id=1)
    east = CarView(30.0, 10.0, 0.0, id=1)
    assert ctx.detection_probability(north, ahead) == 1.0
    assert ctx.detection_probability(north, east) == pytest.approx(ctx.y_tau)


def test_night_without_headlights_is_fog() -> None:
    night = NightContext(x_tau=20, y_tau=0.5, headlight_range=0)
    fog = FogContext(x_tau=20, y_tau=0.5)
    for deg in range(-180, 180, 20):
        target = at(deg, 15)
        assert night.detection_probability(ME, target) == fog.detection_probability(ME, target)


def test_distracted_full_detects_nothing() -> None:
    for ctx in (
        DistractedContext(full=True),
        DistractedContext(masks=(Sector(-180, 180),)),
        DistractedContext(masks=(Sector(-180, 180, r_max=60),)),  # covers the sensing disc
    ):
        assert all(ctx.detection_probability(ME, at(d, r)) == 0.0 for d in (0, 90) for r in (0, 5))


def test_distracted_masks_by_area() -> None:
    ctx = make_context({"kind": "distracted", "masks": [[30, 150]]})
    assert ctx.detection_probability(ME, at(90, 20)) == 0.0  # on the left: hidden
    assert ctx.detection_probability(ME, at(0, 20)) == 1.0  # ahead: seen
    half = CarView(
        20 * math.cos(math.radians(30)), 20 * math.sin(math.radians(30)), math.radians(30)
    )
    assert ctx.detection_probability(ME, half) == 0.5
    ranged = DistractedContext(masks=(Sector(-180, 180, r_min=20),))  # far field only
    assert ranged.detection_probability(ME, at(45, 10)) == 1.0
    assert ranged.detection_probability(ME, at(45, 30)) == 0.0


def test_color_blind_at_and_near_the_blindness_colour() -> None:
    severe = ColorBlindContext(blind_color=RED, p0=0.35)
    mild = ColorBlindContext(blind_color=RED, p0=0.25)
    assert severe.detection_probability(ME, at(0, 10, RED)) == pytest.approx(0.65)
    assert mild.detection_probability(ME, at(0, 10, RED)) == pytest.approx(0.75)
    # Distance-agnostic: same anywhere in range, any bearing.
    for deg, dist in [(180, 45.0), (90, 3.0), (-30, 25.0)]:
        assert severe.detection_probability(ME, at(deg, dist, RED)) == pytest.approx(0.65)
    # A shade of red is partly missed; clearly different colours are never missed.
    crimson = severe.detection_probability(ME, at(0, 10, (220, 20, 60)))
    assert 0.65 < crimson < 1.0
    for other in [(30, 80, 200), (40, 160, 60), (240, 240, 240), (20, 20, 20), (240, 140, 20)]:
        assert severe.detection_probability(ME, at(0, 10, other)) == 1.0
    # Lists (unhashable) are accepted too, with the same answer.
    assert severe.detection_probability(ME, at(0, 10, [200, 30, 30])) == pytest.approx(0.65)  # type: ignore[arg-type]


@pytest.mark.parametrize(
    ("spec", "message"),
    [
        ({"kind": "night", "y_tau": 1.0}, r"night: y_tau must be in \(0.0, 1.0\)"),
        ({"kind": "night", "y_tau": 0}, "night: y_tau"),
        ({"kind": "fog", "x_tau": -3}, "fog: x_tau must be finite and > 0"),
        ({"kind": "fog", "x_tau": "20"}, "fog: x_tau must be a number"),
        ({"kind": "none", "sensing_radius": 0}, "none: sensing_radius"),
        ({"kind": "night", "headlight_half_angle_deg": 0}, "night: headlight_half_angle_deg"),
        ({"kind": "night", "headlight_range": -1}, "night: headlight_range"),
        ({"kind": "color_blind", "p0": 1.5}, "color_blind: p0"),
        ({"kind": "color_blind", "d0": 0}, "color_blind: d0"),
        ({"kind": "color_blind", "blind_color": [300, 0, 0]}, "color_blind: blind_color"),
        ({"kind": "color_blind", "blind_color": "red"}, "color_blind: blind_color"),
        ({"kind": "distracted"}, "distracted: give masks"),
        ({"kind": "distracted", "masks": [30, 150]}, "distracted: a mask must be"),
        ({"kind": "distracted", "masks": {"start_deg": 0}}, "distracted: masks must be a list"),
        ({"kind": "distracted", "masks": [[150, 30]]}, "distracted: Sector runs"),
        ({"kind": "distracted", "full": "yes"}, "distracted: full must be"),
        ({"kind": "distracted", "full": True, "grid": [0, 3]}, "distracted: grid"),
    ],
)
def test_invalid_parameters_raise_one_line_errors(spec: dict, message: str) -> None:
    with pytest.raises(ValueError, match=message) as info:
        make_context(spec)
    assert "\n" not in str(info.value)


def test_contexts_are_frozen_and_hashable() -> None:
    ctx = NightContext()
    with pytest.raises(AttributeError):
        ctx.x_tau = 5.0  # type: ignore[misc]
    assert hash(ctx) == hash(NightContext())
    assert NightContext(y_tau=0.3) != NightContext(y_tau=0.31)
    blind = ColorBlindContext()
    blind.detection_probability(ME, at(0, 10, RED))  # fills the memo
    assert blind == ColorBlindContext() and hash(blind) == hash(ColorBlindContext())
