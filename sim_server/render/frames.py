"""Draw the intersection, the cars, their paths, the driving context of whoever drives (the
headlight cone at night, the masked sectors of a distracted driver, the sensing radius) and a
caption with the step, the driver and the cues."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path as FilePath

try:
    from PIL import Image, ImageDraw
except ImportError as exc:  # pragma: no cover - exercised only without the extra
    raise ImportError("rendering needs the 'render' extra: pip install '.[render]'") from exc

from sim_server.episodes import Episode, Scenario
from sim_server.teams import Team

ROAD = (70, 70, 76)
GROUND = (28, 40, 30)
TEXT = (240, 240, 240)


@dataclass(frozen=True)
class Frame:
    step: int
    driver: str | None
    poses: tuple[tuple[float, float, float], ...]
    active: tuple[bool, ...]
    cues: tuple[str, ...]


def record(
    scenario: Scenario, team: Team, task: str, seed: int, decisions: Sequence[str], **kw
) -> tuple[Episode, list[Frame]]:
    """Replay an episode from its seed and decisions, keeping a frame per step. A decision list
    shorter than the episode's points repeats its last entry (a solo run is one entry)."""
    frames: list[Frame] = []

    def keep(ep: Episode, cues: tuple[str, ...]) -> None:
        frames.append(
            Frame(
                ep.step_count,
                ep.controller,
                tuple(c.path.pose(c.s) for c in ep.cars),
                tuple(ep.is_active(c.id) for c in ep.cars),
                cues,
            )
        )

    ep = Episode(scenario, team, task, seed, on_step=keep, **kw)
    it = iter(decisions)
    last = decisions[-1]
    ep.run(lambda _p: next(it, last))
    return ep, frames


class _View:
    """The whole map, square, with a margin."""

    def __init__(self, scenario: Scenario, size: int) -> None:
        x_min, y_min, x_max, y_max = scenario.road_map.bounds
        margin = 6.0
        self.x0, self.y1 = x_min - margin, y_max + margin
        span = max(x_max - x_min, y_max - y_min) + 2 * margin
        self.k = size / span
        self.size = size

    def px(self, x: float, y: float) -> tuple[float, float]:
        return ((x - self.x0) * self.k, (self.y1 - y) * self.k)


def draw_frame(
    scenario: Scenario, team: Team, ep: Episode, frame: Frame, size: int = 600
) -> Image.Image:
    view = _View(scenario, size)
    img = Image.new("RGB", (size, size), GROUND)
    d = ImageDraw.Draw(img, "RGBA")
    for polygon in scenario.road_map.surface:  # every road of the map, used or not
        d.polygon([view.px(x, y) for x, y in polygon], fill=ROAD)
    for car in ep.cars[:1]:
        pts = [view.px(x, y) for x, y, _ in car.path.sample(1.0)]
        d.line(pts, fill=(90, 140, 255, 110), width=2)
    for car in ep.cars[1:]:
        pts = [view.px(x, y) for x, y, _ in car.path.sample(1.0)]
        d.line(pts, fill=(*car.color, 90), width=1)
    if frame.driver is not None:
        ctx = team.drivers[team.index(frame.driver)].context
        _draw_context(d, view, ctx, frame.poses[0])
    for car, pose, active in zip(ep.cars, frame.poses, frame.active, strict=True):
        if active:
            _draw_car(d, view, pose, car.length, car.width, car.color, outline=car.is_team)
    caption = (
        f"step {frame.step}  t={frame.step * ep.params.dt:.1f}s  driver: {frame.driver or '-'}"
    )
    if frame.cues:
        caption += "  cues: " + ",".join(frame.cues)
    d.rectangle((0, 0, size, 18), fill=(0, 0, 0, 160))
    d.text((4, 3), caption, fill=TEXT)
    return img


def _draw_car(d, view, pose, length, width, color, outline) -> None:
    x, y, h = pose
    c, s = math.cos(h), math.sin(h)
    corners = []
    for lx, ly in (
        (length / 2, width / 2),
        (length / 2, -width / 2),
        (-length / 2, -width / 2),
        (-length / 2, width / 2),
    ):
        corners.append(view.px(x + lx * c - ly * s, y + lx * s + ly * c))
    d.polygon(corners, fill=tuple(color), outline=(255, 255, 255) if outline else (0, 0, 0))


def _wedge(d, view, x, y, h, r, a0, a1, fill) -> None:
    pts = [view.px(x, y)]
    n = max(2, int(abs(a1 - a0) / 5) + 1)
    for i in range(n + 1):
        a = h + math.radians(a0 + (a1 - a0) * i / n)
        pts.append(view.px(x + r * math.cos(a), y + r * math.sin(a)))
    d.polygon(pts, fill=fill)


def _draw_context(d, view, ctx, pose) -> None:
    x, y, h = pose
    r = ctx.sensing_radius
    cx, cy = view.px(x, y)
    rp = r * view.k
    d.ellipse((cx - rp, cy - rp, cx + rp, cy + rp), outline=(255, 255, 255, 50))
    if hasattr(ctx, "headlight_range"):
        half = ctx.headlight_half_angle_deg
        _wedge(d, view, x, y, h, ctx.headlight_range, -half, half, (255, 240, 150, 70))
    for m in getattr(ctx, "masks", ()):
        r_max = min(m.r_max, r)
        _wedge(d, view, x, y, h, r_max, m.start_deg, m.end_deg, (0, 0, 0, 120))
    if getattr(ctx, "full", False):
        d.ellipse((cx - rp, cy - rp, cx + rp, cy + rp), fill=(0, 0, 0, 90))


def render_episode(
    scenario: Scenario,
    team: Team,
    task: str,
    seed: int,
    decisions: Sequence[str],
    out: str | FilePath,
    fps: int = 10,
    size: int = 600,
    **episode_kw,
) -> int:
    """Write the episode to ``out`` (.gif, .mp4 or .png for the first frame); returns frames."""
    import imageio.v2 as imageio

    ep, frames = record(scenario, team, task, seed, decisions, **episode_kw)
    images = [draw_frame(scenario, team, ep, f, size) for f in frames]
    out = FilePath(out)
    if out.suffix == ".png":
        images[-1].save(out)
    elif out.suffix == ".gif":
        images[0].save(
            out, save_all=True, append_images=images[1:], duration=int(1000 / fps), loop=0
        )
    else:
        import numpy as np

        imageio.mimwrite(out, [np.asarray(im) for im in images], fps=fps)
    return len(images)
