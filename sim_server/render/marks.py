"""Drawing primitives of a replay: the view from world metres to pixels, fonts, the colours of
the marks, cars, solid/dashed/dotted outlines, wedges, markers. Shared by the map and the
legend, so a mark in the legend is drawn by the same code as on the map."""

from __future__ import annotations

import functools
import itertools
import math
from collections.abc import Sequence

try:
    from PIL import ImageDraw, ImageFont
except ImportError as exc:  # pragma: no cover - exercised only without the extra
    raise ImportError("rendering needs the 'render' extra: pip install '.[render]'") from exc

from sim_server.episodes import Scenario

Color = tuple[int, ...]
Point = tuple[float, float]

ROAD = (70, 70, 76)
GROUND = (28, 40, 30)
PANEL = (18, 18, 22)
TEXT = (240, 240, 240)
DIM = (170, 170, 178)
POINT_MARK = (255, 255, 255)
COLLISION = (255, 40, 40)
HEADLIGHT = (255, 240, 150)
MASKED = (0, 0, 0)
#: The drivers' colours, by their index in the team: rings, regions, trail, caption.
DRIVER_COLORS: tuple[Color, ...] = (
    (255, 170, 0),  # amber
    (0, 225, 255),  # cyan
    (255, 80, 220),  # magenta
    (150, 255, 60),  # lime
)
#: Map pixels per 800: fonts and line widths scale with the frame.
BASE = 800


def driver_color(i: int) -> Color:
    return DRIVER_COLORS[i % len(DRIVER_COLORS)]


def scale(size: int, n: float) -> int:
    """``n`` pixels at an 800 px map, at this map size (at least 1)."""
    return max(1, round(n * size / BASE))


@functools.lru_cache(maxsize=64)
def font(size: int, n: float = 17) -> ImageFont.FreeTypeFont | ImageFont.ImageFont:
    """Pillow's built-in font at ``n`` px for an 800 px map: readable at any frame size
    (loaded once per pixel size)."""
    return ImageFont.load_default(size=max(9, scale(size, n)))


class View:
    """The whole map, square, with a margin: world metres to pixels."""

    def __init__(self, scenario: Scenario, size: int) -> None:
        x_min, y_min, x_max, y_max = scenario.road_map.bounds
        margin = 6.0
        self.x0, self.y1 = x_min - margin, y_max + margin
        span = max(x_max - x_min, y_max - y_min) + 2 * margin
        self.k = size / span
        self.size = size

    @classmethod
    def around(cls, x: float, y: float, span: float, size: int) -> View:
        """A ``size`` px square of ``span`` m centred on (x, y): the zoomed inset."""
        view = cls.__new__(cls)
        view.x0, view.y1 = x - span / 2, y + span / 2
        view.k, view.size = size / span, size
        return view

    def px(self, x: float, y: float) -> Point:
        return ((x - self.x0) * self.k, (self.y1 - y) * self.k)


def car_corners(
    view: View, pose: Sequence[float], length: float, width: float, grow: float = 0
) -> list[Point]:
    """The car's rectangle in pixels, grown by ``grow`` pixels on every side."""
    x, y, h = pose
    c, s = math.cos(h), math.sin(h)
    hl, hw = length / 2 + grow / view.k, width / 2 + grow / view.k
    return [
        view.px(x + lx * c - ly * s, y + lx * s + ly * c)
        for lx, ly in ((hl, hw), (hl, -hw), (-hl, -hw), (-hl, hw))
    ]


def dashed(
    d: ImageDraw.ImageDraw, pts: Sequence[Point], fill: Color, width: int, on: float, off: float
) -> None:
    """A closed outline through ``pts`` drawn ``on`` pixels, skipped ``off``, repeatedly along
    the whole perimeter (dash k covers [k·(on+off), k·(on+off) + on] of it)."""
    period = max(on + off, 1e-6)
    start = 0.0  # perimeter position of the segment's start
    for (x0, y0), (x1, y1) in itertools.pairwise([*pts, pts[0]]):
        seg = math.hypot(x1 - x0, y1 - y0)
        if seg <= 0.0:
            continue
        for k in range(math.floor(start / period), math.ceil((start + seg) / period)):
            a = max(0.0, k * period - start) / seg
            b = min(seg, k * period + on - start) / seg
            if b > a:
                d.line(
                    [
                        (x0 + (x1 - x0) * a, y0 + (y1 - y0) * a),
                        (x0 + (x1 - x0) * b, y0 + (y1 - y0) * b),
                    ],
                    fill=fill,
                    width=width,
                )
        start += seg


def outline(
    d: ImageDraw.ImageDraw, pts: Sequence[Point], color: Color, style: str, width: int
) -> None:
    """A ring around a car: ``solid`` (detected), ``dashed`` (missed), ``dotted`` (colour not
    recognised)."""
    if style == "solid":
        d.line([*pts, pts[0]], fill=color, width=width, joint="curve")
    elif style == "dashed":
        dashed(d, pts, color, width, on=3.0 * width, off=2.5 * width)
    else:
        dashed(d, pts, color, width, on=1.0 * width, off=1.6 * width)


def circle_pts(cx: float, cy: float, r: float, n: int = 72) -> list[Point]:
    return [
        (cx + r * math.cos(2 * math.pi * i / n), cy + r * math.sin(2 * math.pi * i / n))
        for i in range(n)
    ]


def wedge(view: View, x: float, y: float, h: float, r: float, a0: float, a1: float) -> list[Point]:
    """A circular sector at (x, y) of radius ``r`` m from ``a0`` to ``a1`` degrees off heading
    ``h`` (radians), as a pixel polygon."""
    pts = [view.px(x, y)]
    n = max(2, int(abs(a1 - a0) / 5) + 1)
    for i in range(n + 1):
        a = h + math.radians(a0 + (a1 - a0) * i / n)
        pts.append(view.px(x + r * math.cos(a), y + r * math.sin(a)))
    return pts


def diamond(cx: float, cy: float, r: float) -> list[Point]:
    return [(cx, cy - r), (cx + r, cy), (cx, cy + r), (cx - r, cy)]


def triangle(cx: float, cy: float, r: float) -> list[Point]:
    return [(cx, cy - r), (cx + 0.87 * r, cy + 0.5 * r), (cx - 0.87 * r, cy + 0.5 * r)]


def star(cx: float, cy: float, r: float, spikes: int = 8) -> list[Point]:
    """A burst: the collision mark."""
    pts = []
    for i in range(2 * spikes):
        rr = r if i % 2 == 0 else r * 0.45
        a = math.pi * i / spikes
        pts.append((cx + rr * math.cos(a), cy + rr * math.sin(a)))
    return pts
