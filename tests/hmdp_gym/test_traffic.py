"""Surrounding traffic: "profile" vehicles follow their profile exactly, "idm" vehicles keep their
lane, follow their leader and brake for a cut-in."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import hmdp_gym
from hmdp_gym import traffic_kernels as kernels
from hmdp_gym.hmdp import Mode
from hmdp_gym.idm import JAM_DISTANCE
from hmdp_gym.scenarios.schema import parse_scenario
from hmdp_gym.traffic import EgoPose, Traffic

DT = 0.1
LENGTH = 5.0


def _traffic(vehicles: list[dict]) -> Traffic:
    return Traffic(parse_scenario({"ego": {"x": -1000.0, "speed": 0.0}, "vehicles": vehicles}))


def _trapezoid_distance(times, speeds, t):
    """∫_0^t of the piecewise-linear profile, written independently of SpeedProfile.distance."""
    grid = np.linspace(0.0, t, 20001)
    return float(np.trapezoid(np.interp(grid, times, speeds), grid))


def test_profile_vehicles_follow_their_profile_exactly_and_react_to_nothing():
    surge = [[0.0, 22.0], [0.4, 22.0], [1.2, 30.0], [2.0, 22.0]]
    traffic = _traffic(
        [
            {"lane": "left", "x": -26.0, "speed": surge, "behavior": "profile"},
            {"lane": "left", "x": -16.0, "speed": 0.0, "behavior": "profile"},  # stopped right ahead of it
            {"lane": "right", "x": 10.0, "speed": 30.0, "behavior": "profile"},
        ]
    )
    times, speeds = zip(*surge, strict=True)
    for k in range(1, 41):
        # The ego sits in both lanes just ahead of everybody: a profile vehicle ignores it.
        traffic.step(DT, ego=EgoPose(-10.0, 1.9, 0.0, -1))
        traffic.mark_same_lane_collisions()
        t = k * DT
        assert traffic.speed[0] == pytest.approx(np.interp(t, times, speeds), abs=1e-12)
        assert traffic.x[0] == pytest.approx(-26.0 + _trapezoid_distance(times, speeds, t), abs=1e-6)
        assert traffic.x[1] == -16.0 and traffic.speed[1] == 0.0
        assert traffic.x[2] == pytest.approx(10.0 + 30.0 * t, abs=1e-9)
    assert traffic.crashed[0] and traffic.crashed[1], "it drove through the stopped vehicle: a crash"


def test_profile_vehicles_in_the_env_follow_their_profile():
    env = gym.make(hmdp_gym.ENV_ID, config={"scenario": "paper", "low_level": "ideal"})
    env.reset(seed=0)
    traffic = env.unwrapped.world.traffic
    specs = env.unwrapped.scenario.vehicles
    for action in [Mode.QLC] * 3 + [Mode.RETURN] * 2 + [Mode.QLC] * 6:
        _, _, terminated, truncated, info = env.step(int(action))
        t = info["time"]
        for i, spec in enumerate(specs):
            assert spec.behavior == "profile"
            times, speeds = spec.profile.times, spec.profile.speeds
            assert traffic.speed[i] == pytest.approx(np.interp(t, times, speeds), abs=1e-12)
            assert traffic.x[i] == pytest.approx(spec.x + _trapezoid_distance(times, speeds, t), abs=1e-6)
        if terminated or truncated:
            break


def test_sensed_acceleration_looks_back():
    traffic = _traffic(
        [
            {
                "lane": "left",
                "x": 0.0,
                "speed": [[0.0, 20.0], [1.0, 20.0], [2.0, 30.0]],
                "behavior": "profile",
            },
            {"lane": "right", "x": 0.0, "speed": [[0.0, 20.0], [1.0, 30.0]], "behavior": "profile"},
        ]
    )
    np.testing.assert_array_equal(traffic.sensed_acceleration, [0.0, 10.0])  # the acceleration at t = 0
    sensed = []
    for _ in range(25):
        traffic.step(DT)
        sensed.append(traffic.sensed_acceleration.copy())
    sensed = np.array(sensed)
    # Step k ends at t = (k + 1) dt and measures the speed change over the step just done.
    assert sensed[9, 0] == pytest.approx(0.0, abs=1e-9), "at t = 1.0 s the ramp has not started yet"
    assert sensed[10, 0] == pytest.approx(10.0)
    assert sensed[19, 0] == pytest.approx(10.0) and sensed[20, 0] == pytest.approx(0.0, abs=1e-9)
    assert sensed[9, 1] == pytest.approx(10.0) and sensed[10, 1] == pytest.approx(0.0, abs=1e-9)


def test_idm_stops_behind_a_stopped_vehicle_without_touching_it():
    traffic = _traffic(
        [
            {"lane": "right", "x": 150.0, "speed": 0.0, "behavior": "profile"},
            {"lane": "right", "x": 0.0, "speed": 25.0},
            {"lane": "right", "x": -40.0, "speed": 25.0},
        ]
    )
    gaps = []
    for _ in range(400):
        traffic.step(DT)
        traffic.mark_same_lane_collisions()
        gaps.append([traffic.x[0] - traffic.x[1] - LENGTH, traffic.x[1] - traffic.x[2] - LENGTH])
    gaps = np.array(gaps)
    assert gaps.min() > 0.0 and not traffic.crashed.any()
    assert traffic.speed[1] < 0.05 and traffic.speed[2] < 0.05
    assert gaps[-1] == pytest.approx([JAM_DISTANCE, JAM_DISTANCE], abs=1.0)
    np.testing.assert_array_equal(traffic.lane, [0, 0, 0])


def test_idm_tracks_its_desired_speed_profile_within_its_acceleration_bound():
    traffic = _traffic(
        [{"lane": "left", "x": 0.0, "speed": [[0.0, 20.0], [1.0, 30.0]], "max_acceleration": 2.0}]
    )
    speeds = [traffic.speed[0]]
    for _ in range(300):
        traffic.step(DT)
        speeds.append(traffic.speed[0])
    rates = np.diff(speeds) / DT
    assert np.all(rates >= -1e-9) and np.all(rates <= 2.0 + 1e-9)
    assert max(speeds) <= 30.0 + 1e-9 and speeds[-1] == pytest.approx(30.0, abs=0.05)


@settings(max_examples=80, deadline=None)
@given(
    st.lists(
        st.tuples(st.integers(0, 1), st.integers(-40, 40)), min_size=0, max_size=8, unique_by=lambda v: v[1]
    ),
    st.integers(-40, 40).map(lambda k: k * 10.0 + 5.0),
    st.tuples(st.booleans(), st.booleans()),
)
def test_leader_gaps_match_a_brute_force_search(cars, ego_x, occupied):
    vehicles = [
        {"lane": ("right", "left")[lane], "x": k * 10.0, "speed": float(abs(k) % 30)} for lane, k in cars
    ]
    traffic = Traffic(parse_scenario({"ego": {"x": 1e5, "speed": 0.0}, "vehicles": vehicles}))
    kernels.occupy(traffic.bodies, traffic.road, traffic.slots)
    ego_y = {(True, False): 0.0, (False, True): 3.8, (True, True): 1.9, (False, False): 0.0}[occupied]
    ego = kernels.Ego(any(occupied), ego_x, ego_y, 33.0, 2.5, 1.25, kernels.NO_LANE)
    found = [
        kernels.leader_in_lane(i, lane, traffic.bodies, traffic.slots, ego, traffic.road)
        for i, (lane, _) in enumerate(cars)
    ]
    gap, lead_speed = [f[1] for f in found], [f[2] for f in found]
    for i, (lane, k) in enumerate(cars):
        x = k * 10.0
        ahead = [(xj * 10.0, abs(xj) % 30) for lj, xj in cars if lj == lane and xj * 10.0 > x]
        if occupied[lane] and ego_x > x:
            ahead.append((ego_x, 33.0))
        if not ahead:
            assert gap[i] == np.inf
        else:
            x_lead, v_lead = min(ahead)
            assert gap[i] == x_lead - x - LENGTH and lead_speed[i] == v_lead


def test_same_lane_overlaps_crash_and_crashed_idm_vehicles_stop():
    traffic = _traffic(
        [
            {"lane": "right", "x": 0.0, "speed": 20.0},
            {"lane": "right", "x": 6.0, "speed": 0.0, "behavior": "profile"},
            {"lane": "left", "x": 3.0, "speed": 20.0},
        ]
    )
    while not traffic.crashed[0] and traffic.time < 2.0:
        traffic.x[0] += 1.0  # shove it into its leader (IDM alone would not)
        traffic.step(DT)
        traffic.mark_same_lane_collisions()
    np.testing.assert_array_equal(traffic.crashed, [True, True, False])
    traffic.step(DT)
    assert traffic.speed[0] == 0.0 and traffic.speed[2] > 0.0


def _cut_in_run(cut_in: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """An IDM vehicle 20 m behind the ego in the target lane; the ego changes lane or not.

    One env step per low-level step (policy_frequency = simulation_frequency) for a fine record.
    :return: times [s], the ego's lat [m] at the start of each step, the IDM's acceleration [m/s²]
    """
    scenario = {
        "ego": {"lane": "right", "x": 0.0, "speed": 25.0},
        "vehicles": [{"name": "Ob", "lane": "left", "x": -25.0, "speed": 25.0}],
        "duration": 4.0,
    }
    env = gym.make(
        hmdp_gym.ENV_ID,
        config={
            "scenario": scenario,
            "low_level": "ideal",
            "policy_frequency": 10,
            "after_goal": "agent",
        },
    )
    env.reset(seed=0)
    unwrapped = env.unwrapped
    times, lats, accs, lanes = [], [], [], []
    for _ in range(30):
        lats.append(unwrapped.world.ego.state[1])
        _, _, terminated, truncated, info = env.step(int(Mode.QLC if cut_in else Mode.CRUISE))
        times.append(info["time"])
        accs.append(unwrapped.world.traffic.sensed_acceleration[0])
        lanes.append(unwrapped.world.traffic.lane[0])
        assert not info["crashed"]
    assert set(lanes) == {1}
    return np.array(times), np.array(lats), np.array(accs)


def test_idm_vehicle_brakes_for_a_cut_in_and_only_then():
    _, _, calm = _cut_in_run(cut_in=False)
    np.testing.assert_allclose(calm, 0.0, atol=1e-9)  # at its desired speed, nothing ahead in its lane
    times, lats, accs = _cut_in_run(cut_in=True)
    half_body, line = 2.5 / 2, 3.8 / 2
    overlapping = lats + half_body > line  # the ego's body over the lane line at the step's start
    first = int(np.argmax(overlapping))
    assert overlapping.any() and first > 0
    np.testing.assert_allclose(accs[:first], 0.0, atol=1e-9)
    assert accs[first] < -0.5, "it brakes from the first step the ego overlaps its lane"
    assert accs[first : first + 5].max() < -0.5 and accs.min() <= -5.0
