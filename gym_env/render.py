"""Gymnasium rendering of the in-process env, drawn with the simulator's renderer.

``rgb_array``: the current world as an HxWx3 uint8 array (what ``RecordVideo`` records, one
frame per decision). ``human``: a pygame window (the ``window`` extra) that shows every
simulator step as it is simulated, at the simulator's own rate, so a person watches the
episode in real time (frames are drawn and shown at once, never stored: a long stretch
without a decision would otherwise hold hundreds of images). Nothing here is imported unless a render mode is asked for: Pillow
and pygame stay optional, and headless training never loads them.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Sequence
from typing import Any, Final

import numpy as np
from gymnasium.error import DependencyNotInstalled

from sim_server.parameters import DrivingParams

#: Render modes of the in-process env; the remote env has none (no world state on its side).
RENDER_MODES: Final = ("rgb_array", "human")
#: Frames per second of the human window: one simulator step each, so playback is real time.
RENDER_FPS: Final = round(1.0 / DrivingParams().dt)
#: Side of a frame's map, pixels (the renderer may add a legend beside it).
FRAME_SIZE: Final = 600


class RenderUnavailable(RuntimeError):
    """A render mode cannot work here (no display for ``human``)."""


def has_display(environ: dict[str, str] | None = None) -> bool:
    """Whether SDL can open a window: a chosen video driver (``SDL_VIDEODRIVER``, e.g. ``dummy``
    for an off-screen one) or an X11/Wayland display. Checked before pygame starts, because
    pygame without one fails late and obscurely."""
    env = os.environ if environ is None else environ
    return any(env.get(k) for k in ("SDL_VIDEODRIVER", "DISPLAY", "WAYLAND_DISPLAY")) or (
        sys.platform in ("win32", "darwin")
    )


def check_render_mode(mode: str | None) -> None:
    """Raise at construction what would otherwise fail at the first frame: an unknown mode,
    ``human`` without a display or without pygame, any mode without Pillow."""
    if mode is None:
        return
    if mode not in RENDER_MODES:
        raise ValueError(f"render_mode must be None or one of {list(RENDER_MODES)}, got {mode!r}")
    try:
        import sim_server.render.frames  # noqa: F401  (Pillow)
    except ImportError as exc:
        raise DependencyNotInstalled(f"render_mode={mode!r}: {exc}") from None
    if mode == "human":
        if not has_display():
            raise RenderUnavailable(
                "render_mode='human' needs a display: none here (DISPLAY and "
                "SDL_VIDEODRIVER unset); use render_mode='rgb_array' (e.g. with RecordVideo)"
            )
        try:
            import pygame  # noqa: F401
        except ImportError:
            raise DependencyNotInstalled(
                "render_mode='human' needs pygame: pip install '.[window]'"
            ) from None


def even(image: np.ndarray) -> np.ndarray:
    """Pad an odd height or width by one edge row or column: video encoders (H.264 in
    yuv420p, what ``RecordVideo`` writes) need even sizes."""
    h, w = image.shape[:2]
    if h % 2 == 0 and w % 2 == 0:
        return image
    return np.pad(image, ((0, h % 2), (0, w % 2), (0, 0)), mode="edge")


def frame_array(team: Any, ep: Any, cues: Sequence[str], size: int = FRAME_SIZE) -> np.ndarray:
    """``ep``'s current state drawn by the simulator's renderer
    (``sim_server.render.frame_array``), HxWx3 uint8 with even sides."""
    from sim_server.render import frame_array as draw

    return even(np.ascontiguousarray(draw(ep, team, tuple(cues), size)[..., :3]))


class Window:
    """A pygame window that shows frames (opened at the first frame, so an env that is never
    stepped opens none)."""

    def __init__(self, title: str) -> None:
        self.title = title
        self._screen: Any = None
        self._clock: Any = None

    def show(self, frames: Sequence[np.ndarray], fps: float = RENDER_FPS) -> None:
        """Blit each frame and wait for its turn (``fps`` a second); window events are
        pumped so the window stays responsive (closing it only hides it until the next
        frame)."""
        import pygame

        for frame in frames:
            if self._screen is None:
                pygame.display.init()
                pygame.display.set_caption(self.title)
                self._screen = pygame.display.set_mode((frame.shape[1], frame.shape[0]))
                self._clock = pygame.time.Clock()
            for event in pygame.event.get():
                if event.type == pygame.QUIT:
                    self.close()
                    return
            surface = pygame.surfarray.make_surface(np.transpose(frame, (1, 0, 2)))
            self._screen.blit(surface, (0, 0))
            pygame.display.flip()
            self._clock.tick(fps)

    @property
    def is_open(self) -> bool:
        return self._screen is not None

    def close(self) -> None:
        """Close the window (idempotent)."""
        if self._screen is not None:
            import pygame

            pygame.display.quit()
            self._screen = None
