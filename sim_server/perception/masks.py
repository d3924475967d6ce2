"""Masks over a driver's field of view, and the fraction of a car they hide.

A mask is a region fixed to the *observer* (it turns with the car), which is how distraction or
a blocked sensor behaves: "I don't look left", not "I don't look north-west". The only shape is
the annular `Sector`, because bearings and ranges are what a field of view is made of; unions of
sectors cover anything else one needs (a rectangle ahead is well approximated by a few).

The paper detects a partly hidden car with probability equal to its visible area fraction.
`masked_fraction` estimates that fraction on a fixed grid of sample points (the midpoint rule)
over the car's rectangle, after a bounding-circle test that answers the common cases (car wholly
inside or wholly outside every mask) without sampling.

Discretisation error of the grid (nx points along the car, ny across): for one straight mask
edge crossing the car, the estimate is off by at most 1/(2·nx) when the edge runs across the
car and 1/(2·ny) when it runs along it; the default 6x4 grid gives <= 1/12 and <= 1/8.
Measured against a 96x40 grid over ~400 random poses where the car straddles a mask edge: 6x4
errs by 0.016 on average and 0.08 at most (5x3: 0.026 and 0.20); see
tests/sim/perception/test_masks.py.
Even grid sizes are deliberate: with an odd size a column or row of sample points lies on the
car's centre line, so a mask edge through the centre of the car (e.g. "the left half of the view"
with a car straight ahead) would give 2/3 instead of 1/2.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from sim_server.perception.carview import CarView

TWO_PI = 2.0 * math.pi

#: Sample points along (x) and across (y) the car; even numbers, see the module docstring.
DEFAULT_GRID: tuple[int, int] = (6, 4)


@dataclass(frozen=True, slots=True)
class Sector:
    """An annular sector of the observer's field of view.

    Bearings are degrees relative to the observer's heading, counter-clockwise positive
    (0 straight ahead, +90 left, -90 right, ±180 behind). The sector runs counter-clockwise from
    start_deg to end_deg, so it may straddle the rear: Sector(150, 210) is the 60° behind the
    car. Ranges are metres from the observer's centre, r_min <= r <= r_max. Sector(-180, 180)
    (the default r range) masks everything.
    """

    start_deg: float
    end_deg: float
    r_min: float = 0.0
    r_max: float = math.inf
    # Precomputed for the per-call tests: start bearing in [0, 2π) and span in (0, 2π]; unit
    # vectors of the two edges; whether the range limits matter; which angular test applies.
    _start: float = field(init=False, repr=False, compare=False)
    _span: float = field(init=False, repr=False, compare=False)
    _e0: tuple[float, float] = field(init=False, repr=False, compare=False)
    _e1: tuple[float, float] = field(init=False, repr=False, compare=False)
    _ranged: bool = field(init=False, repr=False, compare=False)
    _r2: tuple[float, float] = field(init=False, repr=False, compare=False)
    _mode: int = field(init=False, repr=False, compare=False)  # 0 all, 1 wedge <= π, 2 wider

    def __post_init__(self) -> None:
        for name in ("start_deg", "end_deg", "r_min", "r_max"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or value != value:
                raise ValueError(f"Sector.{name} must be a number, got {value!r}")
            object.__setattr__(self, name, float(value))
        span = self.end_deg - self.start_deg
        if not 0.0 < span <= 360.0:
            raise ValueError(
                f"Sector runs counter-clockwise from start_deg to end_deg, so it needs "
                f"0 < end_deg - start_deg <= 360; got {self.start_deg} -> {self.end_deg} "
                f"(for a sector across the rear use e.g. Sector(150, 210))"
            )
        if self.r_min < 0.0 or not self.r_max > self.r_min:
            raise ValueError(
                f"Sector needs 0 <= r_min < r_max, got r_min={self.r_min}, r_max={self.r_max}"
            )
        start = math.radians(self.start_deg)
        end = math.radians(self.end_deg)
        setattr_ = object.__setattr__
        setattr_(self, "_start", start % TWO_PI)
        setattr_(self, "_span", math.radians(span))
        setattr_(self, "_e0", (math.cos(start), math.sin(start)))
        setattr_(self, "_e1", (math.cos(end), math.sin(end)))
        setattr_(self, "_ranged", self.r_min > 0.0 or self.r_max < math.inf)
        setattr_(self, "_r2", (self.r_min * self.r_min, self.r_max * self.r_max))
        setattr_(self, "_mode", 0 if span >= 360.0 else (1 if span <= 180.0 else 2))

    @property
    def is_full(self) -> bool:
        """Whether the sector hides every bearing and range."""
        return self._span >= TWO_PI and self.r_min == 0.0 and self.r_max == math.inf

    def covers_disc(self, radius: float) -> bool:
        """Whether the sector hides the whole disc of the given radius (a sensing disc)."""
        return self._span >= TWO_PI and self.r_min == 0.0 and self.r_max >= radius

    def contains(self, fx: float, fy: float) -> bool:
        """Whether a point given in the observer's frame (x ahead, y left) is masked.

        Edges and range limits are inclusive. The bearing test uses cross products with the
        edge directions rather than atan2 (no trigonometry per sample point): for a wedge of
        at most 180° the point must be left of the start edge and right of the end edge; for a
        wider one, either (the complement is the narrow wedge where both fail).
        """
        if self._ranged:
            r2 = fx * fx + fy * fy
            lo, hi = self._r2
            if r2 < lo or r2 > hi:
                return False
        mode = self._mode
        if mode == 0:
            return True
        c0, s0 = self._e0
        c1, s1 = self._e1
        left_of_start = c0 * fy - s0 * fx >= 0.0
        right_of_end = fx * s1 - fy * c1 >= 0.0
        if mode == 1:
            return left_of_start and right_of_end
        return left_of_start or right_of_end

    def to_spec(self) -> dict[str, float]:
        """Plain-data form, accepted back by `sector_from_spec` (for logs and configs)."""
        spec: dict[str, float] = {"start_deg": self.start_deg, "end_deg": self.end_deg}
        if self.r_min != 0.0:
            spec["r_min"] = self.r_min
        if self.r_max != math.inf:
            spec["r_max"] = self.r_max
        return spec


FULL_SECTOR = Sector(-180.0, 180.0)


def sector_from_spec(spec: Sector | Mapping[str, Any] | Sequence[float]) -> Sector:
    """A `Sector` from config data: a Sector, a dict of its fields, or [start, end(, r_min, r_max)].

    Config files (TOML, JSON) cannot hold Python objects, so masks arrive as plain data.
    """
    if isinstance(spec, Sector):
        return spec
    if isinstance(spec, Mapping):
        unknown = sorted(set(spec) - {"start_deg", "end_deg", "r_min", "r_max"})
        if unknown:
            raise ValueError(
                f"unknown Sector field(s) {', '.join(unknown)}; "
                f"accepted: start_deg, end_deg, r_min, r_max"
            )
        try:
            return Sector(**spec)
        except TypeError as exc:
            raise ValueError(f"a Sector needs start_deg and end_deg: {exc}") from None
    if isinstance(spec, Sequence) and not isinstance(spec, str) and 2 <= len(spec) <= 4:
        return Sector(*spec)
    raise ValueError(
        f"a mask must be a Sector, a dict with start_deg/end_deg(/r_min/r_max) or a list "
        f"[start_deg, end_deg(, r_min, r_max)]; got {spec!r}"
    )


_grid_cache: dict[tuple[int, int], tuple[tuple[float, float], ...]] = {}


def _grid(grid: tuple[int, int]) -> tuple[tuple[float, float], ...]:
    """Cell-centre sample points of the unit car rectangle [-1/2, 1/2]², cached per grid size."""
    points = _grid_cache.get(grid)
    if points is None:
        nx, ny = grid
        if nx < 1 or ny < 1:
            raise ValueError(f"masked_fraction grid must be at least 1x1, got {grid!r}")
        points = tuple(
            ((i + 0.5) / nx - 0.5, (j + 0.5) / ny - 0.5) for i in range(nx) for j in range(ny)
        )
        _grid_cache[grid] = points
    return points


def masked_fraction(
    target: CarView,
    observer: CarView,
    masks: Sequence[Sector],
    grid: tuple[int, int] = DEFAULT_GRID,
) -> float:
    """Fraction of the target car's area that lies inside the union of the observer's masks.

    Exact (0 or 1) when the car's bounding circle is wholly inside one mask or outside all;
    otherwise the share of the grid's sample points that some mask contains (see the module
    docstring for the discretisation error). Ranges and bearings are measured from the
    observer's centre.
    """
    if not masks:
        return 0.0
    ch = math.cos(observer.heading)
    sh = math.sin(observer.heading)
    dx = target.x - observer.x
    dy = target.y - observer.y
    # Target centre in the observer's frame (x ahead, y left).
    fx = dx * ch + dy * sh
    fy = dy * ch - dx * sh
    d = math.hypot(fx, fy)
    rad = 0.5 * math.hypot(target.length, target.width)

    # Bounding-circle pass: the circle spans ranges [d - rad, d + rad] and, seen from the
    # observer, bearings bearing ± half (all bearings if the observer is inside it).
    if d > rad:
        half = math.asin(rad / d)
        lo = math.atan2(fy, fx) - half
        width = 2.0 * half
    else:
        lo = 0.0
        width = TWO_PI
    near = d - rad if d > rad else 0.0
    far = d + rad
    all_outside = True
    for m in masks:
        if far < m.r_min or near > m.r_max:
            continue  # disjoint in range
        offset = (lo - m._start) % TWO_PI
        if offset >= m._span and offset + width <= TWO_PI:
            continue  # disjoint in bearing
        if m.r_min <= near and far <= m.r_max and (m._span >= TWO_PI or offset + width <= m._span):
            return 1.0  # wholly inside this mask
        all_outside = False
    if all_outside:
        return 0.0

    # Straddling case: sample the rectangle. Local (u, v) on the target, along and across its
    # heading, rotated by the relative heading into the observer's frame.
    rel = target.heading - observer.heading
    cr = math.cos(rel)
    sr = math.sin(rel)
    length = target.length
    width_car = target.width
    ax, ay = length * cr, length * sr  # observer-frame vector of the car's length axis
    bx, by = -width_car * sr, width_car * cr  # ... and of its width axis
    # Sector.contains, inlined over pre-unpacked parameters: a method call and attribute reads
    # per sample point cost ~10 % more in this, the slowest path of perception.
    tests = [(m._ranged, *m._r2, m._mode, *m._e0, *m._e1) for m in masks]
    points = _grid(grid)
    hidden = 0
    for u, v in points:
        px = fx + u * ax + v * bx
        py = fy + u * ay + v * by
        for ranged, lo2, hi2, mode, c0, s0, c1, s1 in tests:
            if ranged:
                r2 = px * px + py * py
                if r2 < lo2 or r2 > hi2:
                    continue
            if mode == 0:
                hidden += 1
                break
            a = c0 * py - s0 * px >= 0.0
            b = px * s1 - py * c1 >= 0.0
            if (a and b) if mode == 1 else (a or b):
                hidden += 1
                break
    return hidden / len(points)


def fov_masked_fraction(
    masks: Iterable[Sector],
    radius: float,
    bearing_from_deg: float = -180.0,
    bearing_to_deg: float = 180.0,
    bins_per_degree: int = 4,
) -> float:
    """Fraction of the area of the sensing disc (within a bearing range) hidden by the masks.

    A severity summary for the manager's features, computed once per context, not per step:
    bearings are binned (error <= half a bin at each sector edge), ranges are exact per bin.
    The bearing range runs counter-clockwise like a Sector's.
    """
    masks = tuple(masks)
    span_deg = bearing_to_deg - bearing_from_deg
    if not 0.0 < span_deg <= 360.0:
        raise ValueError(f"bearing range must satisfy 0 < to - from <= 360, got {span_deg}")
    n = max(1, round(span_deg * bins_per_degree))
    r2 = radius * radius
    hidden = 0.0
    for k in range(n):
        b = math.radians(bearing_from_deg + (k + 0.5) * span_deg / n)
        # Radial intervals of the masks that cover this bearing, clipped to the disc, merged.
        spans = sorted(
            (m.r_min, min(m.r_max, radius))
            for m in masks
            if m.r_min < radius and (b - m._start) % TWO_PI <= m._span
        )
        covered = 0.0
        cur_lo = cur_hi = -1.0
        for lo, hi in spans:
            if lo > cur_hi:
                if cur_hi > cur_lo:
                    covered += cur_hi * cur_hi - cur_lo * cur_lo
                cur_lo, cur_hi = lo, hi
            elif hi > cur_hi:
                cur_hi = hi
        if cur_hi > cur_lo:
            covered += cur_hi * cur_hi - cur_lo * cur_lo
        hidden += covered / r2
    return hidden / n
