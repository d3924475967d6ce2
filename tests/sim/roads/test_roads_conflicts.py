"""Relations between paths: crossings, merges, diverges, and nothing for opposite lanes."""

from __future__ import annotations

import itertools
import math

import pytest

from sim_server.roads import (
    Edge,
    Overlap,
    Port,
    Route,
    clear_cache,
    conflict_points,
    grid,
    relate,
    single_intersection,
)

WORLD = single_intersection(40, 1)
P = WORLD.intersection_path
ARC_R = 5.25 * math.pi / 2
ARC_L = 8.75 * math.pi / 2


def kinds(a: Route, b: Route) -> list[str]:
    return [c.kind for c in conflict_points(a, b)]


def test_left_turn_crosses_oncoming_straight_once() -> None:
    left, oncoming = P("S", "left"), P("N", "straight")
    rel = relate(left, oncoming)
    assert len(rel.crossings) == 1 and not rel.overlaps
    s_a, s_b = rel.crossings[0]
    pa, pb = left.pose(s_a), oncoming.pose(s_b)
    assert math.dist(pa[:2], pb[:2]) < 1e-9
    assert pa[:2] == pytest.approx((-1.75, 0.0))  # on the southbound lane, mid-junction
    assert 53.0 < s_a < 53.0 + ARC_L  # inside the turn


def test_perpendicular_straights_cross() -> None:
    (crossing,) = relate(P("S", "straight"), P("W", "straight")).crossings
    assert crossing == pytest.approx((58.25, 61.75))  # at (1.75, -1.75)


def test_merge_into_one_exit_lane() -> None:
    # Right from S and straight from W both end on the eastbound lane of the E arm.
    right, straight = P("S", "right"), P("W", "straight")
    (c,) = conflict_points(right, straight)
    assert c.kind == "merge"
    assert (c.s_a, c.s_b) == pytest.approx((53.0 + ARC_R, 67.0))  # at the box edge (7, -1.75)
    assert c.overlap == pytest.approx(Overlap(53.0 + ARC_R, right.length, 67.0))
    assert c.overlap.b_end == pytest.approx(straight.length)
    # and the left turn from N joins the same lane
    assert kinds(P("N", "left"), right) == ["merge"]
    assert kinds(P("N", "left"), straight) == ["merge"]


def test_diverge_from_one_inbound_lane() -> None:
    for a, b in itertools.combinations(["left", "right", "straight"], 2):
        (c,) = conflict_points(P("E", a), P("E", b))
        assert c.kind == "diverge"
        assert (c.s_a, c.s_b) == (0.0, 0.0)
        assert c.overlap == pytest.approx(Overlap(0.0, 53.0, 0.0))


def test_same_path() -> None:
    path = P("W", "left")
    (c,) = conflict_points(path, path)
    assert c.kind == "same"
    assert c.overlap == pytest.approx(Overlap(0.0, path.length, 0.0))


def test_opposite_straights_have_no_relation() -> None:
    assert relate(P("S", "straight"), P("N", "straight")).empty
    assert relate(P("E", "straight"), P("W", "straight")).empty
    assert conflict_points(P("S", "straight"), P("N", "straight")) == []


def test_opposing_left_turns_pass_each_other() -> None:
    assert relate(P("S", "left"), P("N", "left")).empty


def test_relation_is_symmetric() -> None:
    # Computed afresh each way (the cache would otherwise just swap the first answer).
    paths = list(WORLD.intersection_paths.values())
    for a, b in itertools.product(paths, repeat=2):
        clear_cache()
        ab = relate(a, b)
        clear_cache()
        ba = relate(b, a)
        flipped = sorted((sb, sa) for sa, sb in ab.crossings)
        assert [v for pt in flipped for v in pt] == pytest.approx(
            [v for pt in ba.crossings for v in pt]
        )
        swapped = sorted(ov.swapped() for ov in ab.overlaps)
        assert [v for ov in swapped for v in ov] == pytest.approx(
            [v for ov in ba.overlaps for v in ov]
        )


def test_every_relation_point_is_on_both_paths() -> None:
    paths = list(WORLD.intersection_paths.values())
    for a, b in itertools.combinations(paths, 2):
        for c in conflict_points(a, b):
            assert math.dist(a.pose(c.s_a)[:2], b.pose(c.s_b)[:2]) < 1e-6
        for ov in relate(a, b).overlaps:
            for s in (ov.a_start, (ov.a_start + ov.a_end) / 2, ov.a_end):
                pa, pb = a.pose(s), b.pose(ov.b_at(s))
                assert math.dist(pa[:2], pb[:2]) < 1e-6
                assert math.cos(pa[2] - pb[2]) == pytest.approx(1.0)


def test_census_of_the_twelve_intersection_paths() -> None:
    """16 crossing pairs (the classic count), 12 merge pairs (3 flows into each of 4 exit
    lanes), 12 diverge pairs (3 maneuvers from each of 4 inbound lanes); the other 26 pairs of
    the 66 (opposite straights, opposing lefts, ...) do not meet."""
    paths = list(WORLD.intersection_paths.values())
    census: dict[str, int] = {}
    for a, b in itertools.combinations(paths, 2):
        found = kinds(a, b)
        assert len(found) <= 1
        key = found[0] if found else "none"
        census[key] = census.get(key, 0) + 1
    assert census == {"cross": 16, "merge": 12, "diverge": 12, "none": 26}


def test_right_turns_cross_nothing() -> None:
    right = P("S", "right")
    for other in WORLD.intersection_paths.values():
        assert not relate(right, other).crossings


def test_results_are_cached() -> None:
    a, b = P("S", "left"), P("E", "straight")
    assert relate(a, b) is relate(a, b)


def test_grid_paths_can_cross_and_share_several_times() -> None:
    world = grid(2, 2)
    east = world.path(Port((0, 0), Edge.W), ["straight", "straight"])
    north = world.path(Port((1, 0), Edge.S), ["straight", "straight"])
    assert len(relate(east, north).crossings) == 1
    # Around the block's corner: shares the eastbound lane between the two south junctions.
    zig = world.path(Port((0, 0), Edge.S), ["right", "straight"])
    (c,) = [c for c in conflict_points(zig, east) if c.kind != "cross"]
    assert c.kind == "merge"
    assert c.overlap.b_end == pytest.approx(east.length)
