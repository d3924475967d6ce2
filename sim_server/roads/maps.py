"""Ready-made maps: the experiments' single intersection, a T-junction, and grids.

The junction maps are also registered by name (``four_way``, ``t_junction``, and
``grid_junction``, one junction of a grid), which is how a scenario picks its map
(``ScenarioConfig.map``). A map of your own is a function returning a :class:`JunctionMap`,
registered with ``@register_map("name")`` in a module the scenario file names in ``plugins``;
it is called with ``cell_size``, ``arm_cells`` and the scenario's ``map_options`` as keyword
arguments.

In :func:`single_intersection` and :func:`t_junction` the junction is cell (0, 0), centred on
the origin, with ``arm_cells`` straight cells on each arm; arms are named by compass ("N",
"E", "S", "W"). The straight path across ``single_intersection(40, 1)`` is 120 m: 1.5 cells of
approach, 1.5 cells of exit.
"""

from __future__ import annotations

import inspect
from collections.abc import Callable, Iterable
from functools import cached_property
from typing import Any

from sim_server.config import is_int

from .cells import Cell, Edge, FourWayCell, JunctionCell, Maneuver, StraightCell, TCell
from .network import ManeuverLike, Port, RoadMap
from .route import Route

ArmName = str
"""A compass letter: "N", "E", "S" or "W"."""


class JunctionMap(RoadMap):
    """A road map around one junction cell, whose arms are addressed by compass name.

    Each arm is the straight line of cells from the junction to the map's boundary. Paths
    between arms are named "<from arm>-<maneuver>", e.g. "S-left" (the car coming from the
    south, i.e. driving north, turning left towards the west); where an arm crosses another
    junction (a grid), the path goes straight across it.
    """

    def __init__(self, cells: Iterable[Cell], junction: JunctionCell, arm_cells: int) -> None:
        super().__init__(cells)
        self.junction = junction
        self.arm_cells = arm_cells  # the builder's straight cells per outer arm (provenance)

    @property
    def arms(self) -> tuple[ArmName, ...]:
        """The junction's arms in compass order N, E, S, W (those it has)."""
        return tuple(e.name for e in _COMPASS if self.junction.has_arm(e))

    def _arm(self, edge: Edge) -> list[Cell]:
        """The cells of an arm, from the junction outwards to the boundary."""
        dx, dy = edge.vector
        i, j = self.junction.index
        cells = []
        while (i + dx, j + dy) in self.cells:
            i, j = i + dx, j + dy
            cells.append(self.cells[(i, j)])
        return cells

    def _crossings(self, edge: Edge, inwards: bool) -> int:
        """How many cells of an arm offer a choice to a car on it (other junctions), driving
        towards the junction (``inwards``) or away from it."""
        entered_by = edge if inwards else edge.opposite
        return sum(len(cell.pieces_from(entered_by)) > 1 for cell in self._arm(edge))

    def arm_entry(self, arm: ArmName | Edge) -> Port:
        """The map entry at the far end of ``arm``: its outermost cell's outer edge."""
        edge = Edge.parse(arm)
        if not self.junction.has_arm(edge):
            raise ValueError(f"the junction has no {edge.name} arm (arms: {self.arms})")
        cells = self._arm(edge)
        return Port(cells[-1].index if cells else self.junction.index, edge)

    def exit_arm(self, from_arm: ArmName | Edge, maneuver: ManeuverLike) -> ArmName:
        """The arm a car coming from ``from_arm`` leaves by after ``maneuver``."""
        entry = Edge.parse(from_arm)
        wanted = Maneuver.parse(maneuver)
        for piece in self.junction.pieces_from(entry):
            if piece.maneuver is wanted:
                return piece.exit.name
        raise ValueError(f"no {wanted.value} from the {entry.name} arm of this junction")

    def intersection_path(self, from_arm: ArmName | Edge, maneuver: ManeuverLike) -> Route:
        """The path from the far end of ``from_arm``'s inbound lane, through the junction, to
        the far end of the exit arm's outbound lane. Cached: the same Route object each time."""
        edge = Edge.parse(from_arm)
        m = Maneuver.parse(maneuver)
        entry = self.arm_entry(edge)
        exit_edge = Edge.parse(self.exit_arm(edge, m))
        before = [Maneuver.STRAIGHT] * self._crossings(edge, inwards=True)
        after = [Maneuver.STRAIGHT] * self._crossings(exit_edge, inwards=False)
        return self.path(entry, (*before, m, *after), name=f"{edge.name}-{m.value}")

    @cached_property
    def intersection_paths(self) -> dict[tuple[ArmName, Maneuver], Route]:
        """Every (from arm, maneuver) the junction offers, with its path."""
        return {
            (arm, piece.maneuver): self.intersection_path(arm, piece.maneuver)
            for arm in self.arms
            for piece in self.junction.pieces_from(Edge.parse(arm))
        }


_COMPASS = (Edge.N, Edge.E, Edge.S, Edge.W)


def single_intersection(
    cell_size: float = 40.0,
    arm_cells: int = 1,
    *,
    lane_width: float = 3.5,
    box_half_width: float = 7.0,
) -> JunctionMap:
    """The experiments' map: a four-way junction at the origin with ``arm_cells`` straight
    cells on each arm (0: the junction cell alone)."""
    junction = FourWayCell(
        0, 0, cell_size=cell_size, lane_width=lane_width, box_half_width=box_half_width
    )
    return _junction_map(junction, arm_cells)


def t_junction(
    cell_size: float = 40.0,
    arm_cells: int = 1,
    *,
    closed: ArmName | Edge = "N",
    lane_width: float = 3.5,
    box_half_width: float = 7.0,
) -> JunctionMap:
    """A T-junction at the origin whose wall faces ``closed`` (default north: arms E, S, W),
    with ``arm_cells`` straight cells on each of its three arms."""
    rotation = (Edge.parse(closed) - Edge.N) % 4
    junction = TCell(
        0,
        0,
        rotation,
        cell_size=cell_size,
        lane_width=lane_width,
        box_half_width=box_half_width,
    )
    return _junction_map(junction, arm_cells)


def grid(
    n: int,
    m: int,
    *,
    cell_size: float = 40.0,
    lane_width: float = 3.5,
    box_half_width: float = 7.0,
) -> RoadMap:
    """``n`` columns (eastwards, i = 0..n-1) by ``m`` rows (northwards, j = 0..m-1) of
    adjacent four-way junctions; the outer arms are the map's entries."""
    if n < 1 or m < 1:
        raise ValueError(f"a grid needs n, m >= 1, got {n} x {m}")
    return RoadMap(
        FourWayCell(i, j, cell_size=cell_size, lane_width=lane_width, box_half_width=box_half_width)
        for i in range(n)
        for j in range(m)
    )


def grid_junction(
    cell_size: float = 40.0,
    arm_cells: int = 1,
    *,
    columns: int = 3,
    rows: int = 3,
    focus: tuple[int, int] | list[int] = (1, 1),
    lane_width: float = 3.5,
    box_half_width: float = 7.0,
) -> JunctionMap:
    """A grid of ``columns`` x ``rows`` adjacent four-way junctions with ``arm_cells``
    straight cells beyond each outer arm, seen from the junction ``focus`` (column, row), where
    the team meets its traffic. The other junctions are crossed straight: larger maps of
    connected cells, with the experiment's question at one of their junctions."""
    if not all(is_int(x, 1) for x in (columns, rows)):
        raise ValueError(f"columns and rows must be integers >= 1, got {columns!r} x {rows!r}")
    if not (isinstance(focus, tuple | list) and len(focus) == 2 and all(map(is_int, focus))):
        raise ValueError(f"focus must be [column, row], two integers >= 0, got {focus!r}")
    fi, fj = focus
    if not (fi < columns and fj < rows):
        raise ValueError(f"focus {tuple(focus)} is outside the {columns} x {rows} grid")
    if arm_cells < 0:
        raise ValueError(f"arm_cells must be >= 0, got {arm_cells}")
    kw = {"cell_size": cell_size, "lane_width": lane_width}
    junctions = {
        (i, j): FourWayCell(i, j, box_half_width=box_half_width, **kw)
        for i in range(columns)
        for j in range(rows)
    }
    cells: list[Cell] = list(junctions.values())
    for k in range(1, arm_cells + 1):
        for j in range(rows):  # east-west arms
            cells += [StraightCell(-k, j, 0, **kw), StraightCell(columns - 1 + k, j, 0, **kw)]
        for i in range(columns):  # north-south arms
            cells += [StraightCell(i, -k, 1, **kw), StraightCell(i, rows - 1 + k, 1, **kw)]
    return JunctionMap(cells, junctions[(fi, fj)], arm_cells)


MapBuilder = Callable[..., JunctionMap]
_MAPS: dict[str, MapBuilder] = {}


def register_map(name: str) -> Callable[[MapBuilder], MapBuilder]:
    """Register a junction-map builder under ``name`` (a decorator). A second, different
    builder under a taken name is an error; the same one again (a reloaded module) replaces it."""

    def register(builder: MapBuilder) -> MapBuilder:
        old = _MAPS.get(name)
        where = (builder.__module__, builder.__qualname__)
        if old is not None and (old.__module__, old.__qualname__) != where:  # a reload is fine
            raise ValueError(
                f"map {name!r} is registered already (by {old.__module__}.{old.__qualname__})"
            )
        _MAPS[name] = builder
        return builder

    return register


def map_names() -> list[str]:
    return sorted(_MAPS)


def build_map(name: str, **options: Any) -> JunctionMap:
    """The registered map ``name`` built with ``options``; a bad name or option is a one-line
    ValueError that lists what is known."""
    builder = _MAPS.get(name)
    if builder is None:
        raise ValueError(f"unknown map {name!r}; maps: {map_names()}")
    try:
        inspect.signature(builder).bind(**options)
    except TypeError as exc:
        params = list(inspect.signature(builder).parameters)
        raise ValueError(f"map {name!r}: {exc}; its parameters: {params}") from None
    try:
        road_map = builder(**options)
    except (TypeError, ValueError) as exc:  # a badly typed option, or one out of range
        raise ValueError(f"map {name!r}: {exc}") from None
    if not isinstance(road_map, JunctionMap):
        raise ValueError(f"map {name!r} built a {type(road_map).__name__}, not a JunctionMap")
    return road_map


register_map("four_way")(single_intersection)
register_map("t_junction")(t_junction)
register_map("grid_junction")(grid_junction)


def _junction_map(junction: JunctionCell, arm_cells: int) -> JunctionMap:
    if arm_cells < 0:
        raise ValueError(f"arm_cells must be >= 0, got {arm_cells}")
    cells: list[Cell] = [junction]
    for edge in sorted(junction.arms):
        dx, dy = edge.vector
        rotation = 0 if dy == 0 else 1  # StraightCell runs east-west at rotation 0
        for k in range(1, arm_cells + 1):
            cells.append(
                StraightCell(
                    junction.i + k * dx,
                    junction.j + k * dy,
                    rotation,
                    cell_size=junction.cell_size,
                    lane_width=junction.lane_width,
                )
            )
    return JunctionMap(cells, junction, arm_cells)


__all__ = [
    "ArmName",
    "JunctionMap",
    "build_map",
    "grid",
    "grid_junction",
    "map_names",
    "register_map",
    "single_intersection",
    "t_junction",
]
