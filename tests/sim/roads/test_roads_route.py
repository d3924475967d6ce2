"""Paths: continuity, arc length, sections, extrapolation, right-hand traffic."""

from __future__ import annotations

import copy
import math
import pickle

import numpy as np
import pytest

from sim_server.roads import Arc, Line, Route, Section, grid, single_intersection, t_junction


def all_map_paths() -> list[Route]:
    paths = list(single_intersection(40, 1).intersection_paths.values())
    paths += list(t_junction().intersection_paths.values())
    world = grid(2, 2)
    for entry in world.entries:
        paths += list(world.all_paths(entry).values())
    return paths


@pytest.fixture(scope="module")
def paths() -> list[Route]:
    return all_map_paths()


def test_segments_join_in_position_and_heading(paths: list[Route]) -> None:
    for path in paths:
        for s0, seg in zip(path.segment_starts[1:], path.segments[1:], strict=True):
            before = path.pose(s0 - 1e-9)
            at = path.pose(s0)
            assert math.dist(before[:2], at[:2]) < 1e-6
            assert abs(before[2] - at[2]) < 1e-6  # continuous, not wrapped
            assert at == pytest.approx(seg.start_pose, abs=1e-9)


def test_pose_moves_one_metre_per_metre(paths: list[Route]) -> None:
    for path in paths:
        samples = path.sample(0.05)
        steps = np.hypot(*np.diff(samples[:, :2], axis=0).T)
        assert steps.max() <= 0.05 + 1e-9
        # chord <= arc, and nearly equal at this spacing
        assert steps.sum() == pytest.approx(path.length, rel=1e-4)
        assert np.abs(np.diff(samples[:, 2])).max() < 0.05 / 5.0


def test_length_is_the_sum_of_segments(paths: list[Route]) -> None:
    for path in paths:
        assert path.length == pytest.approx(sum(seg.length for seg in path.segments))


def test_collinear_pieces_are_fused() -> None:
    world = single_intersection(40, 1)
    straight = world.intersection_path("S", "straight")
    assert len(straight.segments) == 1  # three cells, one line
    assert [type(s) for s in world.intersection_path("S", "left").segments] == [Line, Arc, Line]


def test_right_hand_traffic_and_heading_convention() -> None:
    world = single_intersection(40, 1)
    north = world.intersection_path("S", "straight")
    x, y, h = north.pose(10.0)
    assert x == pytest.approx(1.75)  # northbound drives on the east side
    assert y == pytest.approx(-50.0)
    assert h == pytest.approx(math.pi / 2)  # heading counter-clockwise from east
    east = world.intersection_path("W", "straight")
    assert east.pose(10.0) == pytest.approx((-50.0, -1.75, 0.0))  # eastbound: south side
    west = world.intersection_path("E", "straight")
    assert west.pose(10.0)[1] == pytest.approx(1.75)
    south = world.intersection_path("N", "straight")
    assert south.pose(10.0)[0] == pytest.approx(-1.75)


def test_turns_turn_the_right_way() -> None:
    world = single_intersection(40, 1)
    left = world.intersection_path("S", "left")
    right = world.intersection_path("S", "right")
    assert left.end_pose[2] - left.start_pose[2] == pytest.approx(math.pi / 2)
    assert right.end_pose[2] - right.start_pose[2] == pytest.approx(-math.pi / 2)


def test_sections_on_turns() -> None:
    world = single_intersection(40, 1)
    left = world.intersection_path("S", "left")
    arc = 8.75 * math.pi / 2
    assert left.spans == (
        (0.0, 53.0, Section.STRAIGHT),
        (53.0, pytest.approx(53.0 + arc), Section.LEFT),
        (pytest.approx(53.0 + arc), pytest.approx(106.0 + arc), Section.STRAIGHT),
    )
    assert left.section(52.9) is Section.STRAIGHT
    assert left.section(53.0) is Section.LEFT  # half-open spans
    assert left.section(53.0 + arc / 2) is Section.LEFT
    assert left.section(53.0 + arc + 0.1) is Section.STRAIGHT
    assert left.section(-5.0) is Section.STRAIGHT
    assert left.section(500.0) is Section.STRAIGHT
    right = world.intersection_path("E", "right")
    assert right.section(55.0) is Section.RIGHT
    straight = world.intersection_path("N", "straight")
    assert {straight.section(s) for s in range(-5, 130)} == {Section.STRAIGHT}


def test_next_change() -> None:
    world = single_intersection(40, 1)
    right = world.intersection_path("S", "right")
    arc = 5.25 * math.pi / 2
    assert right.next_change(0.0) == (53.0, Section.RIGHT)
    assert right.next_change(-10.0) == (53.0, Section.RIGHT)
    change, section = right.next_change(53.0)  # inside the turn: where it ends
    assert change == pytest.approx(53.0 + arc) and section is Section.STRAIGHT
    assert right.next_change(60.0)[0] == pytest.approx(53.0 + arc)
    assert right.next_change(53.0 + arc + 1.0) is None
    assert world.intersection_path("W", "straight").next_change(0.0) is None


def test_extrapolates_beyond_both_ends() -> None:
    path = single_intersection(40, 1).intersection_path("S", "right")  # ends eastbound
    x, y, h = path.end_pose
    assert path.pose(path.length + 5.0) == pytest.approx((x + 5.0, y, h))
    x0, y0, h0 = path.start_pose
    assert path.pose(-3.0) == pytest.approx((x0, y0 - 3.0, h0))


def test_path_is_immutable_and_copies_are_equal() -> None:
    path = single_intersection().intersection_path("S", "left")
    with pytest.raises(AttributeError):
        path.length = 3.0  # type: ignore[misc]
    assert copy.deepcopy(path) is path
    clone = pickle.loads(pickle.dumps(path))
    assert clone == path and hash(clone) == hash(path)
    assert path != single_intersection().intersection_path("S", "right")
    assert {path: 1}[clone] == 1


def test_segments_must_join() -> None:
    with pytest.raises(ValueError, match="do not join"):
        Route([Line(0, 0, 0, 10), Line(10, 1, 0, 10)], "broken")
    with pytest.raises(ValueError, match="do not join"):
        Route([Line(0, 0, 0, 10), Line(10, 0, 0.5, 10)], "kinked")
    with pytest.raises(ValueError):
        Route([], "empty")


def test_headings_unwrap_across_pi() -> None:
    # West, then a left turn to south: heading goes pi -> 3 pi / 2, not pi -> -pi / 2.
    arc = Arc(0.0, 0.0, math.pi, 5.0, math.pi / 2)
    x, y, _ = arc.end_pose
    path = Route([Line(10.0, 0.0, math.pi, 10.0), arc, Line(x, y, -math.pi / 2, 10.0)], "unwrap")
    assert path.end_pose[2] == pytest.approx(3 * math.pi / 2)


def test_sample_includes_both_ends() -> None:
    path = single_intersection().intersection_path("N", "left")
    pts = path.sample(7.0)
    assert pts.shape[1] == 3
    assert tuple(pts[0]) == pytest.approx(path.start_pose)
    assert tuple(pts[-1]) == pytest.approx(path.end_pose)
