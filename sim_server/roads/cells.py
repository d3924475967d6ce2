"""Road cells: the square tiles a road map is built from.

A cell sits at integer grid position (i, j); its centre is at (i * cell_size, j * cell_size)
in world coordinates (x east, y north), so cell (0, 0) is centred on the origin. Its four
edges are named by compass (:class:`Edge`). An edge either carries an *arm* (a two-lane road,
one lane each way, meeting the edge at its midpoint) or is a wall.

Traffic is right-hand: looking along the direction of travel, a lane's centreline is
``lane_width / 2`` to the right of the road's centreline. So a northbound car is on the east
half of a north-south road, an eastbound car on the south half of an east-west road.

Each cell offers *lane pieces*: the movements a car can make through it, from an inbound lane
on one arm to the outbound lane of another arm (never a U-turn). Maps chain pieces across
cells into paths.

Adding a cell type
------------------
Subclass :class:`Cell` here: set ``ARMS`` (the arms at rotation 0) and implement
``_connector`` (the centreline of a movement, or None if the cell does not offer it) and
``_surface`` (road polygons for rendering). Write both in terms of edges and the helpers
:func:`inbound_point` / :func:`outbound_point`, and rotation comes for free: a rotated cell is
the same cell with its arms permuted, so no coordinate transform is needed. The map checks that
neighbouring lanes meet, so a cell with unusual lane positions is caught when a map is built.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass
from enum import IntEnum, StrEnum
from functools import cached_property
from typing import ClassVar

from .geometry import Arc, Line, Point, Section, Segment

Polygon = tuple[Point, ...]
"""A simple polygon as its corners in counter-clockwise order, world coordinates."""

CellIndex = tuple[int, int]


class Edge(IntEnum):
    """A side of a cell, by compass. Numbered counter-clockwise from east, so that rotating
    a cell by k quarter turns counter-clockwise maps edge e to (e + k) % 4."""

    E = 0
    N = 1
    W = 2
    S = 3

    @property
    def vector(self) -> tuple[int, int]:
        """Outward unit normal of this edge (integers, so lane geometry stays exact)."""
        return _EDGE_VECTORS[self]

    @property
    def heading(self) -> float:
        """Heading of travel *out of* the cell through this edge."""
        return _EDGE_HEADINGS[self]

    @property
    def opposite(self) -> Edge:
        return Edge((self + 2) % 4)

    def rotated(self, quarter_turns: int) -> Edge:
        return Edge((self + quarter_turns) % 4)

    @classmethod
    def parse(cls, value: Edge | str) -> Edge:
        """Accept an Edge or its compass letter ("N", "e", ...)."""
        if isinstance(value, Edge):
            return value
        try:
            return cls[str(value).strip().upper()]
        except KeyError:
            raise ValueError(f"unknown edge {value!r}: expected one of N, E, S, W") from None


_EDGE_VECTORS: dict[Edge, tuple[int, int]] = {
    Edge.E: (1, 0),
    Edge.N: (0, 1),
    Edge.W: (-1, 0),
    Edge.S: (0, -1),
}
_EDGE_HEADINGS: dict[Edge, float] = {
    Edge.E: 0.0,
    Edge.N: math.pi / 2.0,
    Edge.W: math.pi,
    Edge.S: -math.pi / 2.0,
}


class Maneuver(StrEnum):
    """What a car does at a cell where it has a choice."""

    STRAIGHT = "straight"
    LEFT = "left"
    RIGHT = "right"

    @property
    def section(self) -> Section:
        """The road section of the turn itself (the speed limit that applies in it)."""
        return _MANEUVER_SECTIONS[self]

    @property
    def code(self) -> str:
        """One letter, for compact path names."""
        return self.value[0].upper()

    @classmethod
    def parse(cls, value: Maneuver | Section | str) -> Maneuver:
        """Accept a Maneuver, a Section, or a name/letter ("left", "L", "straight", "s")."""
        if isinstance(value, Maneuver):
            return value
        if isinstance(value, Section):
            return _SECTION_MANEUVERS[value]
        text = str(value).strip().lower()
        for m in cls:
            if text in (m.value, m.value[0]):
                return m
        raise ValueError(f"unknown maneuver {value!r}: expected left, right or straight")

    @classmethod
    def between(cls, entry: Edge, exit: Edge) -> Maneuver | None:
        """The maneuver from entering through ``entry`` to leaving through ``exit``; None for a
        U-turn (leaving through the edge it came in by)."""
        travel_in = entry.opposite  # a car entering through S travels N
        return _TURNS[(exit - travel_in) % 4]


_MANEUVER_SECTIONS = {
    Maneuver.STRAIGHT: Section.STRAIGHT,
    Maneuver.LEFT: Section.LEFT,
    Maneuver.RIGHT: Section.RIGHT,
}
_SECTION_MANEUVERS = {v: k for k, v in _MANEUVER_SECTIONS.items()}
_TURNS: dict[int, Maneuver | None] = {
    0: Maneuver.STRAIGHT,
    1: Maneuver.LEFT,
    2: None,
    3: Maneuver.RIGHT,
}


@dataclass(frozen=True)
class LanePiece:
    """One movement through one cell: in by the inbound lane of ``entry``, out by the outbound
    lane of ``exit``, along ``segments`` (world coordinates, from edge to edge)."""

    cell: CellIndex
    entry: Edge
    exit: Edge
    maneuver: Maneuver
    segments: tuple[Segment, ...]

    @property
    def section(self) -> Section:
        """The piece's road section label: that of its turn if it has one, else STRAIGHT."""
        for seg in self.segments:
            if seg.section != Section.STRAIGHT:
                return seg.section
        return Section.STRAIGHT

    @property
    def length(self) -> float:
        return sum(seg.length for seg in self.segments)


def inbound_point(centre: Point, edge: Edge, distance: float, lane_width: float) -> Point:
    """A point on the centreline of the lane coming *in* along the arm on ``edge``,
    ``distance`` metres from the cell centre along the arm. Right-hand traffic: the lane is
    offset to the right of the direction of travel (which is towards the centre)."""
    ex, ey = edge.vector
    half = lane_width / 2.0
    # travel is (-ex, -ey); its right-hand normal is (-ey, ex)
    return (centre[0] + ex * distance - ey * half, centre[1] + ey * distance + ex * half)


def outbound_point(centre: Point, edge: Edge, distance: float, lane_width: float) -> Point:
    """A point on the centreline of the lane going *out* along the arm on ``edge``."""
    ex, ey = edge.vector
    half = lane_width / 2.0
    # travel is (ex, ey); its right-hand normal is (ey, -ex)
    return (centre[0] + ex * distance + ey * half, centre[1] + ey * distance - ex * half)


def arm_rectangle(
    centre: Point, edge: Edge, inner: float, outer: float, half_width: float
) -> Polygon:
    """The road surface of the arm on ``edge`` between ``inner`` and ``outer`` metres from the
    centre, counter-clockwise."""
    dx, dy = edge.vector
    nx, ny = -dy, dx  # left-hand normal of the outward direction
    cx, cy = centre
    return (
        (cx + dx * inner - nx * half_width, cy + dy * inner - ny * half_width),
        (cx + dx * outer - nx * half_width, cy + dy * outer - ny * half_width),
        (cx + dx * outer + nx * half_width, cy + dy * outer + ny * half_width),
        (cx + dx * inner + nx * half_width, cy + dy * inner + ny * half_width),
    )


@dataclass(frozen=True)
class Cell(ABC):
    """A square road tile at grid position (i, j), rotated by ``rotation`` quarter turns
    counter-clockwise from its canonical orientation (``ARMS``)."""

    i: int
    j: int
    rotation: int = 0
    cell_size: float = 40.0
    lane_width: float = 3.5

    ARMS: ClassVar[frozenset[Edge]] = frozenset()
    """The edges that carry an arm at rotation 0."""

    def __post_init__(self) -> None:
        object.__setattr__(self, "rotation", int(self.rotation) % 4)
        if not self.lane_width > 0.0:
            raise ValueError(f"{self.describe()}: lane_width must be positive")
        if not self.cell_size > 2.0 * self.lane_width:
            raise ValueError(
                f"{self.describe()}: cell_size {self.cell_size} must exceed the road width "
                f"{2.0 * self.lane_width}"
            )

    def describe(self) -> str:
        """How error messages name this cell."""
        return f"{type(self).__name__} at ({self.i}, {self.j})"

    @property
    def index(self) -> CellIndex:
        return (self.i, self.j)

    @property
    def centre(self) -> Point:
        return (self.i * self.cell_size, self.j * self.cell_size)

    @property
    def half_size(self) -> float:
        return self.cell_size / 2.0

    @cached_property
    def arms(self) -> frozenset[Edge]:
        """The edges carrying an arm, in world orientation."""
        return frozenset(e.rotated(self.rotation) for e in self.ARMS)

    def has_arm(self, edge: Edge) -> bool:
        return edge in self.arms

    @cached_property
    def pieces(self) -> tuple[LanePiece, ...]:
        """Every movement this cell offers, ordered by entry then exit edge."""
        out: list[LanePiece] = []
        for entry in sorted(self.arms):
            for exit in sorted(self.arms):
                maneuver = Maneuver.between(entry, exit)
                if maneuver is None:
                    continue
                segments = self._connector(entry, exit, maneuver)
                if segments:
                    out.append(LanePiece(self.index, entry, exit, maneuver, tuple(segments)))
        return tuple(out)

    def pieces_from(self, entry: Edge) -> tuple[LanePiece, ...]:
        """The movements available to a car entering through ``entry``."""
        return self._pieces_by_entry.get(entry, ())

    @cached_property
    def _pieces_by_entry(self) -> dict[Edge, tuple[LanePiece, ...]]:
        table: dict[Edge, list[LanePiece]] = {}
        for piece in self.pieces:
            table.setdefault(piece.entry, []).append(piece)
        return {edge: tuple(ps) for edge, ps in table.items()}

    @cached_property
    def surface(self) -> tuple[Polygon, ...]:
        """Road-surface polygons (world coordinates), for rendering and on-road checks."""
        return tuple(self._surface())

    @abstractmethod
    def _connector(self, entry: Edge, exit: Edge, maneuver: Maneuver) -> tuple[Segment, ...] | None:
        """The lane centreline from the entry edge to the exit edge, or None if this cell does
        not offer that movement."""

    @abstractmethod
    def _surface(self) -> list[Polygon]:
        """The road surface as polygons."""


@dataclass(frozen=True)
class StraightCell(Cell):
    """A plain two-lane road through the cell; east-west at rotation 0."""

    ARMS: ClassVar[frozenset[Edge]] = frozenset({Edge.E, Edge.W})

    def _connector(self, entry: Edge, exit: Edge, maneuver: Maneuver) -> tuple[Segment, ...] | None:
        if maneuver is not Maneuver.STRAIGHT:
            return None
        x, y = inbound_point(self.centre, entry, self.half_size, self.lane_width)
        return (Line(x, y, exit.heading, self.cell_size),)

    def _surface(self) -> list[Polygon]:
        edge = min(self.arms)
        h = self.half_size
        return [arm_rectangle(self.centre, edge, -h, h, self.lane_width)]


@dataclass(frozen=True)
class JunctionCell(Cell):
    """An unsignalised junction: arms meet a square interior box of half-width
    ``box_half_width`` (w), inside which cars go straight or turn on quarter circles tangent
    to the lanes: radius w - lane_width/2 for a right turn (it hugs the near corner), w +
    lane_width/2 for a left turn (it crosses the opposite lanes)."""

    box_half_width: float = 7.0

    def __post_init__(self) -> None:
        super().__post_init__()
        if not self.lane_width <= self.box_half_width <= self.half_size:
            raise ValueError(
                f"{self.describe()}: box_half_width {self.box_half_width} must lie between the "
                f"road half-width {self.lane_width} and half the cell size {self.half_size}"
            )

    @property
    def right_turn_radius(self) -> float:
        return self.box_half_width - self.lane_width / 2.0

    @property
    def left_turn_radius(self) -> float:
        return self.box_half_width + self.lane_width / 2.0

    def _connector(self, entry: Edge, exit: Edge, maneuver: Maneuver) -> tuple[Segment, ...] | None:
        c, h, w, lw = self.centre, self.half_size, self.box_half_width, self.lane_width
        heading_in = entry.opposite.heading
        segments: list[Segment] = []
        approach = h - w
        if approach > 0.0:
            x, y = inbound_point(c, entry, h, lw)
            segments.append(Line(x, y, heading_in, approach))
        bx, by = inbound_point(c, entry, w, lw)
        if maneuver is Maneuver.STRAIGHT:
            segments.append(Line(bx, by, heading_in, 2.0 * w))
        elif maneuver is Maneuver.LEFT:
            segments.append(Arc(bx, by, heading_in, self.left_turn_radius, math.pi / 2.0))
        else:
            segments.append(Arc(bx, by, heading_in, self.right_turn_radius, -math.pi / 2.0))
        if approach > 0.0:
            x, y = outbound_point(c, exit, w, lw)
            segments.append(Line(x, y, exit.heading, approach))
        return tuple(segments)

    def _surface(self) -> list[Polygon]:
        cx, cy = self.centre
        w, h = self.box_half_width, self.half_size
        box: Polygon = ((cx - w, cy - w), (cx + w, cy - w), (cx + w, cy + w), (cx - w, cy + w))
        polygons = [box]
        if h > w:
            polygons += [
                arm_rectangle(self.centre, e, w, h, self.lane_width) for e in sorted(self.arms)
            ]
        return polygons


@dataclass(frozen=True)
class TCell(JunctionCell):
    """A three-way junction; at rotation 0 its closed side (the wall) faces north."""

    ARMS: ClassVar[frozenset[Edge]] = frozenset({Edge.E, Edge.S, Edge.W})


@dataclass(frozen=True)
class FourWayCell(JunctionCell):
    """A four-way junction without signals."""

    ARMS: ClassVar[frozenset[Edge]] = frozenset(Edge)


__all__ = [
    "Cell",
    "CellIndex",
    "Edge",
    "FourWayCell",
    "JunctionCell",
    "LanePiece",
    "Maneuver",
    "Polygon",
    "StraightCell",
    "TCell",
    "arm_rectangle",
    "inbound_point",
    "outbound_point",
]
