"""``hmdp-lane-change-v0``: API checks, determinism, the action mask, rewards and ends, config
errors (the modes' execution: test_mode_execution.py)."""

from __future__ import annotations

import copy
import hashlib
import json
import math
import subprocess
import sys
import warnings
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env

import hmdp_gym
from hmdp_gym import hmdp, observation, scenarios
from hmdp_gym.hmdp import Mode

LANE = 3.8  # lane width [m]
T_QLC = 2.4  # full lane change [s]
EMPTY = {"ego": {"lane": "right", "x": 0.0, "speed": 25.0}, "vehicles": [], "duration": 8.0}


def make(scenario="random", **config) -> gym.Env:
    return gym.make(hmdp_gym.ENV_ID, config={"scenario": scenario, **config})


def quintic(s):
    """10s³ - 15s⁴ + 6s⁵ on [0, 1], paper eq. (yupdate), written here independently of ego.py."""
    s = np.clip(s, 0.0, 1.0)
    return 10.0 * s**3 - 15.0 * s**4 + 6.0 * s**5


# ----------------------------------------------------------------------------- API checkers


@pytest.fixture(scope="module")
def paper_file(tmp_path_factory) -> Path:
    file = tmp_path_factory.mktemp("scenarios") / "paper.json"
    file.write_text(json.dumps(scenarios.paper_scenario()))
    return file


@pytest.mark.parametrize("kind", ["paper", "random", "nominal", "adversarial", "file", "dict"])
def test_gymnasium_and_sb3_checkers_pass(kind, paper_file):
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    scenario = {"file": str(paper_file), "dict": scenarios.paper_scenario()}.get(kind, kind)
    env = make(scenario)
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*Box observation space (minimum|maximum) value is")
        gym_check_env(env.unwrapped, skip_render_check=True)
        sb3_check_env(env.unwrapped, warn=True)
    obs, info = env.reset(seed=1)
    assert env.observation_space.contains(obs)
    assert info["scenario"] == {"file": "paper", "dict": "paper"}.get(kind, info["scenario"])


def test_registration_and_spaces():
    env = make("paper", vehicles_count=5)
    assert env.spec.id == hmdp_gym.ENV_ID
    assert env.action_space == gym.spaces.Discrete(5)
    assert env.observation_space.shape == (observation.N_EGO + 5 * observation.N_VEHICLE,)
    assert env.observation_space.dtype == np.float64


# ----------------------------------------------------------------------------- determinism


def _digest(config: dict, seed: int, steps: int) -> str:
    """Hash of every observation's bytes and the repr of every reward, flag and info."""
    env = gym.make(hmdp_gym.ENV_ID, config=config)
    rng = np.random.default_rng(seed)
    digest = hashlib.sha256()
    obs, info = env.reset(seed=seed)
    digest.update(obs.tobytes() + repr(info).encode())
    for _ in range(steps):
        mask = env.unwrapped.action_masks()
        action = int(rng.integers(5)) if rng.random() < 0.2 else int(rng.choice(np.flatnonzero(mask)))
        obs, reward, terminated, truncated, info = env.step(action)
        digest.update(obs.tobytes() + repr((reward, terminated, truncated, info)).encode())
        if terminated or truncated:
            obs, info = env.reset()
            digest.update(obs.tobytes() + repr(info).encode())
    return digest.hexdigest()


DIGEST_CASES = [
    ({"scenario": "random", "low_level": "mpc"}, 7, 60),
    ({"scenario": "paper", "low_level": "mpc"}, 0, 30),
    ({"scenario": "nominal", "low_level": "ideal"}, 3, 40),
]


def test_same_seed_same_episode_across_processes():
    here = [_digest(config, seed, steps) for config, seed, steps in DIGEST_CASES]
    assert here == [_digest(config, seed, steps) for config, seed, steps in DIGEST_CASES]
    code = (
        "import json, sys; sys.path.insert(0, sys.argv[1]); from test_lane_change_env import _digest; "
        "print(json.dumps([_digest(c, s, n) for c, s, n in json.loads(sys.argv[2])]))"
    )
    child = subprocess.run(
        [sys.executable, "-c", code, str(Path(__file__).parent), json.dumps(DIGEST_CASES)],
        capture_output=True,
        text=True,
        timeout=120,
        check=True,
    )
    assert json.loads(child.stdout.strip().splitlines()[-1]) == here
    # ... and the digest does see the seed.
    assert _digest(*DIGEST_CASES[0][:1], 8, 60) != here[0]


# ----------------------------------------------------------------------------- time convention


def test_first_info_carries_time_04_and_the_mode_chosen_at_zero():
    env = make("paper")
    _, info = env.reset(seed=0)
    assert info["time"] == 0.0 and info["mode"] == "Cruise" and info["hmdp_action"] is None
    _, _, _, _, info = env.step(int(Mode.QLC))
    assert info["time"] == pytest.approx(0.4, abs=1e-12)
    assert info["mode"] == "QLC" and info["hmdp_action"] == "Initiate" and not info["invalid_action"]
    _, _, _, _, info = env.step(int(Mode.RETURN))
    assert info["time"] == pytest.approx(0.8, abs=1e-12)
    assert info["mode"] == "Return" and info["hmdp_action"] == "Abandon"


def test_info_keys():
    env = make("paper")
    _, info = env.reset(seed=0)
    _, _, _, _, info = env.step(0)
    for key in (
        "mode",
        "hmdp_action",
        "invalid_action",
        "action_mask",
        "crashed",
        "success",
        "time",
        "ego",
        "gaps",
    ):
        assert key in info
    assert set(info["ego"]) >= {"x", "y", "lat", "speed", "lane"} and info["ego"]["lane"] == 0
    assert set(info["gaps"]) == {"Or", "Og", "Ob"}
    # Paper scenario at t = 0.4 s in Cruise: gaps bumper to bumper from the vehicles' positions.
    traffic, ego_x = env.unwrapped.world.traffic, info["ego"]["x"]
    assert info["gaps"]["Or"] == pytest.approx(traffic.x[0] - ego_x - 5.0)
    assert info["gaps"]["Og"] == pytest.approx(traffic.x[1] - ego_x - 5.0)
    assert info["gaps"]["Ob"] == pytest.approx(ego_x - traffic.x[2] - 5.0)


# ----------------------------------------------------------------------------- the mask


BY_LABEL = {m.label: m for m in Mode}


def _random_request(rng: np.random.Generator, mode: Mode, mask: np.ndarray) -> int:
    """Any of the 5 actions a third of the time; else a valid one, mostly carrying a QLC through."""
    if rng.random() < 0.35:
        return int(rng.integers(5))
    if mode == Mode.QLC and rng.random() < 0.85:
        return int(Mode.CRUISE if mask[Mode.CRUISE] else Mode.QLC)
    return int(rng.choice(np.flatnonzero(mask)))


def test_the_mask_is_honoured_over_random_episodes():
    env = make("random", low_level="ideal")
    rng = np.random.default_rng(0)
    counts = {"masked": 0, "allowed": 0, "recover_blocked": 0, "recover_allowed": 0, "return_blocked": 0}
    for episode in range(40):
        _, info = env.reset(seed=episode)
        done = False
        while not done:
            mask = env.unwrapped.action_masks()
            np.testing.assert_array_equal(mask, info["action_mask"])
            before, lat = BY_LABEL[info["mode"]], info["ego"]["lat"]
            # The hybrid guards, checked against the continuous state (ideal low level: lat exact).
            if before == Mode.QLC:
                assert mask[Mode.CRUISE] == (abs(lat - LANE) < 1e-9)
                counts["recover_allowed" if mask[Mode.CRUISE] else "recover_blocked"] += 1
            if before == Mode.RETURN:
                assert mask[Mode.CRUISE] == (abs(lat) < 1e-9)
                counts["return_blocked"] += not mask[Mode.CRUISE]
            action = _random_request(rng, before, mask)
            _, _, terminated, truncated, info = env.step(action)
            done = terminated or truncated
            after = BY_LABEL[info["mode"]]
            if mask[action]:
                counts["allowed"] += 1
                assert after == action and not info["invalid_action"]
                label = hmdp.action_for(before, after)
                assert info["hmdp_action"] == label.label and hmdp.transition(before, label) == after
            else:
                counts["masked"] += 1
                assert after == before and info["invalid_action"] and info["hmdp_action"] == "Maintain"
    assert min(counts.values()) >= 10, counts


def test_recover_from_qlc_is_masked_until_the_path_completes():
    env = make(EMPTY, low_level="ideal", policy_frequency=10)
    env.reset(seed=0)
    for k in range(1, 30):
        _, _, _, _, info = env.step(int(Mode.QLC))
        complete = k * 0.1 >= T_QLC - 1e-9
        assert info["action_mask"][Mode.CRUISE] == complete, k
        assert not info["action_mask"][Mode.ACCELERATION] and not info["action_mask"][Mode.BRAKING]
    _, _, _, _, info = env.step(int(Mode.CRUISE))
    assert info["mode"] == "Cruise" and info["hmdp_action"] == "Recover" and info["success"]


def test_actions_outside_the_space_raise():
    env = make("paper")
    env.reset(seed=0)
    for bad in (5, -1, 2.5, "2", None, True, np.array([1, 2])):
        with pytest.raises(ValueError, match="action"):
            env.unwrapped.step(bad)
    with pytest.raises(ValueError, match="action"):
        env.step(7)  # through gym.make's wrappers too
    _, _, _, _, info = env.unwrapped.step(np.int64(2))
    assert info["mode"] == "QLC"


def test_goal_terminates_with_success_and_the_costs_as_rewards():
    env = make(EMPTY, low_level="ideal")
    env.reset(seed=0)
    rewards = []
    for _ in range(6):  # 2.4 s of QLC
        _, reward, terminated, _, info = env.step(int(Mode.QLC))
        rewards.append(reward)
        assert not terminated
    assert info["action_mask"][Mode.CRUISE] and info["action_mask"][Mode.QLC]  # Recover, or Maintain
    _, reward, terminated, truncated, info = env.step(int(Mode.CRUISE))
    assert terminated and not truncated and info["success"] and reward == 0.0
    assert rewards == [-hmdp.DEFAULT_COSTS["c3"]] * 6
    assert info["metrics"]["success"] and info["metrics"]["cost"] == pytest.approx(6 * 2.0)
    assert info["metrics"]["time_to_goal"] == pytest.approx(2.8)


def test_collision_terminates_with_the_penalty():
    scenario = {"ego": {"x": 0.0, "speed": 25.0}, "vehicles": [{"lane": "right", "x": 30.0, "speed": 0.0}]}
    env = make(scenario, low_level="ideal", collision_reward=-50.0)
    env.reset(seed=0)
    for _ in range(10):
        _, reward, terminated, truncated, info = env.step(int(Mode.CRUISE))
        if terminated:
            break
    assert terminated and not truncated and info["crashed"] and not info["success"]
    assert reward == -hmdp.DEFAULT_COSTS["c0"] - 50.0
    assert info["metrics"]["collision"] and info["metrics"]["collision_at_fault"]
    assert info["ego"]["x"] + 5.0 >= env.unwrapped.world.traffic.x[0] - 1e-9


def test_truncated_at_duration():
    env = make(EMPTY, low_level="ideal", duration=2.0)
    env.reset(seed=0)
    flags = [env.step(int(Mode.CRUISE))[2:4] for _ in range(5)]
    assert flags == [(False, False)] * 4 + [(False, True)]


def test_a_step_after_the_end_raises_until_reset():
    env = make(EMPTY, low_level="ideal", duration=0.8)
    env.reset(seed=0)
    assert env.step(int(Mode.CRUISE))[3] is False and env.step(int(Mode.CRUISE))[3] is True
    with pytest.raises(RuntimeError, match=r"episode ended at t = 0\.8 s \(truncated.*call reset\(\)"):
        env.step(int(Mode.CRUISE))
    env = make(EMPTY, low_level="ideal")
    env.reset(seed=0)
    for _ in range(6):
        env.step(int(Mode.QLC))
    assert env.step(int(Mode.CRUISE))[2] is True  # the goal
    with pytest.raises(RuntimeError, match=r"terminated: the goal was reached"):
        env.step(int(Mode.CRUISE))
    env.reset(seed=1)
    env.step(int(Mode.CRUISE))  # a new episode steps again


def test_adversarial_scenarios_are_drawn_from_the_chosen_kinds_by_the_reset_seed():
    env = make("adversarial", adversarial_kinds=["braking-lead", "closing-gap"])
    drawn = [env.reset(seed=seed)[1] for seed in range(8)]
    assert {info["traffic_setting"] for info in drawn} == {"braking-lead", "closing-gap"}
    assert all(info["scenario"] == info["traffic_setting"] for info in drawn)
    env.reset(seed=5)
    first = env.unwrapped.scenario
    env.reset(seed=6)
    env.reset(seed=5)
    assert env.unwrapped.scenario == first  # seeded by reset
    env = make("adversarial", adversarial_kinds="emerging-rear")
    assert env.reset(seed=0)[1]["traffic_setting"] == "emerging-rear"


def test_observation_decodes_to_the_state():
    """K = 4: the nearest vehicle ahead and behind in each lane are always among the observed."""
    env = make("random", low_level="mpc", vehicles_count=4)
    obs, info = env.reset(seed=5)
    for action in (Mode.QLC, Mode.QLC, Mode.QLC):
        obs, _, _, _, info = env.step(int(action))
    scene = observation.decode(obs)
    unwrapped = env.unwrapped
    assert scene.mode == Mode.QLC and scene.lat == info["ego"]["y"] and scene.speed == info["ego"]["speed"]
    # The QLC began at t = 0 (the episode may end early: this seed's change meets Og).
    assert scene.lc_elapsed == pytest.approx(info["time"]) and scene.lc_duration == pytest.approx(T_QLC)
    traffic = unwrapped.world.traffic
    dx = traffic.x - info["ego"]["x"]
    # The nearest ahead and behind in each lane first, then the nearest others, sorted by |dx|.
    priority = []
    for lane in (0, 1):
        for ahead in (True, False):
            side = [i for i in range(traffic.n) if traffic.lane[i] == lane and (dx[i] >= 0) == ahead]
            if side:
                priority.append(min(side, key=lambda i: abs(dx[i])))
    rest = [i for i in np.argsort(np.abs(dx), kind="stable") if i not in priority]
    near = np.array(sorted((priority + rest)[:4], key=lambda i: abs(dx[i])))
    np.testing.assert_allclose(scene.dx, dx[near])
    np.testing.assert_allclose(scene.dy + scene.lat, traffic.lane[near] * LANE)
    np.testing.assert_allclose(scene.others_speed, traffic.speed[near])
    np.testing.assert_array_equal(scene.lanes(LANE), traffic.lane[near])


# ----------------------------------------------------------------------------- bad input


def _paper_with(change) -> dict:
    data = copy.deepcopy(scenarios.paper_scenario())
    change(data)
    return data


BAD_CONFIGS = [
    ({"colour": "red"}, r"config\.colour: unknown config key"),
    (
        {"scenario": _paper_with(lambda d: d["vehicles"][1].update(lane="middle"))},
        r"config\.scenario\.vehicles\[1\]\.lane",
    ),
    ({"d_safe": -1.0}, r"config\.d_safe: must be >= 0"),
    ({"d_safe": "far"}, r"config\.d_safe: expected a finite number"),
    ({"d_safe": math.nan}, r"config\.d_safe"),
    ({"mpc": {"horizon": 0}}, r"mpc\.horizon"),
    ({"mpc": {"horizon": -2}}, r"mpc\.horizon"),
    ({"mpc": {"weight_lat": math.nan}}, r"mpc\.weight_lat"),
    ({"mpc": {"colour": 1}}, r"mpc\.colour"),
    ({"duration": 0.0}, r"config\.duration: must be > 0"),
    ({"duration": -5}, r"config\.duration: must be > 0"),
    ({"scenario": _paper_with(lambda d: d.update(duration=0))}, r"config\.scenario\.duration: must be > 0"),
    (
        {"scenario": _paper_with(lambda d: d["vehicles"][2]["speed"][3].__setitem__(0, 1.0))},
        r"config\.scenario\.vehicles\[2\]\.speed\[3\]\[0\]: profile times must be strictly increasing",
    ),
    (
        {"scenario": _paper_with(lambda d: d["vehicles"][0].update(speed=-3.0))},
        r"config\.scenario\.vehicles\[0\]\.speed",
    ),
    (
        {"scenario": _paper_with(lambda d: d["ego"].update(x=math.nan))},
        r"config\.scenario\.ego\.x: expected a finite",
    ),
    ({"lane_width": math.nan}, r"config\.lane_width"),
    ({"costs": {"c2": math.nan}}, r"costs\.c2"),
    ({"scaling": math.nan}, r"config\.scaling"),
    ({"centering_position": [0.3, math.nan]}, r"config\.centering_position"),
    ({"collision_reward": math.inf}, r"config\.collision_reward"),
    (
        {"scenario": _paper_with(lambda d: d["vehicles"][1].update(x=d["vehicles"][2]["x"] + 2.0))},
        r"config\.scenario\.vehicles\[2\]\.x: overlaps config\.scenario\.vehicles\[1\]",
    ),
    ({"scenario": "highway"}, r"config\.scenario: unknown scenario 'highway'"),
    ({"traffic_settings": "dense-calm-parked"}, r"config\.traffic_settings: unknown traffic setting"),
    ({"adversarial_kinds": "swerve"}, r"config\.adversarial_kinds: unknown adversarial kind 'swerve'"),
    (
        {"adversarial_kinds": ["closing-gap", 3]},
        r"config\.adversarial_kinds\[1\]: unknown adversarial kind 3",
    ),
    ({"adversarial_kinds": []}, r"config\.adversarial_kinds: expected a kind or a non-empty list"),
    (
        {"traffic_settings": ["dense-calm-slow", "x"]},
        r"config\.traffic_settings\[1\]: unknown traffic setting",
    ),
    (
        {"scenario": "/nonexistent/scenario.json"},
        r"scenario: file '/nonexistent/scenario\.json' does not exist",
    ),
    ({"low_level": "pid"}, r"config\.low_level"),
    ({"vehicles_count": 0}, r"config\.vehicles_count"),
    ({"policy_frequency": 3.0}, r"config\.policy_frequency"),
    ({"mpc": {"dt": 0.05}}, r"config\.mpc\.dt: the MPC plans on the simulation step"),
    ({"simulation_frequency": 20, "policy_frequency": 4, "mpc": {"dt": 0.1}}, r"config\.mpc\.dt"),
    ({"vehicles_count": 2.0}, r"config\.vehicles_count"),
]


@pytest.mark.parametrize("config, message", BAD_CONFIGS)
def test_bad_config_raises_naming_the_path(config, message):
    with pytest.raises(ValueError, match=message):
        gym.make(hmdp_gym.ENV_ID, config=config)


def test_bad_input_at_reset_and_malformed_json(tmp_path):
    env = make("paper")
    with pytest.raises(ValueError, match=r"config\.d_safe"):
        env.reset(options={"config": {"d_safe": -1.0}})
    assert env.unwrapped.config["d_safe"] == 15.0, "a rejected config leaves the old one"
    broken = tmp_path / "broken.json"
    broken.write_text("{not json")
    with pytest.raises(ValueError, match="not valid JSON"):
        make(str(broken))
    with pytest.raises(ValueError, match="render_mode"), warnings.catch_warnings():
        warnings.simplefilter("ignore")  # gymnasium's own warning about the unknown render mode
        gym.make(hmdp_gym.ENV_ID, render_mode="video")


def test_config_is_applied():
    env = make(EMPTY, low_level="ideal", lane_width=3.5, t_qlc=3.0, de=-2.0, policy_frequency=10)
    env.reset(seed=0)
    for _ in range(30):
        _, _, _, _, info = env.step(int(Mode.QLC))
    assert info["ego"]["y"] == pytest.approx(3.5) and info["action_mask"][Mode.CRUISE]
    env.reset(seed=0)
    _, _, _, _, info = env.step(int(Mode.BRAKING))
    assert info["ego"]["speed"] == pytest.approx(25.0 - 0.2)
