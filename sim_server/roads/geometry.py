"""Analytic path segments: straight lines and circular arcs.

Coordinate convention (the whole ``roads`` package, and everything that consumes its poses):
x points east, y points north, both in metres; a heading is in radians, counter-clockwise
from +x (0 = east, pi/2 = north). Traffic is right-hand: a northbound lane lies on the east
side of its road.

Segments are parametrised by arc length ``t`` in ``[0, length]`` from their start, so a path
can chain them with nothing but a running sum. They are immutable value objects: two segments
with the same parameters compare equal, which lets two separately built copies of a path share
one cache entry in :mod:`sim_server.roads.conflicts`.

To add a new kind of segment (a clothoid, say), give it the same attributes and methods as
:class:`Line` (``length``, ``section``, ``start_pose``, ``end_pose``, ``pose_at``,
``with_heading``, ``key``) and register its intersection routines in
:mod:`sim_server.roads.conflicts`.
"""

from __future__ import annotations

import math
from enum import IntEnum
from typing import Any, Protocol

Pose = tuple[float, float, float]
"""(x, y, heading): metres east, metres north, radians counter-clockwise from east."""

Point = tuple[float, float]


class Section(IntEnum):
    """The kind of road under a point of a path; it sets the speed limit there.

    An IntEnum so that drivers can index a per-section table (``LIMITS[section]``) with it.
    """

    STRAIGHT = 0
    LEFT = 1
    RIGHT = 2


class Segment(Protocol):
    """What a path needs from one of its pieces of centreline."""

    @property
    def length(self) -> float: ...

    @property
    def section(self) -> Section: ...

    @property
    def start_pose(self) -> Pose: ...

    @property
    def end_pose(self) -> Pose: ...

    def pose_at(self, t: float) -> Pose: ...

    def with_heading(self, heading: float) -> Segment: ...

    @property
    def key(self) -> tuple[Any, ...]: ...


class _Piece:
    """What the two kinds of piece share: immutable slotted values (copies are the object
    itself), equal by their ``key``, starting at their (x0, y0, heading) and ending at their
    pose after ``length``."""

    __slots__ = ()

    x0: float
    y0: float
    heading: float
    length: float

    def __setattr__(self, name: str, value: object) -> None:
        raise AttributeError(f"{type(self).__name__} is immutable")

    def __delattr__(self, name: str) -> None:
        raise AttributeError(f"{type(self).__name__} is immutable")

    def __copy__(self) -> _Piece:
        return self

    def __deepcopy__(self, memo: dict[int, Any]) -> _Piece:
        return self

    @property
    def key(self) -> tuple[Any, ...]:
        raise NotImplementedError

    def pose_at(self, t: float) -> Pose:
        raise NotImplementedError

    @property
    def start_pose(self) -> Pose:
        return (self.x0, self.y0, self.heading)

    @property
    def end_pose(self) -> Pose:
        return self.pose_at(self.length)

    def __eq__(self, other: object) -> bool:
        if self is other:
            return True
        if type(other) is not type(self):
            return NotImplemented
        return self.key == other.key  # type: ignore[attr-defined]

    def __hash__(self) -> int:
        return hash(self.key)


class Line(_Piece):
    """A straight stretch of centreline from (x0, y0) along ``heading``."""

    __slots__ = ("_c", "_s", "heading", "length", "section", "x0", "y0")

    x0: float
    y0: float
    heading: float
    length: float
    section: Section
    _c: float
    _s: float

    def __init__(
        self,
        x0: float,
        y0: float,
        heading: float,
        length: float,
        section: Section = Section.STRAIGHT,
    ) -> None:
        if not length > 0.0:
            raise ValueError(f"a Line needs a positive length, got {length}")
        init = object.__setattr__
        init(self, "x0", float(x0))
        init(self, "y0", float(y0))
        init(self, "heading", float(heading))
        init(self, "length", float(length))
        init(self, "section", Section(section))
        init(self, "_c", _exact_cos(heading))
        init(self, "_s", _exact_sin(heading))

    def __reduce__(self) -> tuple[Any, ...]:
        return (Line, (self.x0, self.y0, self.heading, self.length, self.section))

    def __repr__(self) -> str:
        return (
            f"Line(x0={self.x0:g}, y0={self.y0:g}, heading={self.heading:.6g}, "
            f"length={self.length:g}, section={self.section.name})"
        )

    @property
    def key(self) -> tuple[Any, ...]:
        return ("line", self.x0, self.y0, self.heading, self.length, int(self.section))

    @property
    def direction(self) -> Point:
        """Unit vector along the line."""
        return (self._c, self._s)

    def pose_at(self, t: float) -> Pose:
        return (self.x0 + t * self._c, self.y0 + t * self._s, self.heading)

    def with_heading(self, heading: float) -> Line:
        """The same line with its heading written as another angle (a multiple of 2 pi away),
        so that a path can keep its headings continuous instead of wrapped."""
        return Line(self.x0, self.y0, heading, self.length, self.section)

    def extended(self, extra: float) -> Line:
        """This line made ``extra`` metres longer at its end: how a path merges collinear
        pieces from neighbouring cells into one segment (fewer segments, faster lookups)."""
        return Line(self.x0, self.y0, self.heading, self.length + extra, self.section)


class Arc(_Piece):
    """A circular arc starting at (x0, y0) with tangent ``heading``.

    ``sweep`` is the signed turning angle: positive turns left (counter-clockwise), negative
    turns right. The section defaults to LEFT or RIGHT by the sign; pass ``Section.STRAIGHT``
    for a gentle bend that should keep the straight-road speed limit.
    """

    __slots__ = (
        "_cx",
        "_cy",
        "_k",
        "_sr",
        "heading",
        "length",
        "radius",
        "section",
        "sign",
        "sweep",
        "x0",
        "y0",
    )

    x0: float
    y0: float
    heading: float
    radius: float
    sweep: float
    length: float
    section: Section
    sign: int
    _cx: float
    _cy: float
    _k: float
    _sr: float

    def __init__(
        self,
        x0: float,
        y0: float,
        heading: float,
        radius: float,
        sweep: float,
        section: Section | None = None,
    ) -> None:
        if not radius > 0.0:
            raise ValueError(f"an Arc needs a positive radius, got {radius}")
        if not 0.0 < abs(sweep) < 2.0 * math.pi:
            raise ValueError(f"an Arc needs 0 < |sweep| < 2 pi, got {sweep}")
        sign = 1 if sweep > 0.0 else -1
        sr = sign * float(radius)
        init = object.__setattr__
        init(self, "x0", float(x0))
        init(self, "y0", float(y0))
        init(self, "heading", float(heading))
        init(self, "radius", float(radius))
        init(self, "sweep", float(sweep))
        init(self, "length", float(radius) * abs(sweep))
        default = Section.LEFT if sign > 0 else Section.RIGHT
        init(self, "section", default if section is None else Section(section))
        init(self, "sign", sign)
        init(self, "_sr", sr)
        init(self, "_k", sign / float(radius))
        # The centre is one radius to the left (left turn) or right (right turn) of the start.
        init(self, "_cx", x0 - sr * _exact_sin(heading))
        init(self, "_cy", y0 + sr * _exact_cos(heading))

    def __reduce__(self) -> tuple[Any, ...]:
        return (Arc, (self.x0, self.y0, self.heading, self.radius, self.sweep, self.section))

    def __repr__(self) -> str:
        return (
            f"Arc(x0={self.x0:g}, y0={self.y0:g}, heading={self.heading:.6g}, "
            f"radius={self.radius:g}, sweep={self.sweep:.6g}, section={self.section.name})"
        )

    @property
    def key(self) -> tuple[Any, ...]:
        return ("arc", self.x0, self.y0, self.heading, self.radius, self.sweep, int(self.section))

    @property
    def centre(self) -> Point:
        return (self._cx, self._cy)

    @property
    def curvature(self) -> float:
        """Signed curvature 1/radius: positive for a left turn."""
        return self._k

    def pose_at(self, t: float) -> Pose:
        h = self.heading + self._k * t
        return (self._cx + self._sr * math.sin(h), self._cy - self._sr * math.cos(h), h)

    def param_of(self, x: float, y: float) -> float:
        """Arc length from the start to the point of the full circle nearest (x, y).

        Returned in [-eps, 2 pi r - eps) so that a point just before the start reads as a
        tiny negative number rather than almost a whole turn: callers then accept points
        within a tolerance of either end.
        """
        phi = math.atan2(y - self._cy, x - self._cx)
        delta = (self.sign * (phi + self.sign * math.pi / 2.0 - self.heading)) % math.tau
        if delta > math.tau - 1e-6 / self.radius:
            delta -= math.tau
        return delta * self.radius

    def with_heading(self, heading: float) -> Arc:
        """The same arc with its start heading written a multiple of 2 pi away."""
        return Arc(self.x0, self.y0, heading, self.radius, self.sweep, self.section)


def _exact_cos(angle: float) -> float:
    """cos, exact at multiples of pi/2 (so that lane lines along the grid stay on the grid
    to the last bit, and collinearity tests need no slack for 6e-17 residues)."""
    q = _quarter(angle)
    return (1.0, 0.0, -1.0, 0.0)[q] if q is not None else math.cos(angle)


def _exact_sin(angle: float) -> float:
    """sin, exact at multiples of pi/2 (see :func:`_exact_cos`)."""
    q = _quarter(angle)
    return (0.0, 1.0, 0.0, -1.0)[q] if q is not None else math.sin(angle)


def _quarter(angle: float) -> int | None:
    """The quarter turn index (0..3) if ``angle`` is a multiple of pi/2 up to rounding."""
    k = round(angle / (math.pi / 2.0))
    if abs(angle - k * (math.pi / 2.0)) < 1e-12:
        return k % 4
    return None


def wrap_angle(angle: float) -> float:
    """An angle brought into (-pi, pi]: for comparing headings, which paths keep unwrapped."""
    a = math.fmod(angle + math.pi, math.tau)
    if a <= 0.0:
        a += math.tau
    return a - math.pi
