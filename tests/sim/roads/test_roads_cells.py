"""Cells: which movements each type offers, where its lanes are, and how rotation acts."""

from __future__ import annotations

import math

import pytest

from sim_server.roads import (
    Arc,
    Edge,
    FourWayCell,
    Line,
    Maneuver,
    Section,
    StraightCell,
    TCell,
)


def movements(cell) -> set[tuple[str, str, str]]:
    return {(p.entry.name, p.exit.name, p.maneuver.value) for p in cell.pieces}


def test_edges_rotate_counter_clockwise() -> None:
    assert Edge.E.rotated(1) is Edge.N
    assert Edge.S.rotated(1) is Edge.E
    assert Edge.N.opposite is Edge.S
    assert Edge.parse("w") is Edge.W


def test_maneuver_between_edges() -> None:
    # Entering through S means driving north: E is to the right, W to the left.
    assert Maneuver.between(Edge.S, Edge.N) is Maneuver.STRAIGHT
    assert Maneuver.between(Edge.S, Edge.E) is Maneuver.RIGHT
    assert Maneuver.between(Edge.S, Edge.W) is Maneuver.LEFT
    assert Maneuver.between(Edge.S, Edge.S) is None
    assert Maneuver.parse("L") is Maneuver.LEFT
    assert Maneuver.parse(Section.RIGHT) is Maneuver.RIGHT


def test_straight_cell_runs_east_west_then_rotates() -> None:
    cell = StraightCell(0, 0)
    assert cell.arms == {Edge.E, Edge.W}
    assert movements(cell) == {("E", "W", "straight"), ("W", "E", "straight")}
    assert StraightCell(0, 0, rotation=1).arms == {Edge.N, Edge.S}
    assert StraightCell(0, 0, rotation=5).rotation == 1


def test_straight_cell_lanes_keep_right() -> None:
    cell = StraightCell(2, 0)  # centred on (80, 0)
    by_entry = {p.entry: p for p in cell.pieces}
    eastbound = by_entry[Edge.W].segments
    assert len(eastbound) == 1 and isinstance(eastbound[0], Line)
    assert eastbound[0].start_pose == (60.0, -1.75, 0.0)  # south lane, driving east
    assert eastbound[0].end_pose == pytest.approx((100.0, -1.75, 0.0))
    westbound = by_entry[Edge.E].segments[0]
    assert westbound.start_pose[:2] == (100.0, 1.75)  # north lane, driving west


def test_four_way_offers_twelve_movements_no_u_turns() -> None:
    cell = FourWayCell(0, 0)
    assert len(cell.pieces) == 12
    assert all(p.entry != p.exit for p in cell.pieces)
    for entry in Edge:
        assert {p.maneuver for p in cell.pieces_from(entry)} == set(Maneuver)


def test_t_cell_closed_north_and_rotated() -> None:
    cell = TCell(0, 0)
    assert cell.arms == {Edge.E, Edge.S, Edge.W}
    assert movements(cell) == {
        ("E", "W", "straight"),
        ("E", "S", "left"),
        ("W", "E", "straight"),
        ("W", "S", "right"),
        ("S", "E", "right"),
        ("S", "W", "left"),
    }
    assert TCell(0, 0, rotation=1).arms == {Edge.N, Edge.S, Edge.E}  # closed side west


def test_junction_piece_geometry() -> None:
    cell = FourWayCell(0, 0)  # 40 m, box half-width 7, lanes 3.5
    pieces = {(p.entry, p.maneuver): p for p in cell.pieces}
    right = pieces[(Edge.S, Maneuver.RIGHT)]
    approach, turn, departure = right.segments
    assert approach.start_pose[:2] == (1.75, -20.0)
    assert approach.length == 13.0
    assert isinstance(turn, Arc) and turn.radius == 5.25 and turn.sweep < 0
    assert turn.centre == pytest.approx((7.0, -7.0))
    assert departure.start_pose[:2] == (7.0, -1.75)
    assert right.section is Section.RIGHT
    assert right.length == pytest.approx(26.0 + 5.25 * math.pi / 2)
    left = pieces[(Edge.S, Maneuver.LEFT)]
    assert left.segments[1].radius == 8.75
    assert left.segments[1].centre == pytest.approx((-7.0, -7.0))
    assert left.section is Section.LEFT
    straight = pieces[(Edge.S, Maneuver.STRAIGHT)]
    assert straight.section is Section.STRAIGHT
    assert straight.length == pytest.approx(40.0)


def test_box_half_width_is_configurable_and_checked() -> None:
    cell = FourWayCell(0, 0, box_half_width=10.0)
    assert cell.right_turn_radius == 8.25 and cell.left_turn_radius == 11.75
    with pytest.raises(ValueError, match="box_half_width"):
        FourWayCell(0, 0, box_half_width=3.0)
    with pytest.raises(ValueError, match="box_half_width"):
        FourWayCell(0, 0, box_half_width=25.0)


def test_surfaces_cover_box_and_arms() -> None:
    four = FourWayCell(1, 1)
    assert len(four.surface) == 5  # the box and four arms
    assert len(TCell(0, 0).surface) == 4
    (rect,) = StraightCell(0, 0, rotation=1).surface
    xs, ys = zip(*rect, strict=True)
    assert (min(xs), max(xs), min(ys), max(ys)) == (-3.5, 3.5, -20.0, 20.0)
    for poly in four.surface:
        assert _signed_area(poly) > 0  # counter-clockwise


def _signed_area(poly) -> float:
    return 0.5 * sum(
        x0 * y1 - x1 * y0 for (x0, y0), (x1, y1) in zip(poly, poly[1:] + poly[:1], strict=True)
    )
