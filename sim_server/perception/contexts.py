"""The paper's five perception contexts (Sec. "Perception and Contexts").

Each is a frozen dataclass whose fields are its severity parameters, registered under the kind
name used in config files. `detection_probability` is the per-step hot path: it is written with
plain floats and `math`, compares squared distances before taking a root, and returns early for
the common cases, because it runs for every (driver, car) pair at every simulated step.

Defaults are starting points, not the calibration: docs/design.md's "Calibration" section fixes the
severities of the experiments, measured on the solo drivers, and the experiment configs carry
them. Paper-derived relations to keep when calibrating:
- night's two severities differ by 5 % in decay rate, fog's by about 7 %. At the same x_tau a
  decay rate k times faster is y_tau' = y_tau ** k (τ' = τ / k).
- color_blind's p0 = 0.35 and 0.25 give 65 % and 75 % detection of a car of exactly the
  blindness colour.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field

from sim_server.perception.base import Context
from sim_server.perception.carview import CarView
from sim_server.perception.formulas import REDMEAN_MAX, redmean_distance
from sim_server.perception.masks import (
    DEFAULT_GRID,
    Sector,
    fov_masked_fraction,
    masked_fraction,
    sector_from_spec,
)
from sim_server.perception.registry import register_context
from sim_server.perception.validation import (
    require_color,
    require_positive,
    require_range,
)

_exp = math.exp
_sqrt = math.sqrt
_cos = math.cos
_sin = math.sin


@register_context("none")
@dataclass(frozen=True, kw_only=True)
class NoneContext(Context):
    """Error-free perception: every car within the sensing radius is detected."""

    def detection_probability(self, observer: CarView, target: CarView) -> float:
        dx = target.x - observer.x
        dy = target.y - observer.y
        return 1.0 if dx * dx + dy * dy <= self._r2 else 0.0


@dataclass(frozen=True, kw_only=True)
class DecayContext(Context):
    """Shared part of the distance-decay contexts: p = exp(-d/τ), τ = -x_tau / ln(y_tau).

    d is the distance between the two cars' centres. Severity is given as the paper does, as
    the point (x_tau m, probability y_tau) the decay passes through; smaller y_tau or x_tau is
    more severe. Not registered itself: it is a building block for night, fog and new kinds.
    """

    x_tau: float = 20.0
    y_tau: float = 0.5
    tau: float = field(init=False, compare=False)

    def __post_init__(self) -> None:
        super().__post_init__()
        x_tau = require_positive(self.kind, "x_tau", self.x_tau)
        y_tau = require_range(self.kind, "y_tau", self.y_tau, 0.0, 1.0, lo_open=True, hi_open=True)
        self._store("x_tau", x_tau)
        self._store("y_tau", y_tau)
        self._store("tau", -x_tau / math.log(y_tau))

    def detection_probability(self, observer: CarView, target: CarView) -> float:
        dx = target.x - observer.x
        dy = target.y - observer.y
        d2 = dx * dx + dy * dy
        if d2 > self._r2:
            return 0.0
        return _exp(-_sqrt(d2) / self.tau)

    def describe(self) -> dict[str, float]:
        return {"decay_tau": self.tau / (self.tau + self.sensing_radius)}


@register_context("fog")
@dataclass(frozen=True, kw_only=True)
class FogContext(DecayContext):
    """Fog (or any distance-driven loss): the decay in every direction, no lit region.

    Default severity: 50 % detection at 20 m (τ ≈ 28.9 m).
    """

    x_tau: float = 20.0
    y_tau: float = 0.5


@register_context("night")
@dataclass(frozen=True, kw_only=True)
class NightContext(DecayContext):
    """Night: certain detection of cars in the headlights, the decay everywhere else.

    The headlight region is the cone of half-angle `headlight_half_angle_deg` about the
    observer's heading, up to `headlight_range` m, both measured from the observer's centre; a
    car is lit when its centre is inside (a car half in the beam counts as lit or not by its
    centre, which keeps this a few multiplications). The paper varies only the decay between
    its night severities and keeps the headlights fixed. Default severity: 30 % detection at
    20 m outside the beam (τ ≈ 16.6 m); beam 30 m, ±20°.
    """

    x_tau: float = 20.0
    y_tau: float = 0.3
    headlight_range: float = 30.0
    headlight_half_angle_deg: float = 20.0
    _cos_half: float = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        super().__post_init__()
        rng = require_range(self.kind, "headlight_range", self.headlight_range, 0.0, math.inf)
        half = require_range(
            self.kind,
            "headlight_half_angle_deg",
            self.headlight_half_angle_deg,
            0.0,
            180.0,
            lo_open=True,
        )
        self._store("headlight_range", rng)
        self._store("headlight_half_angle_deg", half)
        self._store("_cos_half", math.cos(math.radians(half)))

    def in_headlights(self, observer: CarView, target: CarView) -> bool:
        """Whether the target's centre lies in the observer's headlight cone."""
        dx = target.x - observer.x
        dy = target.y - observer.y
        d = _sqrt(dx * dx + dy * dy)
        if d > self.headlight_range:
            return False
        h = observer.heading
        return dx * _cos(h) + dy * _sin(h) >= d * self._cos_half

    def detection_probability(self, observer: CarView, target: CarView) -> float:
        dx = target.x - observer.x
        dy = target.y - observer.y
        d2 = dx * dx + dy * dy
        if d2 > self._r2:
            return 0.0
        d = _sqrt(d2)
        if d <= self.headlight_range:
            h = observer.heading
            # cos(bearing) >= cos(half-angle), multiplied through by d to avoid a division.
            if dx * _cos(h) + dy * _sin(h) >= d * self._cos_half:
                return 1.0
        return _exp(-d / self.tau)

    def describe(self) -> dict[str, float]:
        features = super().describe()
        features["headlight_range"] = min(1.0, self.headlight_range / self.sensing_radius)
        features["headlight_half_angle"] = self.headlight_half_angle_deg / 180.0
        return features


@register_context("distracted")
@dataclass(frozen=True, kw_only=True)
class DistractedContext(Context):
    """Distraction or a blocked sensor: masked regions of the field of view.

    A car is detected with probability equal to the fraction of its area outside the masks
    (`masked_fraction`, sampled on a `grid` of points over the car). `masks` are Sectors in the
    observer's frame, given in configs as [start_deg, end_deg(, r_min, r_max)] lists or dicts;
    `full=True` (or a mask covering the whole sensing disc) detects nothing, the paper's
    distracted driver. There is no default mask: an empty list would silently be the `none`
    context, so one of the two must be given.
    """

    masks: tuple[Sector, ...] = ()
    full: bool = False
    grid: tuple[int, int] = DEFAULT_GRID
    _blind: bool = field(init=False, repr=False, compare=False)
    _quadrants: tuple[float, float, float, float] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        super().__post_init__()
        if isinstance(self.full, bool):
            full = self.full
        else:
            raise ValueError(f"{self.kind}: full must be true or false, got {self.full!r}")
        masks = self.masks
        if isinstance(masks, (Sector, Mapping, str)) or not isinstance(masks, Iterable):
            raise ValueError(
                f"{self.kind}: masks must be a list of sectors, e.g. [[30, 150]], got {masks!r}"
            )
        try:
            masks = tuple(sector_from_spec(m) for m in masks)
        except ValueError as exc:
            raise ValueError(f"{self.kind}: {exc}") from None
        if not full and not masks:
            raise ValueError(
                f"{self.kind}: give masks=[[start_deg, end_deg], ...] or full=true "
                f"(no masks would be the 'none' context)"
            )
        grid = self.grid
        if not (
            isinstance(grid, (tuple, list))
            and len(grid) == 2
            and all(isinstance(n, int) and not isinstance(n, bool) and n >= 1 for n in grid)
        ):
            raise ValueError(f"{self.kind}: grid must be [nx, ny] with integers >= 1, got {grid!r}")
        self._store("masks", masks)
        self._store("grid", (grid[0], grid[1]))
        blind = full or any(m.covers_disc(self.sensing_radius) for m in masks)
        self._store("_blind", blind)
        if blind:
            quadrants = (1.0, 1.0, 1.0, 1.0)
        else:
            quadrants = tuple(
                fov_masked_fraction(masks, self.sensing_radius, lo, lo + 90.0)
                for lo in (-45.0, 45.0, 135.0, 225.0)
            )
        self._store("_quadrants", quadrants)

    def detection_probability(self, observer: CarView, target: CarView) -> float:
        if self._blind:
            return 0.0
        dx = target.x - observer.x
        dy = target.y - observer.y
        if dx * dx + dy * dy > self._r2:
            return 0.0
        return 1.0 - masked_fraction(target, observer, self.masks, self.grid)

    def describe(self) -> dict[str, float]:
        front, left, rear, right = self._quadrants
        return {
            "masked_front": front,
            "masked_left": left,
            "masked_rear": rear,
            "masked_right": right,
        }


@register_context("color_blind")
@dataclass(frozen=True, kw_only=True)
class ColorBlindContext(Context):
    """Failed recognition of cars coloured like a blindness colour, at any distance.

    p = 1 - p0 · max(0, 1 - d/d0), d the redmean distance between the car's colour and
    `blind_color`. p0 = 0.35 / 0.25 are the paper's severities (65 % / 75 % detection at exactly
    the blindness colour). d0 = 120 is ours: shades of one hue lie below it (red (200,30,30) vs
    crimson 59, vs dark red 86, vs pure red 119) and colours one would call different above it
    (closest pairs among common car colours: navy/black 138, white/silver 147, orange/yellow
    163; red vs blue 393), so only look-alikes of the blindness colour are affected. The
    context does nothing unless the scenario paints a car near `blind_color`.
    """

    blind_color: tuple[int, int, int] = (200, 30, 30)
    p0: float = 0.35
    d0: float = 120.0
    # Memo of p by car colour: a scenario has a handful of colours, and a dict lookup is a
    # fraction of the redmean arithmetic. Bounded so random per-episode colours cannot grow it.
    _p_by_color: dict[tuple[int, int, int], float] = field(
        init=False, repr=False, compare=False, default_factory=dict
    )

    def __post_init__(self) -> None:
        super().__post_init__()
        self._store("blind_color", require_color(self.kind, "blind_color", self.blind_color))
        self._store("p0", require_range(self.kind, "p0", self.p0, 0.0, 1.0))
        self._store("d0", require_positive(self.kind, "d0", self.d0))

    def probability_for_color(self, color: tuple[int, int, int]) -> float:
        """Detection probability of a car of this colour within the sensing radius."""
        d = redmean_distance(color, self.blind_color)
        return 1.0 if d >= self.d0 else 1.0 - self.p0 * (1.0 - d / self.d0)

    def detection_probability(self, observer: CarView, target: CarView) -> float:
        dx = target.x - observer.x
        dy = target.y - observer.y
        if dx * dx + dy * dy > self._r2:
            return 0.0
        color = target.color
        try:
            p = self._p_by_color.get(color)
        except TypeError:  # an unhashable colour (a list): correct, just not memoised
            return self.probability_for_color(color)
        if p is None:
            if len(self._p_by_color) >= 1024:
                self._p_by_color.clear()
            p = self._p_by_color[color] = self.probability_for_color(color)
        return p

    def describe(self) -> dict[str, float]:
        r, g, b = self.blind_color
        return {
            "blind_r": r / 255.0,
            "blind_g": g / 255.0,
            "blind_b": b / 255.0,
            "color_miss_p0": self.p0,
            "color_d0": self.d0 / REDMEAN_MAX,
        }
