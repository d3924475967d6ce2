"""Rendering frames and episodes: optional (``pip install .[render]``: Pillow, imageio) and never
imported by headless runs; nothing else in the simulator imports this package.

    from sim_server.render import render_episode
    render_episode(scenario, team, "left", seed=3, decisions=["ai", "human"], out="ep.gif")
"""

from sim_server.render.frames import Frame, draw_frame, record, render_episode

__all__ = ["Frame", "draw_frame", "record", "render_episode"]
