"""The five modes as the low levels execute them: the ideal low level's closed forms and the
MPC's tracking of the same references."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

import hmdp_gym
from hmdp_gym.hmdp import Mode

LANE = 3.8  # lane width [m]
T_QLC = 2.4  # full lane change [s]
EMPTY = {"ego": {"lane": "right", "x": 0.0, "speed": 25.0}, "vehicles": [], "duration": 8.0}


def make(scenario, **config) -> gym.Env:
    return gym.make(hmdp_gym.ENV_ID, config={"scenario": scenario, **config})


def quintic(s):
    """10s³ - 15s⁴ + 6s⁵ on [0, 1], paper eq. (yupdate), written here independently of ego.py."""
    s = np.clip(s, 0.0, 1.0)
    return 10.0 * s**3 - 15.0 * s**4 + 6.0 * s**5


def _drive(scenario, plan, low_level="ideal", **config):
    """Run ``plan`` (a mode per 0.1 s step); return arrays of time, x, lat, speed and the infos."""
    env = make(scenario, low_level=low_level, policy_frequency=10, after_goal="agent", **config)
    _, info = env.reset(seed=0)
    record = [(0.0, info["ego"]["x"], info["ego"]["y"], info["ego"]["speed"])]
    infos = [info]
    for mode in plan:
        _, _, terminated, truncated, info = env.step(int(mode))
        record.append((info["time"], info["ego"]["x"], info["ego"]["y"], info["ego"]["speed"]))
        infos.append(info)
        assert not terminated
        if truncated:
            break
    return (*np.array(record).T, infos)


def test_ideal_braking_is_the_closed_form():
    t, x, lat, v, _ = _drive(EMPTY, [Mode.BRAKING] * 75)
    stop = 25.0 / 4.0
    tm = np.minimum(t, stop)
    np.testing.assert_allclose(v, np.maximum(25.0 - 4.0 * t, 0.0), atol=1e-9)
    np.testing.assert_allclose(x, 25.0 * tm - 2.0 * tm**2, atol=1e-9)
    np.testing.assert_array_equal(lat, 0.0)


def test_ideal_acceleration_is_the_closed_form_up_to_the_speed_cap():
    t, x, _, v, _ = _drive(EMPTY, [Mode.ACCELERATION] * 70)
    np.testing.assert_allclose(v, np.minimum(25.0 + 4.0 * t, 45.0), atol=1e-9)
    early = t <= 5.0
    np.testing.assert_allclose(x[early], 25.0 * t[early] + 2.0 * t[early] ** 2, atol=1e-9)


def test_ideal_qlc_follows_the_quintic():
    t, x, lat, v, infos = _drive(EMPTY, [Mode.QLC] * 35)
    np.testing.assert_allclose(lat, LANE * quintic(t / T_QLC), atol=1e-6)
    np.testing.assert_allclose(v, 25.0, atol=1e-12)
    np.testing.assert_allclose(x, 25.0 * t, atol=1e-9)
    assert [i["ego"]["lane"] for i in infos][-1] == 1


def test_ideal_return_midway_follows_a_quintic_from_where_it_began():
    t, _, lat, _, infos = _drive(EMPTY, [Mode.QLC] * 8 + [Mode.RETURN] * 20)
    y0 = LANE * quintic(0.8 / T_QLC)
    duration = T_QLC * y0 / LANE  # shorter than a full change: only y0 to undo
    expected = np.where(t <= 0.8, LANE * quintic(t / T_QLC), y0 * (1.0 - quintic((t - 0.8) / duration)))
    np.testing.assert_allclose(lat, expected, atol=1e-6)
    for ti, info in zip(t, infos, strict=True):
        if info["mode"] == "Return":
            assert info["action_mask"][Mode.CRUISE] == (ti >= 0.8 + duration - 1e-9)


MPC_RMS = 0.15  # lateral tracking error of a full QLC [m]
MPC_OVERSHOOT = 0.2  # beyond the target lane centre [m]
MPC_SPEED = 0.5  # speed error [m/s]


def test_mpc_tracks_a_full_qlc():
    t, _, lat, v, _ = _drive(EMPTY, [Mode.QLC] * 40, low_level="mpc")
    error = lat - LANE * quintic(t / T_QLC)
    assert math.sqrt(np.mean(error**2)) < MPC_RMS
    assert lat.max() <= LANE + MPC_OVERSHOOT
    assert np.abs(v - 25.0).max() < MPC_SPEED
    assert abs(lat[-1] - LANE) < 0.05, "settled on the target lane centre"


def test_the_mpc_step_follows_the_simulation_frequency():
    config = {"simulation_frequency": 20, "policy_frequency": 20, "after_goal": "agent"}
    env = make(EMPTY, low_level="mpc", **config)
    assert env.unwrapped.config["mpc"]["dt"] == 0.05
    env.reset(seed=0)
    times, lats = [], []
    for _ in range(70):
        _, _, _, _, info = env.step(int(Mode.QLC))
        times.append(info["time"])
        lats.append(info["ego"]["y"])
    error = np.array(lats) - LANE * quintic(np.array(times) / T_QLC)
    assert math.sqrt(np.mean(error**2)) < MPC_RMS and max(lats) <= LANE + MPC_OVERSHOOT


@pytest.mark.parametrize("mode", [Mode.BRAKING, Mode.ACCELERATION])
def test_mpc_tracks_the_mode_speed(mode):
    t, _, lat, v, _ = _drive(EMPTY, [mode] * 40, low_level="mpc")
    expected = np.maximum(25.0 - 4.0 * t, 0.0) if mode == Mode.BRAKING else np.minimum(25.0 + 4.0 * t, 45.0)
    assert np.abs(v - expected).max() < MPC_SPEED
    assert np.abs(lat).max() < 0.05


# ----------------------------------------------------------------------------- reward, termination
