"""A car's route: a chain of analytic segments indexed by arc length ``s``.

Cars follow their path exactly, so the simulator asks a path for a pose several times per step
and per car. Everything called per step (:meth:`Route.pose`, :meth:`Route.section`,
:meth:`Route.next_change`) is therefore plain floats, ``math`` and ``bisect`` over precomputed
tuples; numpy appears only in :meth:`Route.sample`, which is for rendering.

Headings along a path are *continuous*, not wrapped to (-pi, pi]: a path that turns left from
westbound reads pi, then pi + a little, so headings can be differenced and interpolated along
it. Wrap them (:func:`sim_server.roads.geometry.wrap_angle`) to compare with other angles.
"""

from __future__ import annotations

import math
from bisect import bisect_right
from collections.abc import Callable, Iterable
from typing import Any, NamedTuple

import numpy as np

from .geometry import Arc, Line, Pose, Section, Segment

JOIN_TOLERANCE = 1e-6
"""Metres (and radians) by which consecutive segments may miss each other when chained."""

Cell = tuple[int, int]


class Span(NamedTuple):
    """A maximal stretch ``[start, end)`` of a path under one road section."""

    start: float
    end: float
    section: Section


class Route:
    """An immutable route: segments chained end to start, indexed by arc length.

    ``s`` runs from 0 at the start to :attr:`length` at the end. Outside that range
    :meth:`pose` extrapolates along the end tangents, because a car may overshoot its goal
    (or start behind its path) and must still have a well-defined pose; the extrapolated
    stretches count as STRAIGHT road.

    Equality and hashing are by name and geometry, with an identity shortcut: the same path
    built twice (or deep-copied in a snapshot) hits the same relation cache entry.
    """

    __slots__ = (
        "_change_s",
        "_end",
        "_evals",
        "_ext_sections",
        "_hash",
        "_key",
        "_n",
        "_start",
        "_starts",
        "cells",
        "length",
        "memo",
        "name",
        "segment_starts",
        "segments",
        "spans",
    )

    name: str
    cells: tuple[Cell, ...]
    segments: tuple[Segment, ...]
    segment_starts: tuple[float, ...]
    length: float
    spans: tuple[Span, ...]
    _starts: list[float]
    _evals: tuple[Callable[[float], Pose], ...]
    _n: int
    _start: tuple[float, float, float, float, float]
    _end: tuple[float, float, float, float, float]
    _change_s: list[float]
    _ext_sections: tuple[Section, ...]
    _key: tuple[Any, ...]
    _hash: int
    memo: dict[Any, Any]
    """A place for data derived from this path by other modules, each under a key of its
    own (:func:`sim_server.drivers.speed_plan.speed_plan`): the path never changes, so what
    is derived from it once holds for as long as the path lives. Not part of its identity."""

    def __init__(self, segments: Iterable[Segment], name: str, cells: Iterable[Cell] = ()) -> None:
        segs = _chain(segments)
        starts = _cumulative_starts(segs)
        length = starts[-1] + segs[-1].length
        spans = _merge_spans(segs, starts, length)
        change_s, ext_sections = _changes(spans, length)
        sx, sy, sh = segs[0].start_pose
        ex, ey, eh = segs[-1].end_pose
        key = (name, tuple(seg.key for seg in segs))
        init = object.__setattr__
        init(self, "name", str(name))
        init(self, "cells", tuple((int(i), int(j)) for i, j in cells))
        init(self, "segments", segs)
        init(self, "segment_starts", starts)
        init(self, "length", length)
        init(self, "spans", spans)
        init(self, "_starts", list(starts))
        init(self, "_evals", tuple(seg.pose_at for seg in segs))
        init(self, "_n", len(segs))
        init(self, "_start", (sx, sy, sh, math.cos(sh), math.sin(sh)))
        init(self, "_end", (ex, ey, eh, math.cos(eh), math.sin(eh)))
        init(self, "_change_s", change_s)
        init(self, "_ext_sections", ext_sections)
        init(self, "_key", key)
        init(self, "_hash", hash(key))
        init(self, "memo", {})

    # -- per-step queries (hot: keep them free of allocation beyond the result tuple) --------

    def pose(self, s: float) -> Pose:
        """(x, y, heading) at arc length ``s``; beyond either end, along the end tangent."""
        if s <= 0.0:
            x, y, h, c, sn = self._start
            return (x + s * c, y + s * sn, h)
        if s >= self.length:
            x, y, h, c, sn = self._end
            d = s - self.length
            return (x + d * c, y + d * sn, h)
        if self._n == 1:
            return self._evals[0](s)
        i = bisect_right(self._starts, s) - 1
        return self._evals[i](s - self._starts[i])

    def piece_at(self, s: float) -> tuple[float, float, float, Callable[[float], Pose]] | None:
        """(lo, hi, start, pose_at) such that ``pose(x) == pose_at(x - start)`` for every x
        with ``lo <= x < hi``, the stretch of one segment around ``s`` inside (0, length);
        None outside it. For a caller that follows a car along its path (``Episode._place``):
        the same evaluation as :meth:`pose`'s, without its range checks and bisection."""
        if not 0.0 < s < self.length:
            return None
        i = 0 if self._n == 1 else bisect_right(self._starts, s) - 1
        start = self._starts[i]
        lo = start if start > 0.0 else math.nextafter(0.0, 1.0)  # pose(0.0) extrapolates
        hi = self._starts[i + 1] if i + 1 < self._n else self.length
        return (lo, hi, start, self._evals[i])

    def section(self, s: float) -> Section:
        """The road section at ``s``; spans are half-open, so a turn's first point is in the
        turn and its last point is already past it. Outside [0, length): STRAIGHT."""
        return self._ext_sections[bisect_right(self._change_s, s)]

    def next_change(self, s: float) -> tuple[float, Section] | None:
        """The first section change strictly ahead of ``s``, as (s_change, new section), or
        None when the section stays the same to the end (and beyond).

        What a driver needs to brake in time for a turn: the distance ``s_change - s`` and the
        section, hence the speed limit, that starts there. Inside a turn it returns where the
        turn ends.
        """
        i = bisect_right(self._change_s, s)
        if i < len(self._change_s):
            return (self._change_s[i], self._ext_sections[i + 1])
        return None

    def section_changes(self) -> tuple[tuple[float, ...], tuple[Section, ...]]:
        """The section change points over the whole real line and the section on each stretch
        around them (one more section than points): what :meth:`section` and
        :meth:`next_change` bisect into, for callers that precompute per path
        (:class:`sim_server.drivers.speed_plan.SpeedPlan`)."""
        return tuple(self._change_s), self._ext_sections

    # -- everything else ----------------------------------------------------------------------

    @property
    def start_pose(self) -> Pose:
        return self.pose(0.0)

    @property
    def end_pose(self) -> Pose:
        return self.pose(self.length)

    def sample(self, ds: float) -> np.ndarray:
        """Poses every ``ds`` metres from 0, always including the end: shape (N, 3).

        For rendering and offline analysis only; each row is one :meth:`pose` call.
        """
        if not ds > 0.0:
            raise ValueError(f"ds must be positive, got {ds}")
        n = max(1, math.ceil(self.length / ds - 1e-9))
        s = [min(k * ds, self.length) for k in range(n)] + [self.length]
        return np.array([self.pose(v) for v in s], dtype=float)

    def __repr__(self) -> str:
        return f"Route({self.name!r}, length={self.length:.3f}, segments={self._n})"

    def __eq__(self, other: object) -> bool:
        if self is other:
            return True
        if not isinstance(other, Route):
            return NotImplemented
        return self._hash == other._hash and self._key == other._key

    def __hash__(self) -> int:
        return self._hash

    def __setattr__(self, name: str, value: object) -> None:
        raise AttributeError("Route is immutable")

    def __delattr__(self, name: str) -> None:
        raise AttributeError("Route is immutable")

    def __reduce__(self) -> tuple[Any, ...]:
        return (Route, (self.segments, self.name, self.cells))

    def __copy__(self) -> Route:
        return self

    def __deepcopy__(self, memo: dict[int, Any]) -> Route:
        return self


def _chain(segments: Iterable[Segment]) -> tuple[Segment, ...]:
    """Validate that segments join (position and heading) and normalise them: headings made
    continuous across joins, and collinear lines of the same section fused into one."""
    out: list[Segment] = []
    for seg in segments:
        if not out:
            out.append(seg)
            continue
        px, py, ph = out[-1].end_pose
        x, y, h = seg.start_pose
        gap = math.hypot(x - px, y - py)
        turns = round((ph - h) / math.tau)
        kink = abs(h + turns * math.tau - ph)
        if gap > JOIN_TOLERANCE or kink > JOIN_TOLERANCE:
            raise ValueError(
                f"segments do not join: {out[-1]!r} ends at ({px:g}, {py:g}, {ph:.6g}) but "
                f"{seg!r} starts at ({x:g}, {y:g}, {h:.6g})"
            )
        if turns:
            seg = seg.with_heading(h + turns * math.tau)
        prev = out[-1]
        if (
            isinstance(prev, Line)
            and isinstance(seg, Line)
            and prev.section == seg.section
            and abs(prev.heading - seg.heading) <= 1e-12
        ):
            out[-1] = prev.extended(seg.length)
        else:
            out.append(seg)
    if not out:
        raise ValueError("a Route needs at least one segment")
    return tuple(out)


def _cumulative_starts(segs: tuple[Segment, ...]) -> tuple[float, ...]:
    starts = [0.0]
    for seg in segs[:-1]:
        starts.append(starts[-1] + seg.length)
    return tuple(starts)


def _merge_spans(
    segs: tuple[Segment, ...], starts: tuple[float, ...], length: float
) -> tuple[Span, ...]:
    """Runs of segments under one section, as half-open spans covering [0, length)."""
    spans: list[Span] = []
    for seg, s0 in zip(segs, starts, strict=True):
        if spans and spans[-1].section == seg.section:
            spans[-1] = spans[-1]._replace(end=s0 + seg.length)
        else:
            spans.append(Span(s0, s0 + seg.length, seg.section))
    spans[-1] = spans[-1]._replace(end=length)
    return tuple(spans)


def _changes(spans: tuple[Span, ...], length: float) -> tuple[list[float], tuple[Section, ...]]:
    """Section change points over the whole real line: STRAIGHT before 0 and after ``length``
    (the extrapolated tangents) around the path's own spans.

    Returns the change positions and the section on each stretch between them (one more
    section than positions), which is what :meth:`Route.section` bisects into.
    """
    change_s: list[float] = []
    sections: list[Section] = [Section.STRAIGHT]
    for span in spans:
        if span.section != sections[-1]:
            change_s.append(span.start)
            sections.append(span.section)
    if sections[-1] != Section.STRAIGHT:
        change_s.append(length)
        sections.append(Section.STRAIGHT)
    return change_s, tuple(sections)


__all__ = ["JOIN_TOLERANCE", "Arc", "Line", "Route", "Span"]
