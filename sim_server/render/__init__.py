"""Rendering frames and episodes: optional (``pip install .[render]``: Pillow, imageio) and never
imported by headless runs; nothing else in the simulator imports this package.

    from sim_server.render import render_episode
    render_episode(scenario, team, "left", seed=3, decisions=["ai", "human"], out="ep.gif")

The names below are loaded on first use, so that ``sim_server.render.cli`` (the ``sim-server
render`` command) imports without Pillow and can say in one line that it is missing.
"""

from __future__ import annotations

from typing import Any

__all__ = ["Frame", "draw_frame", "frame_array", "record", "render_episode"]


def __getattr__(name: str) -> Any:
    if name in __all__:
        from sim_server.render import frames

        return getattr(frames, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
