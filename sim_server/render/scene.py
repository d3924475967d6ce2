"""The map of a replay frame, through a view (the whole map, or the zoomed inset): roads, the
paths, every driver's perception region around the team car, the trail coloured by driver,
markers at decision points, switches and the collision, the cars with every driver's ring and
tag (detected, missed and why), and the flash after a decision or a switch."""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence

from PIL import ImageDraw

from sim_server.episodes import Episode, Scenario
from sim_server.render import marks
from sim_server.render.marks import View
from sim_server.render.replay import Event, Frame, Pose
from sim_server.render.sight import Sight
from sim_server.teams import Team

#: Steps a decision point's or a switch's flash lasts around the team car.
FLASH_STEPS = 5
Box = tuple[float, float, float, float]


def draw_scene(
    d: ImageDraw.ImageDraw,
    view: View,
    scenario: Scenario,
    team: Team,
    ep: Episode,
    frame: Frame,
    past: Sequence[Frame],
    events: Sequence[Event],
    size: int,
    tags: bool,
) -> None:
    """The map through ``view``: roads, paths, the drivers' regions, the trail, the markers,
    the cars, the drivers' rings (and with ``tags`` their words) and the flash. ``size`` is
    the main map's, which sets line widths and fonts."""
    for polygon in scenario.road_map.surface:  # every road of the map, used or not
        d.polygon([view.px(x, y) for x, y in polygon], fill=marks.ROAD)
    _draw_paths(d, view, ep, size)
    ctrl = team.index(frame.acting) if frame.acting is not None else None
    order = sorted(range(len(team.drivers)), key=lambda i: i != ctrl)  # the others on top
    for i in order:
        ctx = team.drivers[i].context
        _draw_region(d, view, ctx, frame.poses[0], marks.driver_color(i), i == ctrl)
    _draw_trail(d, view, team, [*past, frame], size)
    _draw_events(d, view, team, events, frame, size)
    _draw_cars(d, view, ep, frame, ctrl, size)
    if frame.sights is not None:
        _draw_sights(d, view, ep, frame, size, tags)
    _draw_team_label(d, view, ep, frame, ctrl, size)
    _draw_flash(d, view, team, events, frame, size)


def _draw_paths(d: ImageDraw.ImageDraw, view: View, ep: Episode, size: int) -> None:
    for car in ep.cars:
        pts = [view.px(x, y) for x, y, _ in car.path.sample(1.0)]
        color = (90, 140, 255, 90) if car.is_team else (*car.color, 80)
        d.line(pts, fill=color, width=marks.scale(size, 2))


def _draw_region(
    d: ImageDraw.ImageDraw, view: View, ctx: object, pose: Pose, color: marks.Color, driving: bool
) -> None:
    """A driver's perception region around the team car; filled for the driver in control,
    outlined for the other (what a switch would give)."""
    x, y, h = pose
    cx, cy = view.px(x, y)
    w = marks.scale(view.size, 2)
    alpha = 230 if driving else 150
    r = getattr(ctx, "sensing_radius", None)
    if r is not None:
        ring = marks.circle_pts(cx, cy, r * view.k, 96)
        if driving:
            d.line([*ring, ring[0]], fill=(*color, alpha), width=w)
        else:
            marks.dashed(d, ring, (*color, alpha), w, 6 * w, 5 * w)
    tau = getattr(ctx, "tau", None)
    if tau is not None:
        r50 = tau * math.log(2) * view.k
        marks.dashed(d, marks.circle_pts(cx, cy, r50, 48), (*color, alpha), w, 1.5 * w, 2.5 * w)
    if hasattr(ctx, "headlight_range"):
        half = ctx.headlight_half_angle_deg
        cone = marks.wedge(view, x, y, h, ctx.headlight_range, -half, half)
        d.polygon(
            cone, fill=(*marks.HEADLIGHT, 80 if driving else 0), outline=(*color, alpha), width=w
        )
    for m in getattr(ctx, "masks", ()):
        r_max = min(m.r_max, r or m.r_max)
        sector = marks.wedge(view, x, y, h, r_max, m.start_deg, m.end_deg)
        d.polygon(
            sector, fill=(*marks.MASKED, 130 if driving else 40), outline=(*color, alpha), width=w
        )
    if getattr(ctx, "full", False) and r is not None:
        rp = r * view.k
        d.ellipse(
            (cx - rp, cy - rp, cx + rp, cy + rp), fill=(*marks.MASKED, 100 if driving else 30)
        )


def _draw_trail(
    d: ImageDraw.ImageDraw, view: View, team: Team, frames: Sequence[Frame], size: int
) -> None:
    """The team car's path so far, each step in the colour of the driver who drove it."""
    w = marks.scale(size, 4)
    for a, b in itertools.pairwise(frames):
        if b.driver is None:
            continue
        color = marks.driver_color(team.index(b.driver))
        d.line([view.px(*a.poses[0][:2]), view.px(*b.poses[0][:2])], fill=(*color, 220), width=w)


def _draw_cars(
    d: ImageDraw.ImageDraw, view: View, ep: Episode, frame: Frame, ctrl: int | None, size: int
) -> None:
    for car, pose, active in zip(ep.cars, frame.poses, frame.active, strict=True):
        if not active:
            continue
        corners = marks.car_corners(view, pose, car.length, car.width)
        if car.is_team:
            color = marks.driver_color(ctrl) if ctrl is not None else marks.TEXT
            d.polygon(corners, fill=tuple(car.color), outline=color, width=marks.scale(size, 4))
        else:
            d.polygon(corners, fill=tuple(car.color), outline=(0, 0, 0))
            cx, cy = view.px(*pose[:2])
            d.text(
                (cx, cy),
                str(car.id),
                fill=marks.TEXT,
                font=marks.font(size, 13),
                anchor="mm",
                stroke_width=2,
                stroke_fill=(0, 0, 0),
            )


def _draw_team_label(
    d: ImageDraw.ImageDraw, view: View, ep: Episode, frame: Frame, ctrl: int | None, size: int
) -> None:
    """Who drives, above the team car: drawn last, so no other car's ring crosses it."""
    color = marks.driver_color(ctrl) if ctrl is not None else marks.TEXT
    cx, cy = view.px(*frame.poses[0][:2])
    d.text(
        (cx, cy - marks.scale(size, 14)),
        ep.team.drivers[ctrl].name if ctrl is not None else "?",
        fill=color,
        font=marks.font(size, 16),
        anchor="md",
        stroke_width=2,
        stroke_fill=(0, 0, 0),
    )


def _car_box(view: View, pose: Sequence[float]) -> tuple[float, float, float, float]:
    """The pixels a car and its rings take, for placing tags clear of them."""
    cx, cy = view.px(pose[0], pose[1])
    r = 2.5 * view.k + 8  # half a car length and the rings
    return (cx - r, cy - r, cx + r, cy + r)


def ring_corners(
    view: View, pose: Sequence[float], length: float, width: float, driver: int, size: int
) -> list[marks.Point]:
    """Where driver ``driver``'s ring around a car runs: one ring per driver, the first
    innermost, so that every driver's verdict shows."""
    return marks.car_corners(view, pose, length, width, grow=(4 + 6 * driver) * size / marks.BASE)


def ring_style(s: Sight) -> str:
    """The outline a driver's perception of a car is drawn with."""
    if s.detected:
        return "solid"
    return "dotted" if s.colour_miss else "dashed"


def _draw_sights(
    d: ImageDraw.ImageDraw, view: View, ep: Episode, frame: Frame, size: int, tags: bool = True
) -> None:
    """Per background car, one ring per driver (inner: the first driver) and a tag saying
    what each driver makes of it; nothing for a car beyond every driver's sensing radius."""
    w = marks.scale(size, 4)
    tx, ty, _ = frame.poses[0]
    f = marks.font(size, 15)
    on_map = zip(frame.poses, frame.active, strict=True)
    cars = {i: _car_box(view, p) for i, (p, on) in enumerate(on_map) if on}
    tags_drawn: list[Box] = []
    for c, car in enumerate(ep.cars[1:]):
        row = [(i, rows[c]) for i, rows in enumerate(frame.sights or ()) if rows[c] is not None]
        seen = [(i, s) for i, s in row if s.why != "far"]
        if not frame.active[car.id] or not seen:
            continue
        pose = frame.poses[car.id]
        for i, s in seen:
            pts = ring_corners(view, pose, car.length, car.width, i, size)
            marks.outline(d, pts, marks.driver_color(i), ring_style(s), w)
        if not tags:
            continue
        lines = [
            (
                ep.team.drivers[i].name + ": " + ("seen" if s.detected else "MISSED " + s.why),
                marks.driver_color(i),
            )
            for i, s in row
        ]
        wmax = max(d.textlength(t, font=f) for t, _ in lines)
        avoid = [b for i, b in cars.items() if i != car.id] + tags_drawn
        box = _tag_box(view, pose, (tx, ty), wmax, len(lines) * f.size * 1.25, avoid, size)
        tags_drawn.append(box)
        d.rectangle((box[0] - 3, box[1] - 2, box[2] + 3, box[3] + 2), fill=(0, 0, 0, 170))
        for k, (t, color) in enumerate(lines):
            d.text((box[0], box[1] + k * f.size * 1.25), t, fill=color, font=f)


def _tag_box(
    view: View,
    pose: Sequence[float],
    team_xy: tuple[float, float],
    w: float,
    h: float,
    avoid: Sequence[Box],
    size: int,
) -> Box:
    """Where a car's tag goes: away from the team car, else right, left, below or above,
    whichever overlaps fewest of ``avoid`` (the other cars, earlier tags); inside the map."""
    cx, cy = view.px(pose[0], pose[1])
    dx, dy = pose[0] - team_xy[0], pose[1] - team_xy[1]
    norm = math.hypot(dx, dy) or 1.0
    off = marks.scale(size, 30)
    away = (cx + dx / norm * (off + w / 2), cy - dy / norm * (off + h / 2))
    sides = [
        away,
        (cx + off + w / 2, cy),
        (cx - off - w / 2, cy),
        (cx, cy + off + h / 2),
        (cx, cy - off - h / 2),
    ]
    boxes = []
    for mx, my in sides:
        x0 = min(max(mx - w / 2, 0), size - w)
        y0 = min(max(my - h / 2, 0), size - h)
        boxes.append((x0, y0, x0 + w, y0 + h))
    return min(boxes, key=lambda box: sum(_overlap(box, other) for other in avoid))


def _overlap(a: Box, b: Box) -> bool:
    return a[0] < b[2] and b[0] < a[2] and a[1] < b[3] and b[1] < a[3]


def _draw_events(
    d: ImageDraw.ImageDraw, view: View, team: Team, events: Sequence[Event], frame: Frame, size: int
) -> None:
    """Markers where past decision points (β = 1), switches and the collision happened, under
    the cars."""
    r = marks.scale(size, 6)
    for ev in events:
        cx, cy = view.px(ev.x, ev.y)
        if ev.kind == "point":
            d.polygon(marks.diamond(cx, cy, r), fill=(*marks.POINT_MARK, 200))
        elif ev.kind == "switch":
            color = marks.driver_color(team.index(ev.driver or ""))
            d.polygon(marks.triangle(cx, cy, r * 1.6), fill=color, outline=(0, 0, 0))
        else:
            big = r * (4 if ev.step == frame.step else 2.5)
            d.polygon(
                marks.star(cx, cy, big),
                fill=marks.COLLISION,
                outline=(255, 230, 0),
                width=marks.scale(size, 2),
            )


def _draw_flash(
    d: ImageDraw.ImageDraw, view: View, team: Team, events: Sequence[Event], frame: Frame, size: int
) -> None:
    """A ring around the team car for a few steps after the latest decision point (white) or
    switch (the new driver's colour); the collision's burst outlined over the cars."""
    for ev in events:
        if ev.kind == "collision":
            cx, cy = view.px(ev.x, ev.y)
            burst = marks.star(cx, cy, marks.scale(size, 24))
            d.line([*burst, burst[0]], fill=marks.COLLISION, width=marks.scale(size, 3))
    recent = [e for e in events if e.kind != "collision" and 0 <= frame.step - e.step < FLASH_STEPS]
    if not recent:
        return
    ev = recent[-1]  # a switch comes after its point: the switch's colour wins
    age = frame.step - ev.step
    tx, ty = view.px(*frame.poses[0][:2])
    if ev.kind == "point":
        color = marks.POINT_MARK
    else:
        color = marks.driver_color(team.index(ev.driver or ""))
    rr = marks.scale(size, 18 + 5 * age + (8 if ev.kind == "switch" else 0))
    alpha = int(255 * (1 - age / FLASH_STEPS))
    d.ellipse(
        (tx - rr, ty - rr, tx + rr, ty + rr), outline=(*color, alpha), width=marks.scale(size, 3)
    )
