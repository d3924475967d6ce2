"""Property tests: paths stay on the road, and sections agree with next_change."""

from __future__ import annotations

import math

from hypothesis import given, settings
from hypothesis import strategies as st

from sim_server.roads import RoadMap, Route, conflict_points, grid, single_intersection, t_junction


def _map_paths(world: RoadMap) -> list[tuple[RoadMap, Route]]:
    return [(world, p) for entry in world.entries for p in world.all_paths(entry).values()]


MAPS: list[RoadMap] = [
    single_intersection(40, 1),
    single_intersection(arm_cells=0),
    single_intersection(25, 2, box_half_width=5.0),
    t_junction(),
    t_junction(closed="W"),
    grid(2, 2),
    grid(3, 1),
]
CASES = [case for world in MAPS for case in _map_paths(world)]
EDGE = 1e-6  # metres: points on a polygon's boundary count as on the road


def on_polygon(x: float, y: float, poly: tuple[tuple[float, float], ...]) -> bool:
    """Point in (or within EDGE of) a convex counter-clockwise polygon."""
    for (x0, y0), (x1, y1) in zip(poly, poly[1:] + poly[:1], strict=True):
        cross = (x1 - x0) * (y - y0) - (y1 - y0) * (x - x0)
        if cross < -EDGE * math.hypot(x1 - x0, y1 - y0):
            return False
    return True


def on_road(world: RoadMap, x: float, y: float) -> bool:
    return any(on_polygon(x, y, poly) for poly in world.surface)


def test_on_road_rejects_the_verge() -> None:
    world = MAPS[0]
    assert on_road(world, 1.75, -50.0)
    assert on_road(world, 3.5, -50.0)  # the kerb itself
    assert not on_road(world, 3.6, -50.0)
    assert not on_road(world, 10.0, 10.0)  # between two arms, outside the box


case_index = st.integers(0, len(CASES) - 1)
fraction = st.floats(0.0, 1.0)


@settings(max_examples=400, deadline=None)
@given(case_index, fraction)
def test_pose_stays_on_the_road(index: int, u: float) -> None:
    world, path = CASES[index]
    x, y, _ = path.pose(u * path.length)
    assert on_road(world, x, y)


@settings(max_examples=400, deadline=None)
@given(case_index, fraction, st.sampled_from([-1.0, 1.0]))
def test_whole_lane_width_stays_on_the_road(index: int, u: float, side: float) -> None:
    """Both lane edges, not just the centreline: the lane fits on the drawn road."""
    world, path = CASES[index]
    x, y, h = path.pose(u * path.length)
    half = world.lane_width / 2.0
    assert on_road(world, x - side * half * math.sin(h), y + side * half * math.cos(h))


@settings(max_examples=300, deadline=None)
@given(case_index, st.floats(-20.0, 200.0))
def test_next_change_agrees_with_section(index: int, s: float) -> None:
    _, path = CASES[index]
    here = path.section(s)
    change = path.next_change(s)
    if change is None:
        assert path.section(s + 1e3) is here
        return
    s_change, new = change
    assert s_change > s
    assert new is not here
    assert path.section(s_change) is new
    assert path.section((s + s_change) / 2) is here


grid_paths = [p for w, p in CASES if w is MAPS[5]]


@settings(max_examples=200, deadline=None)
@given(st.sampled_from(grid_paths), st.sampled_from(grid_paths))
def test_conflict_points_lie_on_both_paths(a: Route, b: Route) -> None:
    for c in conflict_points(a, b):
        pa, pb = a.pose(c.s_a), b.pose(c.s_b)
        assert math.dist(pa[:2], pb[:2]) < 1e-6
        if c.kind == "cross":
            assert abs(math.sin(pa[2] - pb[2])) > 1e-3
        else:
            assert math.cos(pa[2] - pb[2]) > 0.999999
