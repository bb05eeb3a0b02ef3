"""Rendering: rgb_array frames with the mode written on them, headless, and RecordVideo's MP4."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import hmdp_gym
from hmdp_gym.hmdp import Mode

TEXT_ROWS = slice(0, 24)  # the label "t = ... mode: ..." sits above the road [px]


@pytest.fixture(autouse=True)
def headless(monkeypatch):
    """No display: SDL's dummy video driver, as on a server or in CI."""
    pygame = pytest.importorskip("pygame")
    monkeypatch.setenv("SDL_VIDEODRIVER", "dummy")
    pygame.display.quit()
    yield
    pygame.display.quit()


def _env(**config) -> gym.Env:
    return gym.make(
        hmdp_gym.ENV_ID, config={"scenario": "paper", "low_level": "ideal", **config}, render_mode="rgb_array"
    )


def _frame_after(action: Mode) -> np.ndarray:
    env = _env()
    env.reset(seed=0)
    env.step(int(action))
    frame = env.render()
    env.close()
    return frame


def test_rgb_array_frames_show_the_road():
    env = _env(screen_width=640, screen_height=120)
    env.reset(seed=0)
    frame = env.render()
    env.close()
    assert frame.shape == (120, 640, 3) and frame.dtype == np.uint8
    colours = np.unique(frame.reshape(-1, 3), axis=0)
    assert len(colours) > 10, "not a blank frame: road, lane lines, vehicles and text drawn"
    road = frame[TEXT_ROWS.stop :]
    assert (road == [50, 200, 0]).all(axis=-1).any(), "the ego is drawn in its colour"


def test_the_mode_is_written_on_the_frame():
    cruise, braking, cruise_again = (_frame_after(m) for m in (Mode.CRUISE, Mode.BRAKING, Mode.CRUISE))
    np.testing.assert_array_equal(cruise[TEXT_ROWS], cruise_again[TEXT_ROWS])  # same state, same text
    assert (cruise[TEXT_ROWS] != braking[TEXT_ROWS]).any(), "same time, different mode: different text"
    text = (cruise[TEXT_ROWS] < 60).all(axis=-1)  # dark label pixels on the grey background
    assert text.sum() > 50


def test_render_without_a_render_mode_returns_none():
    env = gym.make(hmdp_gym.ENV_ID, config={"scenario": "paper"})
    env.reset(seed=0)
    with pytest.warns(UserWarning, match="render_mode"):
        assert env.unwrapped.render() is None


def test_record_video_writes_an_mp4(tmp_path):
    imageio = pytest.importorskip("imageio")
    env = gym.wrappers.RecordVideo(
        _env(), str(tmp_path / "videos"), episode_trigger=lambda episode: True, disable_logger=True
    )
    env.reset(seed=0)
    steps = 0
    for action in [Mode.QLC] * 6 + [Mode.CRUISE] * 6:
        steps += 1
        _, _, terminated, truncated, _ = env.step(int(action))
        if terminated or truncated:
            break
    env.close()
    videos = list((tmp_path / "videos").glob("*.mp4"))
    assert len(videos) == 1 and videos[0].stat().st_size > 1000
    reader = imageio.get_reader(videos[0])
    frames = [frame for frame in reader]
    reader.close()
    assert len(frames) >= steps and frames[0].ndim == 3


def test_vehicles_are_drawn_with_their_size():
    def red_pixels(length: float) -> int:
        scenario = {
            "ego": {"x": 0.0, "speed": 20.0},
            "vehicles": [{"name": "Or", "lane": "right", "x": 30.0, "speed": 0.0, "length": length}],
        }
        env = gym.make(
            hmdp_gym.ENV_ID, config={"scenario": scenario, "low_level": "ideal"}, render_mode="rgb_array"
        )
        env.reset(seed=0)
        frame = env.render()
        env.close()
        return int((frame[TEXT_ROWS.stop :] == [200, 50, 50]).all(axis=-1).sum())  # Or's colour

    car, truck = red_pixels(5.0), red_pixels(15.0)
    assert car > 0 and 2.0 < truck / car < 4.0  # three times as long, the same width
