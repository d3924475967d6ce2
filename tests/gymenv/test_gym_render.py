"""Gymnasium rendering of the in-process env: rgb_array frames of the current world, the human
window (off-screen SDL here), one clear error where a mode cannot work, RecordVideo."""

from __future__ import annotations

import sys

import numpy as np
import pytest

gym = pytest.importorskip("gymnasium")
pytest.importorskip("PIL")

import gym_env  # noqa: E402
from gym_env import render as rendering  # noqa: E402
from gym_env.inprocess import ManagerEnv  # noqa: E402

TEAM = "night1_colorblind1"


def headless(monkeypatch) -> None:
    for key in ("SDL_VIDEODRIVER", "DISPLAY", "WAYLAND_DISPLAY"):
        monkeypatch.delenv(key, raising=False)


def test_the_env_declares_its_render_modes_and_rate():
    assert ManagerEnv.metadata["render_modes"] == ["rgb_array", "human"]
    assert ManagerEnv.metadata["render_fps"] == 10  # one simulator step of 0.1 s a frame


def test_rgb_array_is_the_current_world_as_uint8_frames():
    env = gym.make(gym_env.INPROCESS_ID, team=TEAM, render_mode="rgb_array", seed=100)
    env.reset(seed=0)
    first = env.render()
    assert isinstance(first, np.ndarray) and first.dtype == np.uint8
    assert first.ndim == 3 and first.shape[2] == 3 and first.shape[0] >= 300
    assert first.shape[0] % 2 == 0 and first.shape[1] % 2 == 0  # what video encoders need
    assert len(np.unique(first.reshape(-1, 3), axis=0)) > 10, "a drawing, not a blank"
    env.step(1)
    later = env.render()
    assert later.shape == first.shape and not np.array_equal(later, first), "the world moved"
    env.close()


def test_even_pads_odd_frames_by_one_edge_pixel():
    odd = np.arange(5 * 7 * 3, dtype=np.uint8).reshape(5, 7, 3)
    padded = rendering.even(odd)
    assert padded.shape == (6, 8, 3)
    np.testing.assert_array_equal(padded[:5, :7], odd)
    np.testing.assert_array_equal(padded[5, :7], odd[4])
    assert rendering.even(padded) is padded


def test_human_without_a_display_is_one_clear_error_at_construction(monkeypatch):
    headless(monkeypatch)
    with pytest.raises(rendering.RenderUnavailable, match="needs a display") as err:
        gym.make(gym_env.INPROCESS_ID, team=TEAM, render_mode="human")
    assert "\n" not in str(err.value) and "rgb_array" in str(err.value)


def test_human_without_pygame_is_one_clear_error_at_construction(monkeypatch):
    monkeypatch.setenv("SDL_VIDEODRIVER", "dummy")
    monkeypatch.setitem(sys.modules, "pygame", None)  # what Python does for a missing package
    with pytest.raises(gym.error.DependencyNotInstalled, match=r"pygame.*\[window\]"):
        ManagerEnv(team=TEAM, render_mode="human")


def test_an_unknown_render_mode_is_refused():
    with pytest.raises(ValueError, match="render_mode"):
        ManagerEnv(team=TEAM, render_mode="ansi")


def test_human_mode_shows_every_simulator_step_in_a_pygame_window(monkeypatch):
    pygame = pytest.importorskip("pygame")
    monkeypatch.setenv("SDL_VIDEODRIVER", "dummy")  # a real window, off-screen
    env = ManagerEnv(team=TEAM, render_mode="human", seed=100)
    env.metadata = {**env.metadata, "render_fps": 1000}  # no real-time wait in a test
    shown: list[np.ndarray] = []
    real = env._window.show

    def counting(frames, fps):
        shown.extend(frames)
        real(frames, fps)

    env._window.show = counting
    assert env.reset(seed=0)[1]["sim_step"] == 0 and env.render() is None
    assert len(shown) == 1, "the start, once (render() after reset adds nothing)"
    assert env._window.is_open
    size = pygame.display.get_surface().get_size()
    frame = rendering.frame_array(env.team, env.episode, ())
    assert size == (frame.shape[1], frame.shape[0])
    _, _, _, _, info = env.step(1)
    assert len(shown) == info["sim_step"] + 1, "each simulator step once"
    assert not np.array_equal(shown[0], shown[-1])
    env.close()
    assert not env._window.is_open and not pygame.display.get_init()


def test_record_video_writes_a_video_of_the_episode(tmp_path):
    pytest.importorskip("moviepy", reason="Gymnasium's RecordVideo writes through moviepy")
    import imageio.v2 as imageio
    from gymnasium.wrappers import RecordVideo

    env = gym.make(gym_env.INPROCESS_ID, team=TEAM, render_mode="rgb_array", seed=100)
    env = RecordVideo(env, str(tmp_path), episode_trigger=lambda k: True, disable_logger=True)
    env.reset(seed=0)
    steps = 0
    while True:
        _, _, terminated, truncated, _ = env.step(1)
        steps += 1
        if terminated or truncated:
            break
    env.close()
    (video,) = tmp_path.glob("*.mp4")
    reader = imageio.get_reader(video)
    frames = [f for f in reader]
    reader.close()
    assert len(frames) == steps + 1  # the start and every decision point after it
    assert frames[0].ndim == 3 and frames[0].shape[2] == 3


def test_the_env_loads_no_renderer_window_or_torch_until_asked():
    import subprocess

    code = (
        "import sys, gym_env.inprocess;"
        "e = gym_env.inprocess.ManagerEnv(); e.reset(seed=0); e.step(0);"
        "bad = sorted(m for m in sys.modules if m.split('.')[0] in ('torch', 'PIL', 'pygame')"
        " or m.startswith('sim_server.render'));"
        "sys.exit(repr(bad) if bad else 0)"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr + done.stdout
