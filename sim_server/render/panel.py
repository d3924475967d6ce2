"""The side panel of a replay frame: the step, who drives, the cues and the event of this step,
each driver's context and what it detects and misses now, and a legend of every mark, each
drawn by the same primitive as on the map."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from PIL import Image, ImageDraw

from sim_server.render import marks
from sim_server.render.marks import Color
from sim_server.render.replay import Event, Frame
from sim_server.render.sight import FAR, REASON_TEXT, Sight
from sim_server.teams import Team


def panel_width(size: int) -> int:
    """The panel's width for a map of ``size`` px; a multiple of 16 (what video codecs want)."""
    return 16 * max(1, round(marks.scale(size, 400) / 16))


def describe_context(ctx: object) -> str:
    """A driver's perception context in a few words, with its severity."""
    kind = getattr(ctx, "kind", "?")
    if kind == "none":
        return "error-free"
    if kind == "night":
        return (
            f"night: headlights {ctx.headlight_range:.0f} m ±{ctx.headlight_half_angle_deg:.0f}°,"  # type: ignore[attr-defined]
            f" else {ctx.y_tau:.0%} at {ctx.x_tau:.0f} m"  # type: ignore[attr-defined]
        )
    if kind == "fog":
        return f"fog: {ctx.y_tau:.0%} detection at {ctx.x_tau:.0f} m"  # type: ignore[attr-defined]
    if kind == "distracted":
        if ctx.full:  # type: ignore[attr-defined]
            return "distracted: sees nothing"
        return f"distracted: {len(ctx.masks)} masked sector(s)"  # type: ignore[attr-defined]
    if kind == "color_blind":
        return f"colour-blind: sees its colour {1 - ctx.p0:.0%}"  # type: ignore[attr-defined]
    return kind


def sight_lines(row: Sequence[Sight | None]) -> list[tuple[str, bool]]:
    """A driver's verdicts on the background cars (numbered from 1) as a few lines, each with
    whether it is secondary (cars out of reach): seen, missed with the reason, beyond range."""
    seen = [str(c) for c, s in enumerate(row, 1) if s is not None and s.detected]
    missed = [
        f"{c} ({s.why})"
        for c, s in enumerate(row, 1)
        if s is not None and not s.detected and s.why != FAR
    ]
    far = [str(c) for c, s in enumerate(row, 1) if s is not None and s.why == FAR]
    lines = [("seen: car " + ", ".join(seen) if seen else "seen: none", False)]
    lines.append(("MISSED: car " + ", ".join(missed) if missed else "missed: none", False))
    if far:
        lines.append(("beyond the sensing radius: car " + ", ".join(far), True))
    return lines


def event_text(ev: Event) -> str:
    if ev.kind == "collision":
        return "COLLISION"
    if ev.kind == "switch":
        return f"SWITCH {ev.before} -> {ev.driver}"
    return f"decision point (beta = 1): manager chose {ev.driver}"


@dataclass
class _Pen:
    """Writes lines of text down the panel."""

    d: ImageDraw.ImageDraw
    x: float
    y: float
    size: int

    def line(self, text: str, fill: Color = marks.TEXT, n: float = 17, dx: float = 0) -> None:
        f = marks.font(self.size, n)
        self.d.text((self.x + dx, self.y), text, fill=fill, font=f)
        self.y += f.size * 1.3

    def gap(self, n: float = 8) -> None:
        self.y += marks.scale(self.size, n)


def draw_panel(
    img: Image.Image,
    d: ImageDraw.ImageDraw,
    size: int,
    team: Team,
    frame: Frame,
    now: Sequence[Event],
    title: str,
    dt: float,
) -> None:
    """The panel right of the map (x from ``size``), for ``frame``; ``now`` are the events of
    this step."""
    w = panel_width(size)
    d.rectangle((size, 0, size + w, size), fill=marks.PANEL)
    pen = _Pen(d, size + marks.scale(size, 14), marks.scale(size, 10), size)
    pen.line(title, marks.DIM, 16)
    pen.line(f"step {frame.step}   t = {frame.step * dt:.1f} s", n=20)
    idx = team.index(frame.acting) if frame.acting is not None else None
    driving = "driving: " + (frame.acting or "-")
    if frame.driver is not None and frame.acting != frame.driver:
        driving += f" (from now; was {frame.driver})"
    pen.line(driving, marks.driver_color(idx) if idx is not None else marks.TEXT, 20)
    pen.line("cues: " + (", ".join(frame.cues) or "none"), n=17)
    if frame.outcome:
        pen.line(
            f"outcome: {frame.outcome}",
            marks.COLLISION if frame.outcome != "goal" else marks.TEXT,
            20,
        )
    for ev in now:
        color = marks.COLLISION if ev.kind == "collision" else marks.POINT_MARK
        if ev.kind == "switch":
            color = marks.driver_color(team.index(ev.driver or ""))
        pen.line(event_text(ev), color, 19)
    pen.gap(10)
    for i, driver in enumerate(team.drivers):
        color = marks.driver_color(i)
        head = driver.name + ("  (driving)" if i == idx else "")
        pen.line(head, color, 18)
        pen.line(describe_context(driver.context), marks.DIM, 15, dx=marks.scale(size, 12))
        row = frame.sights[i] if frame.sights is not None else ()
        for text, secondary in sight_lines(row) if row else ():
            pen.line(text, marks.DIM if secondary else color, 16, dx=marks.scale(size, 12))
        pen.gap(4)
    legend = legend_image(team, size)
    y = max(pen.y + marks.scale(size, 6), size - legend.height - marks.scale(size, 8))
    img.paste(legend, (size, round(y)))


_LEGENDS: dict[tuple, Image.Image] = {}


def legend_image(team: Team, size: int) -> Image.Image:
    """The legend for this team's drivers at this size, drawn once (text is the slow part
    of a frame) and pasted into every frame."""
    key = (size, tuple((dr.name, getattr(dr.context, "blind_color", None)) for dr in team.drivers))
    if key not in _LEGENDS:
        if len(_LEGENDS) >= 16:
            _LEGENDS.clear()
        img = Image.new("RGB", (panel_width(size), size), marks.PANEL)
        pen = _Pen(ImageDraw.Draw(img, "RGBA"), marks.scale(size, 14), 0, size)
        draw_legend(pen.d, pen, team)
        _LEGENDS[key] = img.crop((0, 0, img.width, min(size, round(pen.y) + 2)))
    return _LEGENDS[key]


def draw_legend(d: ImageDraw.ImageDraw, pen: _Pen, team: Team) -> None:
    """Every mark of the map with a sample of it, drawn by the map's own primitives."""
    size = pen.size
    # The samples' unit, unrounded: rounded to whole pixels (1 at a 600 px map) it drew them
    # a third too large for the text rows they sit in, overlapping each other and the text.
    u = size / marks.BASE

    x = pen.x + marks.scale(size, 14)
    ring = marks.driver_color(0)
    pen.line("legend", marks.TEXT, 17)

    def entry(text: str, draw) -> None:
        cy = pen.y + marks.scale(size, 8)
        draw(x, cy)
        pen.line(text, marks.TEXT, 15, dx=marks.scale(size, 32))

    def car_sample(style: str):
        def draw(cx: float, cy: float) -> None:
            box = [
                (cx - 9 * u, cy - 4 * u),
                (cx + 9 * u, cy - 4 * u),
                (cx + 9 * u, cy + 4 * u),
                (cx - 9 * u, cy + 4 * u),
            ]
            d.polygon(box, fill=(200, 30, 30))
            grown = [
                (px + (3 * u if px > cx else -3 * u), py + (3 * u if py > cy else -3 * u))
                for px, py in box
            ]
            marks.outline(d, grown, ring, style, max(2, marks.scale(size, 2)))

        return draw

    entry("ring in a driver's colour: detected", car_sample("solid"))
    entry("dashed ring: missed (reason beside the car)", car_sample("dashed"))
    entry("dotted ring: " + REASON_TEXT["colour"], car_sample("dotted"))
    entry(
        "thick outline: the team car, who drives",
        lambda cx, cy: d.polygon(
            [
                (cx - 9 * u, cy - 4 * u),
                (cx + 9 * u, cy - 4 * u),
                (cx + 9 * u, cy + 4 * u),
                (cx - 9 * u, cy + 4 * u),
            ],
            fill=(30, 90, 200),
            outline=ring,
            width=max(2, marks.scale(size, 3)),
        ),
    )
    entry(
        "decision point (beta = 1): manager asked",
        lambda cx, cy: d.polygon(marks.diamond(cx, cy, 6 * u), fill=marks.POINT_MARK),
    )
    entry(
        "switch of driver (new driver's colour)",
        lambda cx, cy: d.polygon(marks.triangle(cx, cy, 8 * u), fill=ring, outline=(0, 0, 0)),
    )
    entry(
        "collision",
        lambda cx, cy: d.polygon(
            marks.star(cx, cy, 9 * u), fill=marks.COLLISION, outline=(255, 230, 0)
        ),
    )
    entry(
        "trail: the team car's path, by driver",
        lambda cx, cy: d.line(
            [(cx - 10 * u, cy), (cx + 10 * u, cy)], fill=ring, width=max(2, marks.scale(size, 3))
        ),
    )
    entry(
        "circle: sensing radius (dashed: not driving)",
        lambda cx, cy: d.arc(
            (cx - 8 * u, cy - 8 * u, cx + 8 * u, cy + 8 * u),
            0,
            360,
            fill=ring,
            width=marks.scale(size, 2),
        ),
    )
    entry(
        "dotted circle: 50 % detection (night, fog)",
        lambda cx, cy: marks.dashed(
            d, marks.circle_pts(cx, cy, 8 * u, 24), ring, marks.scale(size, 2), 2 * u, 3 * u
        ),
    )
    entry(
        "yellow cone: headlights (night)",
        lambda cx, cy: d.polygon(
            [(cx - 10 * u, cy), (cx + 10 * u, cy - 7 * u), (cx + 10 * u, cy + 7 * u)],
            fill=(*marks.HEADLIGHT, 110),
            outline=ring,
        ),
    )
    entry(
        "dark sector: masked (distracted)",
        lambda cx, cy: d.polygon(
            [(cx - 10 * u, cy), (cx + 10 * u, cy - 7 * u), (cx + 10 * u, cy + 7 * u)],
            fill=(*marks.MASKED, 200),
            outline=ring,
        ),
    )
    blind = [getattr(dr.context, "blind_color", None) for dr in team.drivers]
    for i, c in enumerate(blind):
        if c is not None:
            entry(
                f"{team.drivers[i].name}'s blindness colour",
                lambda cx, cy, c=c: d.rectangle(
                    (cx - 8 * u, cy - 6 * u, cx + 8 * u, cy + 6 * u),
                    fill=tuple(c),
                    outline=marks.TEXT,
                ),
            )
