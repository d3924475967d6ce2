"""Replays: real images of real episodes (Pillow/imageio are the render extra; skipped without
them), checked by their pixels, and every bad input of ``sim-server render`` as one line and
exit code 2 with nothing written."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import pytest

pytest.importorskip("PIL")
pytest.importorskip("imageio")

import numpy as np
from PIL import Image

from sim_server.episodes import Episode, Scenario
from sim_server.perception import CarView, make_context
from sim_server.render import (
    Frame,
    draw_frame,
    marks,
    record,
    render_episode,
)
from sim_server.render.cli import main
from sim_server.render.frames import frame_array
from sim_server.render.panel import panel_width
from sim_server.render.replay import events_of, frame_of
from sim_server.render.scene import ring_corners
from sim_server.render.sight import Sight, miss_reason
from sim_server.teams import load_team

BIN = Path(sys.executable).parent
PAPER = "night_colorblind_paper"  # night human, colour-blind AI, both cars in its blindness colour


@pytest.fixture(scope="module")
def solo_results(tmp_path_factory) -> Path:
    """A real results file: the colour-blind AI alone, seeds 4 (a collision) and 5 (the goal)."""
    path = tmp_path_factory.mktemp("solo") / "solo.jsonl"
    cmd = [str(BIN / "sim-server"), "--team", PAPER, "--solo", "ai", "--seeds", "4:6"]
    cmd += ["--tasks", "left", "--results", str(path)]
    subprocess.run(cmd, check=True, capture_output=True, timeout=120)
    return path


@pytest.fixture(scope="module")
def managed_results(tmp_path_factory) -> Path:
    """A real managed run: simulator and random manager as processes over Zenoh on loopback."""
    path = tmp_path_factory.mktemp("managed") / "managed.jsonl"
    cmd = [str(BIN / "hybrid-run"), "--team", PAPER, "--manager", "random", "--seeds", "2:3"]
    cmd += ["--tasks", "left", "--seed", "0", "--results", str(path)]
    subprocess.run(cmd, check=True, capture_output=True, timeout=180)
    return path


def episodes_of(path: Path) -> list[dict]:
    return [r for r in map(json.loads, path.read_text().splitlines()) if r["type"] == "episode"]


def ring_fraction(img: Image.Image, ep: Episode, frame: Frame, car: int, driver: int, size: int):
    """The fraction of the points along driver ``driver``'s ring around ``car`` that have
    that driver's colour."""
    view = marks.View(ep.scenario, size)
    c = ep.cars[car]
    pts = ring_corners(view, frame.poses[car], c.length, c.width, driver, size)
    want = np.array(marks.driver_color(driver))
    pix = np.asarray(img).astype(int)
    hits = total = 0
    for (x0, y0), (x1, y1) in zip(pts, [*pts[1:], pts[0]], strict=True):
        n = max(1, int(math.hypot(x1 - x0, y1 - y0)))
        for k in range(n):
            x, y = x0 + (x1 - x0) * k / n, y0 + (y1 - y0) * k / n
            total += 1
            hits += bool(np.all(np.abs(pix[round(y), round(x)] - want) < 40))
    return hits / total


# ------------------------------------------------------------------ the frames
def test_a_replay_reproduces_the_episode_and_reading_detections_changes_nothing():
    sc, team = Scenario(), load_team(PAPER)
    ep, frames = record(sc, team, "left", 4, ["ai"])
    plain = Episode(sc, team, "left", 4).run(lambda _p: "ai")
    assert ep.result() == plain
    assert len(frames) == plain.steps + 1 and [f.step for f in frames] == list(range(len(frames)))
    assert frames[-1].outcome == plain.outcome == "collision"
    points = [f for f in frames if f.chosen is not None]
    assert len(points) == plain.points - 1  # every point but the terminal one got a decision
    # every driver's verdict on every car, at every step; the AI misses the red cars by colour
    assert all(len(f.sights) == len(team.drivers) for f in frames)
    ai = team.index("ai")
    assert any(s is not None and s.colour_miss for f in frames for s in f.sights[ai])


def test_miss_reasons_name_the_context():
    me = CarView(0.0, 0.0, 0.0, id=0)
    ahead, side = CarView(20.0, 0.0, 0.0, id=1), CarView(0.0, 20.0, 0.0, id=2)
    far = CarView(80.0, 0.0, 0.0, id=3)
    night = make_context({"kind": "night"})
    assert miss_reason(night, me, side, night.detection_probability(me, side)) == "dark"
    assert miss_reason(night, me, far, 0.0) == "far"
    assert miss_reason(night, me, ahead, 1.0) == "chance"
    blind = make_context({"kind": "color_blind"})
    red = CarView(20.0, 0.0, 0.0, color=(200, 30, 30), id=1)
    assert miss_reason(blind, me, red, blind.detection_probability(me, red)) == "colour"
    full = make_context({"kind": "distracted", "full": True})
    assert miss_reason(full, me, ahead, 0.0) == "masked"
    assert miss_reason(make_context({"kind": "fog"}), me, ahead, 0.5) == "fog"


def test_detected_solid_missed_dashed_colour_dotted_in_the_drivers_colour():
    sc, team = Scenario(), load_team(PAPER)
    ep, frames = record(sc, team, "left", 4, ["ai"])
    frame = frames[20]
    assert all(frame.active)
    far = Sight(False, 0.0, "far")  # not drawn: the other driver's ring stays out of the way
    size = 800

    def fraction(sight: Sight, car: int = 1, driver: int = 1) -> float:
        rows = [[far, far], [far, far]]
        rows[driver][car - 1] = sight
        f = replace(frame, sights=tuple(map(tuple, rows)))
        img = draw_frame(sc, team, ep, f, size, frames[:20], legend=False, inset=False)
        return ring_fraction(img, ep, f, car, driver, size)

    solid = fraction(Sight(True, 1.0))
    dashed = fraction(Sight(False, 0.3, "dark"))
    dotted = fraction(Sight(False, 0.0, "colour"))
    absent = fraction(far)
    assert solid > 0.85, solid
    assert 0.35 < dashed < 0.75, dashed
    assert 0.15 < dotted < dashed, dotted
    assert absent < 0.1, absent
    assert fraction(Sight(True, 1.0), driver=0) > 0.85  # the other driver, in its own colour


def test_the_frame_has_a_legend_panel_and_readable_text():
    sc, team = Scenario(), load_team(PAPER)
    ep, frames = record(sc, team, "left", 4, ["ai"])
    img = draw_frame(sc, team, ep, frames[-1], 800, frames)
    assert img.size == (800 + panel_width(800), 800)
    panel = np.asarray(img)[:, 800:]
    assert np.mean(np.all(panel == marks.PANEL, axis=2)) > 0.5  # the panel's background
    text = np.all(panel == marks.TEXT, axis=2) | np.all(panel > 200, axis=2)
    assert text[400:].sum() > 2000  # the legend's lines in its lower half
    # the legend's samples: each ring style in the first driver's colour, the collision red
    assert np.any(np.all(panel == marks.driver_color(0), axis=2))
    assert np.any(np.all(panel == marks.COLLISION, axis=2))
    plain = draw_frame(sc, team, ep, frames[-1], 300, frames, legend=False)
    assert plain.size == (300, 300)


def test_the_collision_is_marked_where_it_happened():
    sc, team = Scenario(), load_team(PAPER)
    ep, frames = record(sc, team, "left", 4, ["ai"])
    (hit,) = [e for e in events_of(frames) if e.kind == "collision"]
    assert hit.step == frames[-1].step
    view = marks.View(sc, 800)
    cx, cy = view.px(hit.x, hit.y)
    img = np.asarray(draw_frame(sc, team, ep, frames[-1], 800, frames, legend=False, inset=False))
    r = marks.scale(800, 30)
    near = img[int(cy - r) : int(cy + r), int(cx - r) : int(cx + r)]
    assert np.all(near == marks.COLLISION, axis=2).sum() > 30
    before = np.asarray(draw_frame(sc, team, ep, frames[-10], 800, frames, legend=False))
    far = before[int(cy - r) : int(cy + r), int(cx - r) : int(cx + r)]
    assert np.all(far == marks.COLLISION, axis=2).sum() == 0  # not before it happens


def test_frame_array_of_a_live_episode_and_a_hand_built_frame():
    sc, team = Scenario(), load_team("night1_colorblind1")
    ep = Episode(sc, team, "left", 7)
    point = ep.next_point()
    ep.delegate("human")
    point = ep.next_point()
    arr = frame_array(ep, cues=point.cues, size=400)
    assert arr.dtype == np.uint8 and arr.shape == (400, 400 + panel_width(400), 3)
    assert np.array_equal(arr, np.asarray(draw_frame(sc, team, ep, frame_of(ep, point.cues), 400)))
    # the five-field frame older callers build gets the episode's current detections
    bare = Frame(ep.step_count, ep.controller, frame_of(ep).poses, frame_of(ep).active, ())
    assert np.array_equal(
        np.asarray(draw_frame(sc, team, ep, bare, 400)), frame_array(ep, size=400)
    )


def test_render_episode_keeps_its_signature(tmp_path):
    sc, team = Scenario(), load_team("night1_colorblind1")
    out = tmp_path / "ep.gif"
    n = render_episode(sc, team, "left", 4, ["human"], out, size=200)
    with Image.open(out) as gif:
        assert gif.n_frames == n == record(sc, team, "left", 4, ["human"])[0].result().steps + 1


# ------------------------------------------------------------------ the command
def test_gif_mp4_and_png_from_a_results_file(solo_results, tmp_path, capsys):
    steps = episodes_of(solo_results)[0]["steps"]
    mp4 = tmp_path / "ep.mp4"
    assert main([str(solo_results), "--index", "0", "--out", str(mp4), "--size", "320"]) == 0
    said = capsys.readouterr().err
    assert f"wrote {steps + 1} frames (steps 0..{steps}" in said and "collision" in said
    import imageio.v3 as iio

    video = iio.imread(mp4)
    assert video.shape[0] == steps + 1 and video.shape[1:] == (320, 320 + panel_width(320), 3)
    gif = tmp_path / "ep.gif"
    assert main([str(solo_results), "--index", "1", "--out", str(gif), "--size", "200"]) == 0
    with Image.open(gif) as g:
        assert g.n_frames == episodes_of(solo_results)[1]["steps"] + 1
    png = tmp_path / "last.png"
    assert main([str(solo_results), "--out", str(png), "--size", "400"]) == 0
    assert f"wrote frame {steps} of 0..{steps} (the collision" in capsys.readouterr().err
    assert Image.open(png).size == (400 + panel_width(400), 400)
    one = tmp_path / "s10.png"
    assert main([str(solo_results), "--frame", "10", "--out", str(one), "--size", "400"]) == 0
    assert f"wrote frame 10 of 0..{steps} (step 10" in capsys.readouterr().err
    assert Image.open(one).tobytes() != Image.open(png).tobytes()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ep.gif", "ep.mp4", "last.png", "s10.png"]


def test_outcome_picks_the_first_episode_that_ended_so(solo_results, tmp_path, capsys):
    """Seed 4 collides (episode 0), seed 5 reaches the goal (episode 1)."""
    png = tmp_path / "goal.png"
    assert main([str(solo_results), "--outcome", "goal", "--out", str(png), "--size", "200"]) == 0
    assert "episode 1: goal" in capsys.readouterr().err
    args = [str(solo_results), "--outcome", "collision", "--index", "1", "--out", str(png)]
    assert main(args) == 2
    said = capsys.readouterr().err.strip().splitlines()
    assert said == [
        f"sim-server render: {solo_results}: no episode from index 1 on ended in collision"
    ]


def test_a_managed_episode_shows_its_decisions_and_switches(managed_results, tmp_path, capsys):
    (rec,) = episodes_of(managed_results)
    sc, team = Scenario(), load_team(PAPER)
    _, frames = record(sc, team, "left", rec["seed"], rec["decisions"])
    events = events_of(frames)
    assert rec["switches"] > 0
    assert sum(e.kind == "switch" for e in events) == rec["switches"]
    assert sum(e.kind == "point" for e in events) == len(rec["decisions"])
    png = tmp_path / "m.png"
    assert main([str(managed_results), "--out", str(png), "--size", "400"]) == 0
    assert f"{rec['outcome']} at step {rec['steps']}, as recorded" in capsys.readouterr().err


def _bad_files(tmp_path: Path, solo: Path) -> dict[str, Path]:
    lines = solo.read_text().splitlines()
    header, first = lines[0], json.loads(lines[1])
    files = {}
    files["headerless"] = tmp_path / "headerless.jsonl"
    files["headerless"].write_text(lines[1] + "\n")
    files["aborted"] = tmp_path / "aborted.jsonl"
    files["aborted"].write_text(header + "\n" + json.dumps({**first, "outcome": "aborted"}) + "\n")
    files["mismatch"] = tmp_path / "mismatch.jsonl"
    files["mismatch"].write_text(header + "\n" + json.dumps({**first, "steps": 5}) + "\n")
    files["empty"] = tmp_path / "empty.jsonl"
    files["empty"].write_text("")
    return files


BAD = [
    (["--out", "x.txt"], "must end in .gif, .mp4 or .png"),
    (["--out", "{tmp}/no/such/x.png"], "no folder"),
    (["--index", "7", "--out", "{tmp}/x.png"], "has 2 episodes; no index 7"),
    (["--frame", "3", "--out", "{tmp}/x.gif"], "--frame writes one image"),
    (["--frame", "999", "--out", "{tmp}/x.png"], "--frame 999: episode 0 has frames 0.."),
    (["--fps", "0", "--out", "{tmp}/x.gif"], "--fps 0"),
    (["--size", "50", "--out", "{tmp}/x.png"], "--size 50"),
    (["--fps", "ten", "--out", "{tmp}/x.gif"], "invalid int value: 'ten'"),
    (["@headerless", "--out", "{tmp}/x.png"], "no run header before episode 0"),
    (["@aborted", "--out", "{tmp}/x.png"], "episode 0 is an aborted attempt"),
    (["@mismatch", "--out", "{tmp}/x.png"], "the record in collision at step 5"),
    (["@empty", "--out", "{tmp}/x.png"], "no episodes"),
    (["@missing", "--out", "{tmp}/x.png"], "No such file or directory"),
]


@pytest.mark.parametrize(("args", "message"), BAD, ids=[m.split(":")[0][:24] for _, m in BAD])
def test_bad_input_is_one_line_exit_2_and_writes_nothing(
    solo_results, tmp_path, capsys, args, message
):
    out_dir = tmp_path / "out"
    out_dir.mkdir()
    files = _bad_files(tmp_path, solo_results)
    files["missing"] = tmp_path / "missing.jsonl"
    source = str(solo_results)
    argv = []
    for a in args:
        if a.startswith("@"):
            source = str(files[a[1:]])
        else:
            argv.append(a.replace("{tmp}", str(out_dir)))
    try:
        code = main([source, *argv])
    except SystemExit as exc:  # argparse's own errors: one line through ProgramParser
        code = exc.code
    err = capsys.readouterr().err
    assert code == 2
    assert message in err and err.count("\n") == 1 and "Traceback" not in err, err
    assert list(out_dir.iterdir()) == []


def test_an_unwritable_output_is_one_line(solo_results, capsys):
    assert main([str(solo_results), "--out", "/proc/replay.png", "--size", "200"]) == 2
    err = capsys.readouterr().err
    assert (
        err.startswith("sim-server render: cannot write /proc/replay.png") and err.count("\n") == 1
    )
    assert not Path("/proc/replay.png").exists()


@pytest.mark.parametrize(
    ("hidden", "out", "message"),
    [("PIL", "x.png", "needs Pillow"), ("imageio", "x.mp4", "an .mp4 needs imageio")],
)
def test_missing_libraries_are_one_line(solo_results, tmp_path, hidden, out, message):
    code = (
        f"import sys; sys.modules[{hidden!r}] = None; "
        "from sim_server.render.cli import main; sys.exit(main(sys.argv[1:]))"
    )
    done = subprocess.run(
        [sys.executable, "-c", code, str(solo_results), "--out", str(tmp_path / out)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == 2 and message in done.stderr, done.stderr
    assert done.stderr.count("\n") == 1 and not (tmp_path / out).exists()


def test_headless_runs_never_import_rendering():
    code = (
        "import sys; from sim_server.episodes import Episode, Scenario; "
        "from sim_server.teams import load_team; "
        "Episode(Scenario(), load_team('night1_none'), 'left', 0).run(lambda p: 'ai'); "
        "assert 'PIL' not in sys.modules and 'sim_server.render' not in sys.modules"
    )
    subprocess.run([sys.executable, "-c", code], check=True)
