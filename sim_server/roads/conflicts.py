"""Where two paths meet: crossings and shared stretches of centreline.

Drivers decide whom to yield to from where their paths meet another car's path, and the
manager's proximity cue only counts cars whose paths share or cross the team's. Both need, for a
pair of paths (a, b), positions along *each* path: a car's own ``s`` is all it knows.

Two relations are computed from the centrelines, exactly (segment against segment, analytic
line/arc intersections), once per pair and cached:

- a **crossing** (s_a, s_b): the centrelines intersect transversally there (a left turn
  across the oncoming straight, two perpendicular straights). Tangential contacts are not
  crossings: they are where an overlap begins or ends.
- an **overlap** ``Overlap(a_start, a_end, b_start)``: over s_a in [a_start, a_end] the two
  centrelines coincide *in the same direction*, with s_b = b_start + (s_a - a_start). Lanes in
  opposite directions never coincide (they are a lane width apart), and would not count anyway.

:func:`conflict_points` turns these into labelled points:

- "cross": at the crossing.
- "merge": an overlap that begins after the start of both paths (two lanes join: e.g. a right
  turn from the south and the straight from the west both end on the east exit lane). The point
  is where the overlap begins.
- "diverge": an overlap that begins at the start of a path (the cars share the inbound lane and
  then part, or one starts on the other's lane). The point is where the overlap begins, as for
  a merge.
- "same": the overlap covers both paths entirely (the same route).

For the overlap kinds the point alone is not enough: two cars inside the shared stretch are a
car-following pair for as long as both are in it, so each such Conflict carries its
:class:`Overlap`, from which the gap between the cars follows (:meth:`Overlap.b_at`).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Literal, NamedTuple

from .geometry import Arc, Line, Segment
from .route import Route

TOLERANCE = 1e-6
"""Metres: points closer than this are the same point; stretches shorter are no overlap."""

MIN_CROSSING_ANGLE = 1e-3
"""Radians: an intersection at a shallower angle than this is a tangential contact (the tip of
a merge or diverge), not a crossing."""

ConflictKind = Literal["cross", "merge", "diverge", "same"]


class Overlap(NamedTuple):
    """s_a in [a_start, a_end] coincides with s_b = b_start + (s_a - a_start), same direction."""

    a_start: float
    a_end: float
    b_start: float

    @property
    def length(self) -> float:
        return self.a_end - self.a_start

    @property
    def b_end(self) -> float:
        return self.b_start + self.length

    def b_at(self, s_a: float) -> float:
        """The position on b of the point at ``s_a`` on a (meaningful inside the overlap)."""
        return self.b_start + (s_a - self.a_start)

    def swapped(self) -> Overlap:
        return Overlap(self.b_start, self.b_end, self.a_start)


class Conflict(NamedTuple):
    """A labelled meeting point of paths a and b (see the module docstring for the kinds)."""

    s_a: float
    s_b: float
    kind: ConflictKind
    overlap: Overlap | None = None


@dataclass(frozen=True, slots=True)
class Relation:
    """Everything paths a and b have in common, sorted along a."""

    crossings: tuple[tuple[float, float], ...]
    overlaps: tuple[Overlap, ...]

    @property
    def empty(self) -> bool:
        """True if the paths neither cross nor share any stretch."""
        return not self.crossings and not self.overlaps

    def swapped(self) -> Relation:
        """The same relation seen from b."""
        return Relation(
            tuple(sorted((sb, sa) for sa, sb in self.crossings)),
            tuple(sorted(ov.swapped() for ov in self.overlaps)),
        )


_RELATIONS: dict[tuple[Route, Route], Relation] = {}
_CONFLICTS: dict[tuple[Route, Route], tuple[Conflict, ...]] = {}


def relate(a: Route, b: Route) -> Relation:
    """Crossings and same-direction overlaps of a and b, computed once per pair (cached, and
    cached for (b, a) too)."""
    key = (a, b)
    rel = _RELATIONS.get(key)
    if rel is None:
        rel = _compute_relation(a, b)
        _RELATIONS[key] = rel
        _RELATIONS[(b, a)] = rel.swapped()
    return rel


def conflict_points(a: Route, b: Route) -> list[Conflict]:
    """The crossings and overlaps of a and b as labelled points, sorted along a."""
    key = (a, b)
    found = _CONFLICTS.get(key)
    if found is None:
        found = _classify(a, b, relate(a, b))
        _CONFLICTS[key] = found
    return list(found)


def clear_cache() -> None:
    """Forget cached relations (they are otherwise kept for the life of the process)."""
    _RELATIONS.clear()
    _CONFLICTS.clear()


def _classify(a: Route, b: Route, rel: Relation) -> tuple[Conflict, ...]:
    out = [Conflict(sa, sb, "cross") for sa, sb in rel.crossings]
    for ov in rel.overlaps:
        at_a_start = ov.a_start <= TOLERANCE
        at_b_start = ov.b_start <= TOLERANCE
        whole = (
            at_a_start
            and at_b_start
            and ov.a_end >= a.length - TOLERANCE
            and ov.b_end >= b.length - TOLERANCE
        )
        kind: ConflictKind
        if whole:
            kind = "same"
        elif at_a_start or at_b_start:
            kind = "diverge"
        else:
            kind = "merge"
        out.append(Conflict(ov.a_start, ov.b_start, kind, ov))
    out.sort(key=lambda c: (c.s_a, c.s_b))
    return tuple(out)


# -- path against path ----------------------------------------------------------------------


def _compute_relation(a: Route, b: Route) -> Relation:
    points: list[tuple[float, float]] = []
    pieces: list[Overlap] = []
    boxes_b = [(_bbox(seg), sb, seg) for sb, seg in zip(b.segment_starts, b.segments, strict=True)]
    for sa, seg_a in zip(a.segment_starts, a.segments, strict=True):
        box_a = _bbox(seg_a)
        for box_b, sb, seg_b in boxes_b:
            if not _boxes_touch(box_a, box_b):
                continue
            hits, shared = _intersect(seg_a, seg_b)
            points += [(sa + ta, sb + tb) for ta, tb in hits]
            pieces += [Overlap(sa + ta0, sa + ta1, sb + tb0) for ta0, ta1, tb0 in shared]
    overlaps = _merge_overlaps(pieces)
    crossings = _transversal(a, b, points, overlaps)
    return Relation(tuple(crossings), tuple(overlaps))


def _merge_overlaps(pieces: list[Overlap]) -> list[Overlap]:
    """Fuse overlap pieces found segment by segment into maximal stretches."""
    out: list[Overlap] = []
    for ov in sorted(pieces):
        if (
            out
            and abs(ov.a_start - out[-1].a_end) <= TOLERANCE
            and abs(ov.b_start - out[-1].b_end) <= TOLERANCE
        ):
            out[-1] = out[-1]._replace(a_end=max(out[-1].a_end, ov.a_end))
        else:
            out.append(ov)
    return [ov for ov in out if ov.length > TOLERANCE]


def _transversal(
    a: Route, b: Route, points: list[tuple[float, float]], overlaps: list[Overlap]
) -> list[tuple[float, float]]:
    """Keep genuine crossings: drop tangential contacts, points inside a shared stretch, and
    the duplicates found at segment joins."""
    min_sin = math.sin(MIN_CROSSING_ANGLE)
    out: list[tuple[float, float]] = []
    for sa, sb in sorted(points):
        if (
            out
            and abs(sa - out[-1][0]) <= 1e3 * TOLERANCE
            and abs(sb - out[-1][1]) <= 1e3 * TOLERANCE
        ):
            continue
        if any(
            ov.a_start - TOLERANCE <= sa <= ov.a_end + TOLERANCE
            and abs(ov.b_at(sa) - sb) <= 1e3 * TOLERANCE
            for ov in overlaps
        ):
            continue
        ha, hb = a.pose(sa)[2], b.pose(sb)[2]
        if abs(math.sin(ha - hb)) < min_sin:
            continue
        out.append((sa, sb))
    return out


def _bbox(seg: Segment) -> tuple[float, float, float, float]:
    """A box around the segment (for arcs, the whole circle: cheap and safe)."""
    if isinstance(seg, Arc):
        cx, cy = seg.centre
        r = seg.radius
        return (cx - r, cy - r, cx + r, cy + r)
    x0, y0, _ = seg.start_pose
    x1, y1, _ = seg.end_pose
    return (min(x0, x1), min(y0, y1), max(x0, x1), max(y0, y1))


def _boxes_touch(p: tuple[float, ...], q: tuple[float, ...]) -> bool:
    t = 10 * TOLERANCE
    return p[0] <= q[2] + t and q[0] <= p[2] + t and p[1] <= q[3] + t and q[1] <= p[3] + t


# -- segment against segment ----------------------------------------------------------------
#
# Each routine returns (hits, shared): hits are (t_a, t_b) points where the centrelines meet
# (tangential or not: the caller filters), shared are (t_a0, t_a1, t_b0) same-direction
# coincident stretches. t is arc length from the segment's start. A new segment type needs a
# routine against each existing type, registered in _INTERSECTORS.

Hits = list[tuple[float, float]]
Shared = list[tuple[float, float, float]]
Intersector = Callable[[Segment, Segment], tuple[Hits, Shared]]


def _intersect(sa: Segment, sb: Segment) -> tuple[Hits, Shared]:
    routine = _INTERSECTORS.get((type(sa), type(sb)))
    if routine is not None:
        return routine(sa, sb)
    routine = _INTERSECTORS.get((type(sb), type(sa)))
    if routine is None:
        raise TypeError(
            f"no intersection routine for {type(sa).__name__} and {type(sb).__name__}: "
            "register one in sim_server.roads.conflicts._INTERSECTORS"
        )
    hits, shared = routine(sb, sa)
    return [(ta, tb) for tb, ta in hits], [_swap_shared(s) for s in shared]


def _swap_shared(s: tuple[float, float, float]) -> tuple[float, float, float]:
    tb0, tb1, ta0 = s
    return (ta0, ta0 + (tb1 - tb0), tb0)


def _in_range(t: float, length: float) -> bool:
    return -TOLERANCE <= t <= length + TOLERANCE


def _clamp(t: float, length: float) -> float:
    return min(max(t, 0.0), length)


def _line_line(p: Segment, q: Segment) -> tuple[Hits, Shared]:
    assert isinstance(p, Line) and isinstance(q, Line)
    ux, uy = p.direction
    vx, vy = q.direction
    wx, wy = q.x0 - p.x0, q.y0 - p.y0
    cross = ux * vy - uy * vx
    if abs(cross) <= 1e-12:
        if abs(wx * uy - wy * ux) > TOLERANCE:
            return [], []  # parallel, apart
        if ux * vx + uy * vy < 0.0:
            return [], []  # collinear but opposite: not a shared lane
        offset = wx * ux + wy * uy  # q's start, measured along p
        lo, hi = max(0.0, offset), min(p.length, offset + q.length)
        if hi - lo <= TOLERANCE:
            return [], []
        return [], [(lo, hi, lo - offset)]
    tp = (wx * vy - wy * vx) / cross
    tq = (wx * uy - wy * ux) / cross
    if _in_range(tp, p.length) and _in_range(tq, q.length):
        return [(_clamp(tp, p.length), _clamp(tq, q.length))], []
    return [], []


def _line_arc(p: Segment, q: Segment) -> tuple[Hits, Shared]:
    assert isinstance(p, Line) and isinstance(q, Arc)
    ux, uy = p.direction
    cx, cy = q.centre
    fx, fy = p.x0 - cx, p.y0 - cy
    half_b = ux * fx + uy * fy
    disc = half_b * half_b - (fx * fx + fy * fy - q.radius * q.radius)
    if disc < 0.0:
        return [], []
    root = math.sqrt(disc)
    hits: Hits = []
    for tp in {-half_b - root, -half_b + root}:
        if not _in_range(tp, p.length):
            continue
        x, y, _ = p.pose_at(tp)
        tq = q.param_of(x, y)
        if _in_range(tq, q.length):
            hits.append((_clamp(tp, p.length), _clamp(tq, q.length)))
    return hits, []


def _arc_arc(p: Segment, q: Segment) -> tuple[Hits, Shared]:
    assert isinstance(p, Arc) and isinstance(q, Arc)
    (px, py), (qx, qy) = p.centre, q.centre
    dx, dy = qx - px, qy - py
    d = math.hypot(dx, dy)
    if d <= TOLERANCE:
        if abs(p.radius - q.radius) > TOLERANCE or p.sign != q.sign:
            return [], []  # concentric but apart, or the same circle driven the other way
        return [], _same_circle(p, q)
    r1, r2 = p.radius, q.radius
    if d > r1 + r2 + TOLERANCE or d < abs(r1 - r2) - TOLERANCE:
        return [], []
    along = (r1 * r1 - r2 * r2 + d * d) / (2.0 * d)
    across = math.sqrt(max(0.0, r1 * r1 - along * along))
    bx, by = px + along * dx / d, py + along * dy / d
    hits: Hits = []
    for sgn in {-1.0, 1.0} if across > 0.0 else {1.0}:
        x, y = bx - sgn * across * dy / d, by + sgn * across * dx / d
        tp, tq = p.param_of(x, y), q.param_of(x, y)
        if _in_range(tp, p.length) and _in_range(tq, q.length):
            hits.append((_clamp(tp, p.length), _clamp(tq, q.length)))
    return hits, []


def _same_circle(p: Arc, q: Arc) -> Shared:
    """Overlap of two arcs on one circle turning the same way, in arc length."""
    r = p.radius
    start = q.param_of(*p.start_pose[:2])  # p's start measured along q ...
    offset = -start if start <= TOLERANCE else math.tau * r - start  # ... q's start along p
    shared: Shared = []
    for shift in (offset, offset - math.tau * r):
        lo, hi = max(0.0, shift), min(p.length, shift + q.length)
        if hi - lo > TOLERANCE:
            shared.append((lo, hi, lo - shift))
    return shared


_INTERSECTORS: dict[tuple[type, type], Intersector] = {
    (Line, Line): _line_line,
    (Line, Arc): _line_arc,
    (Arc, Arc): _arc_arc,
}


__all__ = [
    "MIN_CROSSING_ANGLE",
    "TOLERANCE",
    "Conflict",
    "ConflictKind",
    "Overlap",
    "Relation",
    "clear_cache",
    "conflict_points",
    "relate",
]
