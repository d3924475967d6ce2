"""Rendering writes real images (Pillow/imageio are dev extras; skipped without them)."""

import pytest

PIL = pytest.importorskip("PIL")
pytest.importorskip("imageio")

from PIL import Image  # noqa: E402

from sim_server.episodes import Scenario  # noqa: E402
from sim_server.render import draw_frame, record, render_episode  # noqa: E402
from sim_server.teams import load_team  # noqa: E402


def test_frame_and_gif(tmp_path):
    sc, team = Scenario(), load_team("night1_colorblind1")
    ep, frames = record(sc, team, "left", 4, ["human"])
    assert len(frames) == ep.result().steps + 1  # one per step, the start included
    img = draw_frame(sc, team, ep, frames[len(frames) // 2], size=300)
    assert img.size == (300, 300) and len(set(img.getdata())) > 5
    out = tmp_path / "ep.gif"
    n = render_episode(sc, team, "left", 4, ["human"], out, size=200)
    assert n == len(frames)
    with Image.open(out) as gif:
        assert gif.n_frames == n


def test_headless_runs_never_import_rendering():
    import subprocess
    import sys

    code = (
        "import sys; from sim_server.episodes import Episode, Scenario; "
        "from sim_server.teams import load_team; "
        "Episode(Scenario(), load_team('night1_none'), 'left', 0).run(lambda p: 'ai'); "
        "assert 'PIL' not in sys.modules and 'sim_server.render' not in sys.modules"
    )
    subprocess.run([sys.executable, "-c", code], check=True)
