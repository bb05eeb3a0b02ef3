"""The lanes the planners see a vehicle in: ``Scene.in_lanes`` (every lane of the ego's two its body
overlaps), and the rule-based agent and the prediction seeing a cut-in once it overlaps the target lane."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import hmdp_gym
from agents import make_agent
from agents.planning.abstract_model import parameters_from_config
from agents.planning.prediction import OthersPrediction, nearest
from hmdp_gym import observation
from hmdp_gym import traffic_kernels as kernels
from hmdp_gym.constants import LANE_WIDTH, VEHICLE_LENGTH, VEHICLE_WIDTH
from hmdp_gym.hmdp import Mode

W = LANE_WIDTH
HALF = 0.5 * VEHICLE_WIDTH
SPEED = 20.0  # the ego's [m/s]


@pytest.fixture(scope="module")
def env():
    env = gym.make(hmdp_gym.ENV_ID, config={"low_level": "ideal"})
    yield env
    env.close()


def _obs(env, vehicles, widths=None, lateral_speeds=None) -> np.ndarray:
    """The observation of the ego cruising at SPEED on its original lane's centre, with vehicles
    ``(dx, lat, speed)`` in its frame (lat towards the target lane), one lane beyond the target."""
    cfg = env.unwrapped.config
    table = np.array([[dx, lat, v, 0.0] for dx, lat, v in vehicles]).reshape(-1, 4)
    n = len(vehicles)
    return observation.encode(
        np.array([0.0, 0.0, 0.0, SPEED]), Mode.CRUISE, (0.0, 0.0, 0.0), 0, 0.0, table,
        np.full(n, VEHICLE_LENGTH), cfg["vehicles_count"], cfg["perception_distance"],
        np.zeros(n) if lateral_speeds is None else np.asarray(lateral_speeds, dtype=float),
        np.full(n, VEHICLE_WIDTH) if widths is None else np.asarray(widths, dtype=float),
        (1, 0), W,
    )  # fmt: skip


def _rows(scene) -> list[tuple[float, int]]:
    split = scene.in_lanes(W)
    return list(zip(split.dx.tolist(), split.lanes(W).tolist(), strict=True))


def test_a_vehicle_straddling_the_two_lanes_is_in_both(env):
    scene = observation.decode(_obs(env, [(12.0, 0.5 * W, 18.0), (-9.0, 0.0, 22.0)]))
    assert _rows(scene) == [(-9.0, 0), (12.0, 0), (12.0, 1)]  # nearest first, a row per lane
    split = scene.in_lanes(W)
    np.testing.assert_array_equal(split.others_speed, [22.0, 18.0, 18.0])
    assert scene.others_lane is None and len(scene.dx) == 2  # the scene itself is left as it was


@pytest.mark.parametrize("lat", [2.0 * W, -W, 1.5 * W + HALF, -0.5 * W - HALF], ids=["2", "-1", "2-touching", "-1-touching"])  # fmt: skip
def test_a_vehicle_wholly_in_lane_2_or_minus_1_is_dropped(env, lat):
    scene = observation.decode(_obs(env, [(5.0, lat, SPEED), (30.0, W, SPEED)]))
    assert _rows(scene) == [(30.0, 1)]


@pytest.mark.parametrize("eps", [1e-9, -1e-9], ids=["into", "short-of"])
def test_a_body_counts_in_a_lane_from_the_first_overlap(env, eps):
    """Touching the line is not overlapping (as the traffic's own occupancy has it)."""
    scene = observation.decode(
        _obs(env, [(5.0, 1.5 * W + HALF - eps, SPEED), (-5.0, -0.5 * W - HALF + eps, SPEED)])
    )
    expected = [(-5.0, 0), (5.0, 1)] if eps > 0 else []
    assert sorted(_rows(scene)) == expected


def test_each_vehicle_counts_with_its_own_width(env):
    scene = observation.decode(_obs(env, [(5.0, 0.5, SPEED), (-5.0, 0.5, SPEED)], widths=[3.0, 2.5]))
    assert _rows(scene) == [(5.0, 0), (5.0, 1), (-5.0, 0)]  # 0.5 + 1.5 m reaches past the line at 1.9 m


def test_in_lanes_is_idempotent(env):
    scene = observation.decode(_obs(env, [(12.0, 0.5 * W, 18.0), (-9.0, 1.4 * W, 22.0), (40.0, 2 * W, 0.0)]))
    once = scene.in_lanes(W)
    twice = once.in_lanes(W)
    for field in ("dx", "dy", "dv", "others_acceleration", "others_length", "others_width", "others_lane"):
        np.testing.assert_array_equal(getattr(twice, field), getattr(once, field))


@pytest.mark.parametrize("direction", [1, -1])
def test_in_lanes_agrees_with_the_traffics_occupancy(env, direction):
    """The planners' lanes are the world's: the lanes of the road the traffic's kernels say a body
    overlaps, in the ego's frame (origin lane 2 of five, target on ``direction``'s side)."""
    road, origin = kernels.Road(5, W), 2
    rng = np.random.default_rng(0)
    lats = rng.uniform(-2.0 * W, 3.0 * W, size=400)
    widths = rng.uniform(1.5, 3.5, size=400)
    for lat, width in zip(lats.tolist(), widths.tolist(), strict=True):
        low, high = kernels.lanes_overlapped(origin * W + direction * lat, 0.5 * width, road)
        frame = sorted((k - origin) * direction for k in range(low, high + 1))
        scene = observation.decode(_obs(env, [(5.0, lat, SPEED)], widths=[width]))
        assert scene.in_lanes(W).lanes(W).tolist() == [f for f in frame if f in (0, 1)], (lat, width)


# ---------------------------------------------------------------------------- the agents see it
def test_the_rule_based_agent_waits_for_a_straddling_vehicle_in_the_gap(env):
    agent = make_agent("rule-based", env)
    assert agent.act(_obs(env, [])) == Mode.QLC  # a free target lane: it initiates
    cutter = (1.0, 1.5 * W, SPEED)  # alongside, half in the target lane, heading into it
    assert agent.act(_obs(env, [cutter], lateral_speeds=[-1.0])) != Mode.QLC
    wholly_far = (1.0, 1.5 * W + HALF + 1e-6, SPEED)
    assert agent.act(_obs(env, [wholly_far], lateral_speeds=[-1.0])) == Mode.QLC


def test_the_prediction_puts_a_straddling_vehicle_in_the_target_lane(env):
    params = parameters_from_config(env.unwrapped.config)
    for lat, lanes in ((1.5 * W, [1]), (1.5 * W + HALF + 1e-6, []), (0.5 * W, [0, 1])):
        scene = observation.decode(_obs(env, [(12.0, lat, SPEED - 2.0)]))
        prediction = OthersPrediction(scene, params, steps=4)
        assert prediction.lane.tolist() == lanes
        tables = prediction.tables()
        j, gap = nearest(4, 4 * params.dt * SPEED, 1, True, tables)  # the ego cruising at SPEED
        if 1 in lanes:
            assert gap == pytest.approx(12.0 - 4 * params.dt * 2.0 - VEHICLE_LENGTH, abs=1e-12)
        else:
            assert j == -1 and gap == np.inf


@pytest.mark.parametrize("ego_lane, far", [(0, 2), (2, 0)], ids=["target-left", "target-right"])
def test_the_prediction_sees_a_cut_in_from_the_far_lane_once_it_overlaps_the_target_lane(ego_lane, far):
    """Through the env on three lanes: a car cuts from the far lane into the target lane beside
    the ego; at every decision the prediction has it in the target lane exactly while the world
    has its body over that lane."""
    target = 1
    scenario = {
        "lanes_count": 3,
        "ego": {"lane": ego_lane, "target_lane": target, "x": 0.0, "speed": SPEED},
        "vehicles": [{"name": "C", "lane": far, "x": 15.0, "speed": SPEED, "behavior": "profile",
                      "lane_changes": [[0.5, target, 2.0]]}],
        "duration": 4.0,
    }  # fmt: skip
    env = gym.make(hmdp_gym.ENV_ID, config={"scenario": scenario, "low_level": "ideal"})
    params = parameters_from_config(env.unwrapped.config)
    obs, _ = env.reset(seed=0)
    seen = []
    for _ in range(8):
        y = float(env.unwrapped.world.traffic.y[0])
        overlaps = y - HALF < (target + 0.5) * W and y + HALF > (target - 0.5) * W
        prediction = OthersPrediction(observation.decode(obs), params, steps=0)
        assert prediction.lane.tolist() == ([1] if overlaps else [])
        seen.append(overlaps)
        obs, _, terminated, truncated, _ = env.step(int(Mode.CRUISE))
        assert not (terminated or truncated)
    env.close()
    assert seen[0] is False and seen[-1] is True
