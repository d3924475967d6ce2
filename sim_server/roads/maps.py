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
import math
from collections.abc import Callable, Iterable
from functools import cached_property
from typing import Any

from sim_server.config import is_int, register_named

from .cells import Cell, CellIndex, Edge, FourWayCell, JunctionCell, Maneuver, StraightCell, TCell
from .conflicts import relate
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

    ``traffic_junctions`` are the junction cells where background traffic meets the team
    (default: the junction alone, the paper's case). A grid names all of its junctions: the
    paths through any of them (:meth:`intersection_path` with ``at``) go straight across the
    others, and the scenario times background cars to every one the team's path crosses.
    """

    def __init__(
        self,
        cells: Iterable[Cell],
        junction: JunctionCell,
        arm_cells: int,
        traffic_junctions: Iterable[CellIndex] | None = None,
    ) -> None:
        super().__init__(cells)
        self.junction = junction
        self.arm_cells = arm_cells  # the builder's straight cells per outer arm (provenance)
        found = [junction.index] if traffic_junctions is None else list(traffic_junctions)
        found = [(int(i), int(j)) for i, j in found]
        for index in found:
            if not isinstance(self.cells.get(index), JunctionCell):
                raise ValueError(f"traffic junction {index} is not a junction cell of the map")
        if junction.index not in found:
            found.insert(0, junction.index)
        self.traffic_junctions: tuple[CellIndex, ...] = tuple(dict.fromkeys(found))

    @property
    def arms(self) -> tuple[ArmName, ...]:
        """The junction's arms in compass order N, E, S, W (those it has)."""
        return self.arms_at(self.junction.index)

    def arms_at(self, at: CellIndex) -> tuple[ArmName, ...]:
        """The arms of the junction cell ``at``, in compass order N, E, S, W."""
        cell = self._junction_at(at)
        return tuple(e.name for e in _COMPASS if cell.has_arm(e))

    def _junction_at(self, at: CellIndex | None) -> Cell:
        if at is None:
            return self.junction
        cell = self.cells.get((int(at[0]), int(at[1])))
        if cell is None:
            raise ValueError(f"no cell at {tuple(at)}")
        return cell

    def _arm(self, edge: Edge, at: CellIndex | None = None) -> list[Cell]:
        """The cells of an arm, from the junction ``at`` (default: the map's) outwards to the
        boundary."""
        dx, dy = edge.vector
        i, j = self._junction_at(at).index
        cells = []
        while (i + dx, j + dy) in self.cells:
            i, j = i + dx, j + dy
            cells.append(self.cells[(i, j)])
        return cells

    def _crossings(self, edge: Edge, inwards: bool, at: CellIndex | None = None) -> int:
        """How many cells of an arm offer a choice to a car on it (other junctions), driving
        towards the junction (``inwards``) or away from it."""
        entered_by = edge if inwards else edge.opposite
        return sum(len(cell.pieces_from(entered_by)) > 1 for cell in self._arm(edge, at))

    def arm_entry(self, arm: ArmName | Edge, at: CellIndex | None = None) -> Port:
        """The map entry at the far end of ``arm`` (of the junction ``at``, default the
        map's): its outermost cell's outer edge."""
        edge = Edge.parse(arm)
        junction = self._junction_at(at)
        if not junction.has_arm(edge):
            raise ValueError(
                f"the junction has no {edge.name} arm (arms: {self.arms_at(junction.index)})"
            )
        cells = self._arm(edge, at)
        return Port(cells[-1].index if cells else junction.index, edge)

    def exit_arm(
        self, from_arm: ArmName | Edge, maneuver: ManeuverLike, at: CellIndex | None = None
    ) -> ArmName:
        """The arm a car coming from ``from_arm`` leaves by after ``maneuver``."""
        entry = Edge.parse(from_arm)
        wanted = Maneuver.parse(maneuver)
        for piece in self._junction_at(at).pieces_from(entry):
            if piece.maneuver is wanted:
                return piece.exit.name
        raise ValueError(f"no {wanted.value} from the {entry.name} arm of this junction")

    def intersection_path(
        self, from_arm: ArmName | Edge, maneuver: ManeuverLike, at: CellIndex | None = None
    ) -> Route:
        """The path from the far end of ``from_arm``'s inbound lane, through the junction, to
        the far end of the exit arm's outbound lane. ``at``: another junction cell (a grid's),
        crossed with ``maneuver`` while the path goes straight across every other junction;
        its name then ends in "@i,j". Cached: the same Route object each time."""
        edge = Edge.parse(from_arm)
        m = Maneuver.parse(maneuver)
        entry = self.arm_entry(edge, at)
        exit_edge = Edge.parse(self.exit_arm(edge, m, at))
        before = [Maneuver.STRAIGHT] * self._crossings(edge, inwards=True, at=at)
        after = [Maneuver.STRAIGHT] * self._crossings(exit_edge, inwards=False, at=at)
        name = f"{edge.name}-{m.value}"
        if at is not None and tuple(at) != self.junction.index:
            name += f"@{at[0]},{at[1]}"
        return self.path(entry, (*before, m, *after), name=name)

    @cached_property
    def intersection_paths(self) -> dict[tuple[ArmName, Maneuver], Route]:
        """Every (from arm, maneuver) the junction offers, with its path."""
        return self.intersection_paths_at(self.junction.index)

    def intersection_paths_at(self, at: CellIndex) -> dict[tuple[ArmName, Maneuver], Route]:
        """Every (from arm, maneuver) the junction cell ``at`` offers, with its path."""
        cell = self._junction_at(at)
        return {
            (arm, piece.maneuver): self.intersection_path(arm, piece.maneuver, at)
            for arm in self.arms_at(cell.index)
            for piece in cell.pieces_from(Edge.parse(arm))
        }

    def junctions_crossed(self, route: Route) -> tuple[tuple[CellIndex, Edge], ...]:
        """The traffic junctions ``route`` crosses, in its order, each with the edge the route
        enters it by."""
        out = []
        for k, index in enumerate(route.cells):
            if index not in self.traffic_junctions:
                continue
            if k > 0:
                before = route.cells[k - 1]
                edge = _edge_towards(index, before)
            else:  # the route starts in it: the edge behind its start heading
                h = route.start_pose[2]
                edge = _edge_towards((0, 0), (-round(math.cos(h)), -round(math.sin(h))))
            out.append((index, edge))
        return tuple(out)

    def routes_meeting(
        self, route: Route, at: CellIndex, entering: Edge
    ) -> list[tuple[Port, Route, float, float]]:
        """The paths through junction ``at`` (:meth:`intersection_path`) from its arms other
        than ``entering`` (where ``route`` comes in) that cross ``route`` or merge with it
        inside that junction's cell: (entry, path, s on route, s on path) of the first such
        place along ``route``, in arm order N, E, S, W and maneuver order left, right,
        straight."""
        cell = self.cells[at]
        (cx, cy), h = cell.centre, cell.half_size + 1e-6
        offered = self.intersection_paths_at(at)
        out = []
        for arm in (e.name for e in _COMPASS if e != entering):
            for m in (Maneuver.LEFT, Maneuver.RIGHT, Maneuver.STRAIGHT):
                path = offered.get((arm, m))
                if path is None:
                    continue
                rel = relate(route, path)
                places = [*rel.crossings, *((o.a_start, o.b_start) for o in rel.overlaps)]
                inside = [
                    (sa, sb)
                    for sa, sb in places
                    if abs(route.pose(sa)[0] - cx) <= h and abs(route.pose(sa)[1] - cy) <= h
                ]
                if inside:
                    sa, sb = min(inside)
                    out.append((self.arm_entry(arm, at), path, float(sa), float(sb)))
        return out


def _edge_towards(index: CellIndex, other: CellIndex) -> Edge:
    """The edge of cell ``index`` that faces the adjacent cell ``other``."""
    step = (other[0] - index[0], other[1] - index[1])
    for edge in Edge:
        if edge.vector == step:
            return edge
    raise ValueError(f"cells {index} and {other} are not adjacent")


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
    the team has its task. Every junction is a traffic junction: paths through any of them
    cross the others straight, and the scenario times background cars to each junction the
    team's path crosses (straight before the focus, its task there, straight after)."""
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
    return JunctionMap(cells, junctions[(fi, fj)], arm_cells, traffic_junctions=junctions)


MapBuilder = Callable[..., JunctionMap]
_MAPS: dict[str, MapBuilder] = {}


def register_map(name: str) -> Callable[[MapBuilder], MapBuilder]:
    """Register a junction-map builder under ``name`` (a decorator). A second, different
    builder under a taken name is an error; the same one again (a reloaded module) replaces it."""

    def register(builder: MapBuilder) -> MapBuilder:
        return register_named(_MAPS, name, builder, "map")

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
