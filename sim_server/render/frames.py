"""Draw a replay frame: the map (`scene.py`: the cars, every driver's perception regions and
detections and misses, who drives, the trail, markers at decision points, switches and the
collision), a zoomed inset around the team car, and the side panel with a legend
(`panel.py`). Writes episodes as GIF, MP4 or PNG."""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path as FilePath

try:
    from PIL import Image, ImageDraw
except ImportError as exc:  # pragma: no cover - exercised only without the extra
    raise ImportError("rendering needs the 'render' extra: pip install '.[render]'") from exc

import numpy as np

from sim_server.episodes import Episode, Scenario
from sim_server.render import marks
from sim_server.render.marks import View
from sim_server.render.panel import draw_panel, panel_width
from sim_server.render.replay import Frame, events_of, frame_of, record
from sim_server.render.scene import draw_scene
from sim_server.render.sight import sights
from sim_server.teams import Team

__all__ = ["Frame", "draw_frame", "frame_array", "record", "render_episode", "write_images"]


def draw_frame(
    scenario: Scenario,
    team: Team,
    ep: Episode,
    frame: Frame,
    size: int = 800,
    history: Sequence[Frame] = (),
    legend: bool = True,
    inset: bool = True,
) -> Image.Image:
    """One frame as an image: a ``size`` px square map and, with ``legend``, the side panel
    (``size + panel_width(size)`` wide). ``history`` (the frames before this one) gives the
    trail and the markers of past β points and switches. A frame without detections (built
    by hand) is given the episode's current ones when it is of the episode's current step.
    With ``inset``, a corner of the map shows the team car's surroundings zoomed."""
    if frame.sights is None and frame.step == ep.step_count:
        frame = Frame(*_pose_fields(frame), sights(ep), frame.chosen, frame.outcome)
    past = [f for f in history if f.step < frame.step]
    events = events_of([*past, frame])
    img = Image.new("RGB", (size + (panel_width(size) if legend else 0), size), marks.GROUND)
    d = ImageDraw.Draw(img, "RGBA")
    scene = (scenario, team, ep, frame, past, events, size)
    draw_scene(d, View(scenario, size), *scene, tags=True)
    if inset:
        _paste_inset(img, scene)
    if legend:
        title = f"{team.name} · {ep.task} · seed {ep.seed}"
        now = [e for e in events if e.step == frame.step]
        draw_panel(img, d, size, team, frame, now, title, ep.params.dt)
    return img


#: The inset's side as a fraction of the map, and the metres it shows.
INSET_FRACTION, INSET_SPAN = 0.36, 24.0


def _paste_inset(img: Image.Image, scene: tuple) -> None:
    """The team car's surroundings (``INSET_SPAN`` m) zoomed into the map's lower left corner."""
    scenario, frame, size = scene[0], scene[3], scene[-1]
    side = round(size * INSET_FRACTION)
    x, y, _ = frame.poses[0]
    view = View.around(x, y, INSET_SPAN, side)
    part = Image.new("RGB", (side, side), marks.GROUND)
    d = ImageDraw.Draw(part, "RGBA")
    draw_scene(d, view, *scene, tags=False)
    zoom = view.k / View(scenario, size).k
    d.rectangle((0, 0, side - 1, side - 1), outline=marks.TEXT, width=marks.scale(size, 2))
    m = marks.scale(size, 8)
    img.paste(part, (m, size - side - m))
    # Above the inset, on a box of its own: inside, a car in its corner would be hidden.
    label, font = f"zoom x{zoom:.1f}", marks.font(size, 15)
    d = ImageDraw.Draw(img)
    pad = marks.scale(size, 3)
    left, top, right, bottom = d.textbbox((0, 0), label, font=font)
    lx, ly = m, size - side - m - (bottom - top) - 2 * pad
    d.rectangle((lx, ly, lx + right - left + 2 * pad, size - side - m), fill=marks.PANEL)
    d.text((lx + pad - left, ly + pad - top), label, fill=marks.TEXT, font=font)


def frame_array(
    ep: Episode,
    team: Team | None = None,
    cues: Sequence[str] = (),
    size: int = 800,
    legend: bool = True,
) -> np.ndarray:
    """The episode's current state as an HxWx3 uint8 array (e.g. a Gymnasium ``rgb_array``):
    every driver's detections at this step, who drives, the ``cues`` given."""
    team = team or ep.team
    img = draw_frame(ep.scenario, team, ep, frame_of(ep, tuple(cues)), size, legend=legend)
    return np.asarray(img, dtype=np.uint8)


def _pose_fields(f: Frame) -> tuple:
    return (f.step, f.driver, f.poses, f.active, f.cues)


def write_images(images: Sequence[Image.Image], out: FilePath, fps: int) -> None:
    """Write ``images`` as a GIF or MP4 (every image) or a PNG (the only image), through a
    temporary file in the same folder, so a failure leaves nothing half-written."""
    tmp = out.with_name(f".{out.name}.part{out.suffix}")
    try:
        if out.suffix == ".png":
            images[-1].save(tmp, format="PNG")
        elif out.suffix == ".gif":
            images[0].save(
                tmp,
                format="GIF",
                save_all=True,
                append_images=list(images[1:]),
                duration=int(1000 / fps),
                loop=0,
            )
        else:
            import imageio.v2 as imageio

            with imageio.get_writer(
                tmp, format="FFMPEG", fps=fps, codec="libx264", macro_block_size=16
            ) as w:
                for im in images:
                    w.append_data(np.asarray(im))
        os.replace(tmp, out)
    finally:
        tmp.unlink(missing_ok=True)


def render_episode(
    scenario: Scenario,
    team: Team,
    task: str,
    seed: int,
    decisions: Sequence[str],
    out: str | FilePath,
    fps: int = 10,
    size: int = 800,
    **episode_kw,
) -> int:
    """Replay the episode and write it to ``out`` (.gif, .mp4, or .png: the last frame);
    returns the number of frames drawn."""
    ep, frames = record(scenario, team, task, seed, decisions, **episode_kw)
    out = FilePath(out)
    chosen = frames[-1:] if out.suffix == ".png" else frames
    images = [draw_frame(scenario, team, ep, f, size, frames) for f in chosen]
    write_images(images, out, fps)
    return len(images)
