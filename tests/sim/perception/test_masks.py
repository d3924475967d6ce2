"""Sectors and the masked fraction of a car, including the grid's discretisation error."""

from __future__ import annotations

import math
import random

import pytest

from sim_server.perception import (
    FULL_SECTOR,
    CarView,
    Sector,
    fov_masked_fraction,
    masked_fraction,
    sector_from_spec,
)

ORIGIN = CarView(0.0, 0.0, 0.0, id=0)
LEFT = Sector(30, 150)


def at_bearing(deg: float, dist: float, heading_deg: float = 0.0) -> CarView:
    b = math.radians(deg)
    return CarView(dist * math.cos(b), dist * math.sin(b), math.radians(heading_deg), id=1)


def reference_fraction(
    target: CarView, observer: CarView, masks: list[Sector], n: tuple[int, int]
) -> float:
    """Brute force: every grid point through Sector.contains, no bounding-circle shortcut."""
    ch, sh = math.cos(observer.heading), math.sin(observer.heading)
    ct, st = math.cos(target.heading), math.sin(target.heading)
    nx, ny = n
    hidden = 0
    for i in range(nx):
        for j in range(ny):
            u = ((i + 0.5) / nx - 0.5) * target.length
            v = ((j + 0.5) / ny - 0.5) * target.width
            wx = target.x + u * ct - v * st - observer.x
            wy = target.y + u * st + v * ct - observer.y
            fx, fy = wx * ch + wy * sh, wy * ch - wx * sh
            hidden += any(m.contains(fx, fy) for m in masks)
    return hidden / (nx * ny)


def test_sector_contains_bearings() -> None:
    assert LEFT.contains(0.0, 10.0)  # 90°, left
    assert not LEFT.contains(10.0, 0.0)  # ahead
    assert not LEFT.contains(0.0, -10.0)  # right
    assert LEFT.contains(math.cos(math.radians(30)), math.sin(math.radians(30)))  # edge inclusive
    rear = Sector(150, 210)
    assert rear.contains(-10.0, 0.0) and not rear.contains(10.0, 0.0)
    wide = Sector(-135, 135)  # everything but the rear 90°
    assert wide.contains(0.0, 10.0) and wide.contains(10.0, 0.0) and wide.contains(-5, 6)
    assert not wide.contains(-10.0, 0.0)
    ring = Sector(-180, 180, r_min=5, r_max=10)
    assert ring.contains(7.0, 0.0) and not ring.contains(3.0, 0.0) and not ring.contains(11, 0)


def test_sector_validation() -> None:
    with pytest.raises(ValueError, match="counter-clockwise"):
        Sector(150, 30)
    with pytest.raises(ValueError, match="counter-clockwise"):
        Sector(0, 400)
    with pytest.raises(ValueError, match="r_min"):
        Sector(0, 90, r_min=10, r_max=5)
    with pytest.raises(ValueError, match="number"):
        Sector("0", 90)  # type: ignore[arg-type]
    assert FULL_SECTOR.is_full and not LEFT.is_full


def test_sector_from_spec_forms() -> None:
    assert sector_from_spec([30, 150]) == LEFT
    assert sector_from_spec({"start_deg": 30, "end_deg": 150}) == LEFT
    assert sector_from_spec([0, 90, 5, 20]) == Sector(0, 90, 5, 20)
    assert sector_from_spec(LEFT) is LEFT
    assert sector_from_spec(LEFT.to_spec()) == LEFT
    with pytest.raises(ValueError, match="unknown Sector field"):
        sector_from_spec({"start": 0, "end_deg": 90})
    with pytest.raises(ValueError, match="mask must be"):
        sector_from_spec([1])


def test_fully_inside_half_inside_outside() -> None:
    assert masked_fraction(at_bearing(90, 20), ORIGIN, [LEFT]) == 1.0
    assert masked_fraction(at_bearing(0, 20), ORIGIN, [LEFT]) == 0.0
    assert masked_fraction(at_bearing(-90, 20), ORIGIN, [LEFT]) == 0.0
    # The 30° edge runs through the car's centre along its length: half of it is masked.
    assert masked_fraction(at_bearing(30, 20, heading_deg=30), ORIGIN, [LEFT]) == 0.5
    # A range limit across the car's middle: half masked.
    near = Sector(-180, 180, r_max=20)
    assert masked_fraction(at_bearing(0, 20), ORIGIN, [near]) == 0.5
    # "The left half of the view" and a car straight ahead: half.
    assert masked_fraction(at_bearing(0, 15), ORIGIN, [Sector(0, 180)]) == 0.5


def test_no_masks_and_full_mask() -> None:
    assert masked_fraction(at_bearing(90, 20), ORIGIN, []) == 0.0
    for deg in range(-180, 180, 45):
        assert masked_fraction(at_bearing(deg, 20), ORIGIN, [FULL_SECTOR]) == 1.0
    overlapping = CarView(0.5, 0.2, 1.0, id=2)  # observer inside the target's bounding circle
    assert masked_fraction(overlapping, ORIGIN, [FULL_SECTOR]) == 1.0


def test_union_of_adjacent_masks_hides_a_car_on_their_common_edge() -> None:
    masks = [Sector(0, 90), Sector(-90, 0)]
    assert masked_fraction(at_bearing(0, 20), ORIGIN, masks) == 1.0
    assert masked_fraction(at_bearing(0, 20), ORIGIN, masks[:1]) == 0.5


def test_masks_turn_with_the_observer() -> None:
    observer = CarView(3.0, -2.0, math.radians(90), id=0)  # heading north
    # 20 m west of it is on its left.
    west = CarView(-17.0, -2.0, 0.0, id=1)
    east = CarView(23.0, -2.0, 0.0, id=1)
    assert masked_fraction(west, observer, [LEFT]) == 1.0
    assert masked_fraction(east, observer, [LEFT]) == 0.0


def test_known_grid_value_and_its_error() -> None:
    # Car on x from 17.75 to 22.25, mask r <= 19: the 6x4 grid sees 2 of its 6 columns.
    f = masked_fraction(at_bearing(0, 20), ORIGIN, [Sector(-180, 180, r_max=19)])
    assert f == pytest.approx(2 / 6)
    exact = reference_fraction(at_bearing(0, 20), ORIGIN, [Sector(-180, 180, r_max=19)], (900, 4))
    assert exact == pytest.approx((19 - 17.75) / 4.5, abs=0.01)
    assert abs(f - exact) <= 1 / 12


def random_scene(rng: random.Random) -> tuple[CarView, CarView, list[Sector]]:
    observer = CarView(rng.uniform(-5, 5), rng.uniform(-5, 5), rng.uniform(-math.pi, math.pi))
    b = rng.uniform(-math.pi, math.pi)
    d = rng.uniform(1.0, 40.0)
    target = CarView(
        observer.x + d * math.cos(b),
        observer.y + d * math.sin(b),
        rng.uniform(-math.pi, math.pi),
        id=1,
    )
    masks = []
    for _ in range(rng.randint(1, 3)):
        start = rng.uniform(-180, 180)
        span = rng.choice([rng.uniform(5, 180), rng.uniform(180, 359)])
        r_min = rng.choice([0.0, rng.uniform(0, 20)])
        r_max = rng.choice([math.inf, r_min + rng.uniform(2, 30)])
        masks.append(Sector(start, start + span, r_min, r_max))
    return target, observer, masks


def test_fast_path_agrees_with_brute_force_sampling() -> None:
    rng = random.Random(1234)
    for _ in range(2000):
        target, observer, masks = random_scene(rng)
        fast = masked_fraction(target, observer, masks)
        assert fast == pytest.approx(reference_fraction(target, observer, masks, (6, 4)))


def test_discretisation_error_is_bounded() -> None:
    """The 6x4 grid against a 96x40 grid (near-exact) over random poses and masks."""
    rng = random.Random(99)
    errors = []
    for _ in range(400):
        target, observer, masks = random_scene(rng)
        fine = reference_fraction(target, observer, masks, (96, 40))
        if 0.0 < fine < 1.0:
            errors.append(abs(masked_fraction(target, observer, masks) - fine))
    assert len(errors) > 30
    assert max(errors) <= 1 / 8  # the along-the-car bound 1/(2·ny)
    assert sum(errors) / len(errors) <= 0.03
    # Coarser grids, when asked for, are coarser but follow the same rule.
    target = at_bearing(30, 20, heading_deg=30)
    assert masked_fraction(target, ORIGIN, [LEFT], grid=(2, 2)) == 0.5


def test_rotating_the_scene_keeps_the_fraction() -> None:
    rng = random.Random(5)
    for _ in range(200):
        target, observer, masks = random_scene(rng)
        a = rng.uniform(-math.pi, math.pi)
        ca, sa = math.cos(a), math.sin(a)

        def rot(c: CarView, ca: float = ca, sa: float = sa, a: float = a) -> CarView:
            return CarView(c.x * ca - c.y * sa, c.x * sa + c.y * ca, c.heading + a, id=c.id)

        f0 = masked_fraction(target, observer, masks)
        f1 = masked_fraction(rot(target), rot(observer), masks)
        # Sample points on a mask edge may flip under rounding: allow one point.
        assert abs(f0 - f1) <= 1 / 24 + 1e-12


def test_fov_masked_fraction() -> None:
    assert fov_masked_fraction([FULL_SECTOR], 50) == pytest.approx(1.0)
    assert fov_masked_fraction([LEFT], 50) == pytest.approx(120 / 360, abs=1e-3)
    assert fov_masked_fraction([Sector(0, 180)], 50, -45, 45) == pytest.approx(0.5, abs=1e-3)
    # A ring from 25 to 50 m is 3/4 of the disc's area; overlaps count once.
    ring = [Sector(-180, 180, r_min=25), Sector(0, 90, r_min=30, r_max=80)]
    assert fov_masked_fraction(ring, 50) == pytest.approx(0.75, abs=1e-3)
    # Masks beyond the sensing radius hide nothing that matters.
    assert fov_masked_fraction([Sector(-180, 180, r_min=60)], 50) == 0.0
