"""Rendering: frames that explain themselves (header, legend, overview), headless, human mode in
real time, and RecordVideo's MP4."""

from __future__ import annotations

import os
import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest

import hmdp_gym
from hmdp_gym import frame_panels as panels
from hmdp_gym import rendering
from hmdp_gym.hmdp import Mode

TEXT_ROWS = slice(0, 24)  # the first header line "t = ... mode: ... speed ..." [px]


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
    env = _env(screen_width=640, screen_height=200)
    env.reset(seed=0)
    frame = env.render()
    env.close()
    assert frame.shape == (200, 640, 3) and frame.dtype == np.uint8
    colours = np.unique(frame.reshape(-1, 3), axis=0)
    assert len(colours) > 10, "not a blank frame: road, lane lines, vehicles and text drawn"
    road = frame[panels.HEADER_HEIGHT : panels.HEADER_HEIGHT + panels.road_height(200)]
    assert (road == panels.EGO_COLOR).all(axis=-1).any(), "the ego is drawn in its colour"


def _first_frame(**config) -> tuple[np.ndarray, dict]:
    env = _env(**config)
    _, info = env.reset(seed=0)
    frame = env.render()
    env.close()
    return frame, info


def test_the_obstacle_150_m_ahead_is_on_the_first_frame_of_the_paper_scenario():
    frame, _ = _first_frame()
    top = panels.HEADER_HEIGHT + panels.road_height(frame.shape[0])
    overview = frame[top : top + panels.OVERVIEW_HEIGHT]
    columns = np.flatnonzero((overview == panels.ROLE_COLORS["Or"]).all(axis=-1).any(axis=0))
    ego = np.flatnonzero((overview == panels.EGO_COLOR).all(axis=-1).any(axis=0))
    scale = (frame.shape[1] - 16) / (panels.OVERVIEW_BEHIND + 200.0)  # [px/m], perception distance 200 m
    assert len(columns) > 5 and len(ego) > 5
    assert (columns.mean() - ego.mean()) / scale == pytest.approx(150.0, abs=2.0)  # Or's centre, 150 m ahead


def test_the_legend_names_every_colour_and_the_header_the_speed_and_gaps():
    frame, info = _first_frame()
    legend = frame[-panels.LEGEND_HEIGHT :]
    for text, colour in panels.LEGEND.values():
        assert (legend == colour).all(axis=-1).sum() > 100, text  # its swatch
    first, second = panels.header_lines(info["time"], info["mode"], info["ego"]["speed"], info["gaps"])
    assert first == "t =  0.0 s   mode: Cruise   speed 25.0 m/s"
    # the paper scenario's centres (Or +150 m, Og +25 m, Ob -22 m) less one 5 m vehicle length
    assert second == "gaps (bumper to bumper):   Or 145.0 m   Og 20.0 m   Ob 17.0 m"
    header = frame[: panels.HEADER_HEIGHT]
    assert ((header < 60).all(axis=-1).sum(axis=1) > 0).sum() > 20  # both lines of dark text are drawn


def test_narrow_frames_keep_a_one_row_legend():
    frame, _ = _first_frame(screen_width=panels.MIN_WIDTH)
    legend = frame[-panels.LEGEND_HEIGHT :]
    for _, colour in panels.LEGEND.values():
        assert (legend == colour).all(axis=-1).any()


@pytest.mark.parametrize(
    "config, message",
    [
        ({"screen_height": 150}, r"config\.screen_height: expected an integer number of pixels >= 195"),
        ({"screen_width": 300}, r"config\.screen_width: expected an integer number of pixels >= 480"),
        ({"render_speed": -1.0}, r"config\.render_speed: expected a finite number >= 0"),
        ({"real_time_rendering": True}, r"config\.real_time_rendering: replaced by config\.render_speed"),
    ],
)
def test_bad_render_config_is_named(config, message):
    with pytest.raises(ValueError, match=message):
        gym.make(hmdp_gym.ENV_ID, config=config)


class _Clock:
    """A fake ``time`` for the renderer: ``sleep`` moves the clock on, nothing else does."""

    def __init__(self) -> None:
        self.now = 0.0

    def perf_counter(self) -> float:
        return self.now

    def sleep(self, seconds: float) -> None:
        self.now += seconds


@pytest.mark.parametrize("speed, key", [(1.0, None), (4.0, None), (1.0, "K_PLUS")])
def test_human_rendering_plays_in_real_time_unless_sped_up(speed, key, monkeypatch):
    pygame = pytest.importorskip("pygame")
    clock = _Clock()
    monkeypatch.setattr(rendering, "time", clock)
    env = gym.make(
        hmdp_gym.ENV_ID,
        config={"scenario": "paper", "low_level": "ideal", "after_goal": "terminate", "render_speed": speed},
        render_mode="human",
    )
    env.reset(seed=0)
    if key is not None:
        pygame.event.post(pygame.event.Event(pygame.KEYDOWN, key=getattr(pygame, key)))
    for action in [Mode.BRAKING] * 10:
        env.step(int(action))
    env.close()
    simulated = 4.0  # 10 decisions of 0.4 s
    if key is None:
        assert clock.now == pytest.approx(simulated / speed)
    else:  # the key doubles the speed from the first frame after the reset, at t = 0.1 s
        assert clock.now == pytest.approx((simulated - 0.1) / 2)


def test_rendering_prints_no_sdl_warning(tmp_path):
    script = (
        "import gymnasium as gym, hmdp_gym\n"
        "env = gym.make('hmdp-lane-change-v0', config={'scenario': 'paper'}, render_mode='rgb_array')\n"
        "env.reset(seed=0)\n"
        "assert env.render().shape == (240, 900, 3)\n"
    )
    environment = {k: v for k, v in os.environ.items() if k not in ("XDG_RUNTIME_DIR", "SDL_VIDEODRIVER")}
    result = subprocess.run(
        [sys.executable, "-c", script],
        capture_output=True,
        text=True,
        env=environment,
        timeout=120,
        cwd=tmp_path,
    )
    assert result.returncode == 0, result.stderr
    assert "XDG_RUNTIME_DIR" not in result.stderr and "SDL" not in result.stderr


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


def _mid_change_frame(lanes: int, origin: int, target: int, mover: tuple[int, int] | None):
    """A frame at t = 1.2 s with the ego changing from ``origin`` to ``target`` and M, 30 m ahead,
    halfway from lane ``mover[0]`` to lane ``mover[1]`` (a 2 s change begun at 0.2 s; None: no M),
    with the road view's surface and the env."""
    scenario = {
        "lanes_count": lanes,
        "ego": {"lane": origin, "target_lane": target, "x": 0.0, "speed": 20.0},
        "vehicles": [] if mover is None else [
            {"name": "M", "lane": mover[0], "x": 30.0, "speed": 20.0, "behavior": "profile",
             "lane_changes": [[0.2, mover[1], 2.0]]},
        ],
        "duration": 10.0,
    }  # fmt: skip
    env = _env(scenario=scenario)
    env.reset(seed=0)
    for _ in range(3):
        env.step(int(Mode.QLC))
    frame = env.render()
    return frame, env.unwrapped._renderer.viewer.sim_surface, env


def _rows(image: np.ndarray, colour) -> np.ndarray:
    return np.flatnonzero((image == colour).all(axis=-1).any(axis=1))


def test_a_vehicle_mid_change_is_drawn_across_the_lane_marking_heading_for_its_new_lane():
    """Four lanes, M from lane 3 (the leftmost, highway-env's 0, at the top) into lane 2: its body
    straddles the striped line between them, its centre between the two lanes' centres, its
    front lower than its back; in the overview too it straddles that lane line."""
    frame, surface, env = _mid_change_frame(4, 0, 1, (3, 2))
    width = env.unwrapped.config["lane_width"]
    y = env.unwrapped.world.traffic.y[0]
    env.close()
    assert y == pytest.approx(2.5 * width)  # halfway
    road = frame[panels.HEADER_HEIGHT : panels.HEADER_HEIGHT + panels.road_height(frame.shape[0], 4)]
    body = (road == panels.OTHER_COLOR).all(axis=-1)
    rows, columns = np.flatnonzero(body.any(axis=1)), np.flatnonzero(body.any(axis=0))
    _, line = surface.pos2pix(30.0, 0.5 * width)  # the line between highway-env's lanes 0 and 1
    _, top_centre = surface.pos2pix(30.0, 0.0)
    _, next_centre = surface.pos2pix(30.0, width)
    assert (road[line] == 255).all(axis=-1).sum() > 100, "the striped line is drawn on that row"
    assert top_centre < rows.min() < line < rows.max() < next_centre
    assert abs(0.5 * (rows.min() + rows.max()) - line) <= 2
    back, front = body[:, columns[:5]], body[:, columns[-5:]]
    assert np.flatnonzero(front.any(axis=1)).mean() > np.flatnonzero(back.any(axis=1)).mean() + 1
    top = panels.HEADER_HEIGHT + panels.road_height(frame.shape[0], 4)
    overview = frame[top : top + panels.overview_height(4)]
    rows = _rows(overview, panels.OTHER_COLOR)
    line = 6 + panels.LANE_PIXELS[4]  # the line below the top lane [px from the overview's top]
    assert len(rows) and rows.min() < line < rows.max()


@pytest.mark.parametrize("lanes, origin, target", [(2, 1, 0), (3, 1, 0), (5, 3, 2), (5, 1, 2)])
def test_the_ego_and_its_target_lane_are_where_the_road_has_them(lanes, origin, target):
    """Every lane's striped line is drawn and the ego, to the left or to the right, is drawn in the
    lane highway-env has it in; the header names the change off the paper's road."""
    frame, surface, env = _mid_change_frame(lanes, origin, target, None)
    width = env.unwrapped.config["lane_width"]
    ego_y = env.unwrapped.vehicle.position[1]
    env.close()
    road = frame[panels.HEADER_HEIGHT : panels.HEADER_HEIGHT + panels.road_height(frame.shape[0], lanes)]
    for line in range(1, lanes):
        _, row = surface.pos2pix(0.0, (line - 0.5) * width)
        assert (road[row] == 255).all(axis=-1).sum() > 100, f"the line between lanes {line - 1} and {line}"
    rows = _rows(road, panels.EGO_COLOR)
    _, centre = surface.pos2pix(0.0, ego_y)
    assert abs(0.5 * (rows.min() + rows.max()) - centre) <= 2
    hw_origin, hw_target = lanes - 1 - origin, lanes - 1 - target
    assert min(hw_origin, hw_target) * width < ego_y < max(hw_origin, hw_target) * width  # on its way
    long, short = panels.lane_change_text(lanes, origin, target)
    assert f"lane {origin} to lane {target}" in long and ("right" in long) == (target < origin)
