"""Road maps: cells joined at matching edges, and the paths that run through them.

A path starts at a *port* (a cell edge with an arm; normally a map entry, i.e. an arm on the
map boundary) on that arm's inbound lane, and chains lane pieces from cell to cell until it
leaves the map. Where a cell offers more than one movement (a junction) the path consumes the
next maneuver of its route; where it offers one (a straight road, or a bend) it just continues.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Iterator, Mapping, Sequence
from types import MappingProxyType
from typing import NamedTuple

from .cells import Cell, CellIndex, Edge, LanePiece, Maneuver, Polygon
from .geometry import Section, Segment
from .route import Route

_MATCH_DIGITS = 6  # lanes meeting at a shared edge must agree to a micrometre


class Port(NamedTuple):
    """A cell edge that carries an arm, seen from that cell: where a path can enter the cell
    (on the inbound lane) or leave it (on the outbound lane)."""

    cell: CellIndex
    edge: Edge

    def __str__(self) -> str:
        return f"({self.cell[0]},{self.cell[1]}){self.edge.name}"


ManeuverLike = Maneuver | Section | str


class RoadMap:
    """An immutable set of cells on the grid, checked to connect consistently.

    Two cells that share an edge must agree on it: both have an arm there (and their lanes
    meet), or both have a wall. An arm with no cell beyond it is on the map boundary: that is
    where paths enter and leave the map.
    """

    def __init__(self, cells: Iterable[Cell]) -> None:
        table: dict[CellIndex, Cell] = {}
        for cell in cells:
            if cell.index in table:
                raise ValueError(
                    f"two cells at {cell.index}: {table[cell.index].describe()} and "
                    f"{cell.describe()}"
                )
            table[cell.index] = cell
        if not table:
            raise ValueError("a RoadMap needs at least one cell")
        _check_uniform(table.values())
        _check_connections(table)
        self._cells = table
        self._boundary = tuple(
            Port(index, edge)
            for index, cell in sorted(table.items())
            for edge in sorted(cell.arms)
            if _beyond(index, edge) not in table
        )
        self._paths: dict[tuple[Port, tuple[Maneuver, ...], str | None], Route] = {}

    # -- structure ------------------------------------------------------------------------

    @property
    def cells(self) -> Mapping[CellIndex, Cell]:
        return MappingProxyType(self._cells)

    @property
    def cell_size(self) -> float:
        return next(iter(self._cells.values())).cell_size

    @property
    def lane_width(self) -> float:
        return next(iter(self._cells.values())).lane_width

    @property
    def entries(self) -> tuple[Port, ...]:
        """Boundary arms, where cars enter the map on the inbound lane."""
        return self._boundary

    @property
    def exits(self) -> tuple[Port, ...]:
        """Boundary arms, where cars leave the map on the outbound lane (the same arms as
        :attr:`entries`: every arm is two-way)."""
        return self._boundary

    def neighbour(self, port: Port) -> Port | None:
        """The port facing ``port`` across its edge, or None on the map boundary."""
        index = _beyond(port.cell, port.edge)
        if index not in self._cells:
            return None
        return Port(index, port.edge.opposite)

    @property
    def surface(self) -> tuple[Polygon, ...]:
        """Every road-surface polygon of the map (world coordinates), cell by cell."""
        return tuple(poly for _, cell in sorted(self._cells.items()) for poly in cell.surface)

    @property
    def bounds(self) -> tuple[float, float, float, float]:
        """(x_min, y_min, x_max, y_max) of the cells' squares."""
        h = self.cell_size / 2.0
        xs = [cell.centre[0] for cell in self._cells.values()]
        ys = [cell.centre[1] for cell in self._cells.values()]
        return (min(xs) - h, min(ys) - h, max(xs) + h, max(ys) + h)

    # -- paths ----------------------------------------------------------------------------

    def path(
        self,
        entry: Port | tuple[CellIndex, Edge | str],
        maneuvers: Iterable[ManeuverLike] = (),
        name: str | None = None,
    ) -> Route:
        """The path from ``entry`` taking ``maneuvers`` in order, one per junction met, to the
        map boundary. The same arguments return the same Route object (cached).

        Raises ValueError if a junction does not offer the next maneuver, if the route runs
        out of maneuvers before leaving the map, or if maneuvers are left over at its end.
        """
        port = self._port(entry)
        route = tuple(Maneuver.parse(m) for m in maneuvers)
        key = (port, route, name)
        cached = self._paths.get(key)
        if cached is None:
            pieces = self._trace(port, route)
            segments: list[Segment] = [seg for piece in pieces for seg in piece.segments]
            label = name if name is not None else f"{port}:{''.join(m.code for m in route)}"
            cached = Route(segments, label, [piece.cell for piece in pieces])
            self._paths[key] = cached
        return cached

    def all_paths(
        self, entry: Port | tuple[CellIndex, Edge | str], max_cells: int = 20
    ) -> dict[tuple[Maneuver, ...], Route]:
        """Every route from ``entry`` to the map boundary that visits no cell twice (so no
        loops; U-turns are never offered) and crosses at most ``max_cells`` cells, keyed by
        its maneuvers. The count grows exponentially with grid size: keep ``max_cells`` small
        on large grids."""
        port = self._port(entry)
        return {route: self.path(port, route) for route in self._routes(port, (), max_cells)}

    def _port(self, entry: Port | tuple[CellIndex, Edge | str]) -> Port:
        index, edge = entry
        port = Port((int(index[0]), int(index[1])), Edge.parse(edge))
        cell = self._cells.get(port.cell)
        if cell is None:
            raise ValueError(f"no cell at {port.cell}")
        if not cell.has_arm(port.edge):
            raise ValueError(f"{cell.describe()} has no arm on its {port.edge.name} edge")
        return port

    def _trace(self, port: Port, route: tuple[Maneuver, ...]) -> list[LanePiece]:
        """Lane pieces from ``port`` to the boundary, consuming ``route`` at junctions."""
        pieces: list[LanePiece] = []
        remaining = list(route)
        current: Port | None = port
        limit = 4 * len(self._cells) + 1  # a route cannot use a cell edge twice in one way
        while current is not None:
            if len(pieces) >= limit:
                raise ValueError(f"route {_route_text(route)} from {port} never leaves the map")
            piece = self._choose(current, remaining, port, route)
            pieces.append(piece)
            current = self.neighbour(Port(piece.cell, piece.exit))
        if remaining:
            raise ValueError(
                f"route {_route_text(route)} from {port} leaves the map with "
                f"{len(remaining)} maneuver(s) unused"
            )
        return pieces

    def _choose(
        self, at: Port, remaining: list[Maneuver], origin: Port, route: tuple[Maneuver, ...]
    ) -> LanePiece:
        cell = self._cells[at.cell]
        options = cell.pieces_from(at.edge)
        if not options:
            raise ValueError(f"{cell.describe()} offers no movement from its {at.edge.name} edge")
        if len(options) == 1:
            return options[0]
        if not remaining:
            raise ValueError(
                f"route {_route_text(route)} from {origin} runs out of maneuvers at "
                f"{cell.describe()}"
            )
        wanted = remaining.pop(0)
        for piece in options:
            if piece.maneuver is wanted:
                return piece
        offered = ", ".join(p.maneuver.value for p in options)
        raise ValueError(
            f"{cell.describe()} offers no {wanted.value} from its {at.edge.name} edge "
            f"(offers: {offered})"
        )

    def _routes(
        self, port: Port, visited: tuple[CellIndex, ...], max_cells: int
    ) -> Iterator[tuple[Maneuver, ...]]:
        if port.cell in visited or len(visited) >= max_cells:
            return
        options = self._cells[port.cell].pieces_from(port.edge)
        here = (*visited, port.cell)
        for piece in options:
            step = (piece.maneuver,) if len(options) > 1 else ()
            nxt = self.neighbour(Port(piece.cell, piece.exit))
            if nxt is None:
                yield step
            else:
                for rest in self._routes(nxt, here, max_cells):
                    yield step + rest

    def __repr__(self) -> str:
        return f"{type(self).__name__}({len(self._cells)} cells)"


def _beyond(index: CellIndex, edge: Edge) -> CellIndex:
    dx, dy = edge.vector
    return (index[0] + dx, index[1] + dy)


def _route_text(route: Sequence[Maneuver]) -> str:
    return "[" + ", ".join(m.value for m in route) + "]"


def _check_uniform(cells: Iterable[Cell]) -> None:
    """Every cell must share one cell size and lane width, or edges would not line up."""
    cells = list(cells)
    first = cells[0]
    for cell in cells[1:]:
        if not math.isclose(cell.cell_size, first.cell_size) or not math.isclose(
            cell.lane_width, first.lane_width
        ):
            raise ValueError(
                f"{cell.describe()} has cell_size {cell.cell_size} / lane_width "
                f"{cell.lane_width} but {first.describe()} has {first.cell_size} / "
                f"{first.lane_width}: a map uses one of each"
            )


def _check_connections(table: Mapping[CellIndex, Cell]) -> None:
    """Each shared edge carries arms on both sides or on neither, and where it carries arms
    the lanes leaving one cell are exactly the lanes entering the other."""
    for index, cell in sorted(table.items()):
        for edge in Edge:
            other_index = _beyond(index, edge)
            other = table.get(other_index)
            if other is None:
                continue
            mine, theirs = cell.has_arm(edge), other.has_arm(edge.opposite)
            if mine and not theirs:
                raise ValueError(
                    f"{cell.describe()} has an arm on its {edge.name} edge, but it faces the "
                    f"wall on the {edge.opposite.name} edge of {other.describe()}"
                )
            if mine and _lane_ends(cell, edge, leaving=True) != _lane_ends(
                other, edge.opposite, leaving=False
            ):
                raise ValueError(
                    f"the lanes of {cell.describe()} leaving by its {edge.name} edge do not "
                    f"meet the lanes of {other.describe()} entering by its "
                    f"{edge.opposite.name} edge"
                )


def _lane_ends(cell: Cell, edge: Edge, leaving: bool) -> frozenset[tuple[float, ...]]:
    """Where lanes cross ``edge`` of ``cell``: positions and heading vectors, rounded."""
    ends = set()
    for piece in cell.pieces:
        if leaving and piece.exit == edge:
            x, y, h = piece.segments[-1].end_pose
        elif not leaving and piece.entry == edge:
            x, y, h = piece.segments[0].start_pose
        else:
            continue
        ends.add(tuple(round(v, _MATCH_DIGITS) + 0.0 for v in (x, y, math.cos(h), math.sin(h))))
    return frozenset(ends)


__all__ = ["ManeuverLike", "Port", "RoadMap"]
