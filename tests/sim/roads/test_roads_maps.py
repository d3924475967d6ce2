"""Maps: cells connect only where lanes match; paths chain pieces across cells."""

from __future__ import annotations

import math

import pytest

from sim_server.roads import (
    Edge,
    FourWayCell,
    Maneuver,
    Port,
    RoadMap,
    StraightCell,
    TCell,
    grid,
    grid_junction,
    single_intersection,
    t_junction,
)

RIGHT = 26.0 + 5.25 * math.pi / 2  # one junction cell, right turn
LEFT = 26.0 + 8.75 * math.pi / 2


def test_single_intersection_layout() -> None:
    world = single_intersection(40, 1)
    assert len(world.cells) == 5
    assert world.arms == ("N", "E", "S", "W")
    assert world.bounds == (-60.0, -60.0, 60.0, 60.0)
    assert len(world.entries) == 4
    assert world.arm_entry("S") == Port((0, -1), Edge.S)


@pytest.mark.parametrize(
    ("maneuver", "length", "exit_arm"),
    [("straight", 120.0, "N"), ("right", 80.0 + RIGHT, "E"), ("left", 80.0 + LEFT, "W")],
)
def test_intersection_path_lengths(maneuver: str, length: float, exit_arm: str) -> None:
    world = single_intersection(40, 1)
    for arm in world.arms:
        path = world.intersection_path(arm, maneuver)
        assert path.length == pytest.approx(length, abs=1e-9)
        assert path.name == f"{arm}-{maneuver}"
    assert world.exit_arm("S", maneuver) == exit_arm


def test_intersection_path_ends_at_far_ends_of_arms() -> None:
    world = single_intersection(40, 1)
    path = world.intersection_path("S", "left")
    assert path.start_pose[:2] == pytest.approx((1.75, -60.0))
    assert path.end_pose[:2] == pytest.approx((-60.0, 1.75))
    assert path.cells == ((0, -1), (0, 0), (-1, 0))
    assert world.intersection_path("S", "left") is path  # cached


def test_one_cell_map() -> None:
    world = single_intersection(arm_cells=0)
    assert len(world.cells) == 1
    assert world.intersection_path("W", "straight").length == pytest.approx(40.0)
    assert world.intersection_path("W", "right").length == pytest.approx(RIGHT)


def test_longer_arms() -> None:
    world = single_intersection(30, 2)
    assert world.intersection_path("E", "straight").length == pytest.approx(5 * 30.0)


def test_twelve_intersection_paths() -> None:
    paths = single_intersection().intersection_paths
    assert len(paths) == 12
    assert len(set(paths.values())) == 12


def test_t_junction_map() -> None:
    world = t_junction()
    assert world.arms == ("E", "S", "W")
    assert len(world.cells) == 4
    assert len(world.intersection_paths) == 6
    assert world.intersection_path("S", "left").end_pose[:2] == pytest.approx((-60.0, 1.75))
    with pytest.raises(ValueError, match="no straight"):
        world.intersection_path("S", "straight")
    with pytest.raises(ValueError, match="no N arm"):
        world.intersection_path("N", "left")
    assert t_junction(closed="E").arms == ("N", "S", "W")


def test_grid_builds_and_routes() -> None:
    world = grid(2, 2)
    assert len(world.cells) == 4
    assert len(world.entries) == 8
    entry = Port((0, 0), Edge.W)  # eastbound into the south-west junction
    path = world.path(entry, ["straight", "straight"])
    assert path.length == pytest.approx(80.0)
    assert path.cells == ((0, 0), (1, 0))
    around = world.path(entry, ["left", "right", "straight"])
    assert around.cells == ((0, 0), (0, 1), (1, 1))
    assert around.end_pose[:2] == pytest.approx((60.0, 40.0 - 1.75))


def test_all_paths_reach_the_boundary_without_revisiting() -> None:
    world = grid(2, 2)
    entry = Port((0, 0), Edge.W)
    routes = world.all_paths(entry)
    assert (Maneuver.RIGHT,) in routes  # straight off the map southwards
    for route, path in routes.items():
        assert len(set(path.cells)) == len(path.cells)
        assert world.path(entry, route) is path
        x, y, _ = path.end_pose
        x0, y0, x1, y1 = world.bounds
        assert min(abs(x - x0), abs(x - x1), abs(y - y0), abs(y - y1)) < 1e-9
    assert len(world.all_paths(entry, max_cells=1)) == 1


def test_all_paths_of_single_intersection() -> None:
    world = single_intersection()
    routes = world.all_paths(world.arm_entry("N"))
    assert set(routes) == {(m,) for m in Maneuver}


def test_straight_cells_consume_no_maneuver() -> None:
    world = single_intersection(40, 3)
    assert world.path(world.arm_entry("E"), ["left"]).length == pytest.approx(240.0 + LEFT)


def test_route_errors() -> None:
    world = single_intersection()
    entry = world.arm_entry("S")
    with pytest.raises(ValueError, match="runs out of maneuvers"):
        world.path(entry, [])
    with pytest.raises(ValueError, match="unused"):
        world.path(entry, ["left", "left"])
    with pytest.raises(ValueError, match="no arm"):
        world.path(Port((0, 1), Edge.E), ["left"])


def test_mismatched_neighbours_raise_naming_cells_and_edge() -> None:
    # A north-south straight east of the junction: the junction's E arm meets a wall.
    cells = [FourWayCell(0, 0), StraightCell(1, 0, rotation=1)]
    with pytest.raises(ValueError) as err:
        RoadMap(cells)
    message = str(err.value)
    assert "FourWayCell at (0, 0)" in message
    assert "StraightCell at (1, 0)" in message
    assert "E edge" in message


def test_mismatch_found_from_the_wall_side_too() -> None:
    # A T closed to the south sits north of a four-way: the four-way's N arm hits its wall.
    with pytest.raises(ValueError, match=r"FourWayCell at \(0, 0\).*N edge.*TCell at \(0, 1\)"):
        RoadMap([TCell(0, 1, rotation=2), FourWayCell(0, 0)])


def test_walls_may_face_walls() -> None:
    # Two parallel east-west roads, side by side: their facing edges are both walls.
    world = RoadMap([StraightCell(0, 0), StraightCell(0, 1)])
    assert len(world.entries) == 4


def test_duplicate_and_inconsistent_cells_raise() -> None:
    with pytest.raises(ValueError, match="two cells"):
        RoadMap([StraightCell(0, 0), FourWayCell(0, 0)])
    with pytest.raises(ValueError, match="cell_size"):
        RoadMap([FourWayCell(0, 0), StraightCell(1, 0, cell_size=30.0)])
    with pytest.raises(ValueError, match="at least one"):
        RoadMap([])


def test_a_grid_junction_routes_straight_across_the_other_junctions() -> None:
    world = grid_junction(40.0, 1, columns=2, rows=1, focus=(1, 0))
    assert world.arms == ("N", "E", "S", "W")
    assert world.arm_entry("W") == Port((-1, 0), Edge.W)  # beyond the junction at (0, 0)
    assert world.arm_entry("S") == Port((1, -1), Edge.S)
    left = world.intersection_path("S", "left")  # exits west, across the junction at (0, 0)
    assert left.cells == ((1, -1), (1, 0), (0, 0), (-1, 0))
    assert left.length == pytest.approx(120.0 + LEFT, abs=1e-9)
    assert world.intersection_path("S", "right").cells == ((1, -1), (1, 0), (2, 0))
    assert world.intersection_path("W", "straight").cells == ((-1, 0), (0, 0), (1, 0), (2, 0))
    assert len(world.intersection_paths) == 12
    with pytest.raises(ValueError, match=r"focus \(2, 0\) is outside the 2 x 1 grid"):
        grid_junction(columns=2, rows=1, focus=(2, 0))
