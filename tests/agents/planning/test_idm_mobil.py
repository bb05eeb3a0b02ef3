"""idm-mobil: its IDM and MOBIL are highway-env's own, on the same inputs, decided from the observation."""

from __future__ import annotations

import numpy as np
import pytest
from highway_env.road.lane import StraightLane
from highway_env.road.road import Road, RoadNetwork
from highway_env.vehicle.behavior import IDMVehicle
from hypothesis import given, settings
from hypothesis import strategies as st

from agents import make_agent
from agents.evaluation.rollout import run_episode
from agents.planning.idm_mobil import Car, IDMParameters, idm_acceleration, mobil, neighbours
from hmdp_gym import observation
from hmdp_gym.hmdp import Mode

LANE_WIDTH = 3.8  # [m]
K = 8


def _road(ego, others) -> tuple[Road, IDMVehicle, list[IDMVehicle]]:
    """A highway-env road of two straight lanes (no speed limit) with IDMVehicles where the scene
    has them: ``ego`` (x, speed, desired) in lane 0, ``others`` rows (x, lane, speed); each other
    vehicle's desired speed is its speed."""
    network = RoadNetwork()
    for lane in (0, 1):
        network.add_lane(
            "a",
            "b",
            StraightLane(
                [-1e4, lane * LANE_WIDTH], [1e4, lane * LANE_WIDTH], width=LANE_WIDTH, speed_limit=None
            ),
        )
    road = Road(network)
    x, speed, desired = ego
    me = IDMVehicle(road, [x, 0.0], speed=speed, target_speed=desired)
    vehicles = [
        IDMVehicle(road, [ox, lane * LANE_WIDTH], speed=ov, target_speed=ov) for ox, lane, ov in others
    ]
    road.vehicles = [me, *vehicles]
    return road, me, vehicles


def _scene(ego, others):
    """The decoded observation of that scene, as the env encodes it (every vehicle 5 m long)."""
    x, speed, _ = ego
    table = np.array([[ox, lane * LANE_WIDTH, ov, 0.0] for ox, lane, ov in others]).reshape(-1, 4)
    obs = observation.encode(
        np.array([x, 0.0, 0.0, speed]),
        Mode.CRUISE,
        (0.0, 0.0, 0.0),
        0,
        0.0,
        table,
        np.full(len(others), 5.0),
        K,
        200.0,
    )
    return observation.decode(obs)


vehicle = st.tuples(st.floats(-120, 120).filter(lambda v: abs(v) > 5.5), st.integers(0, 1), st.floats(0, 40))
scenes = st.tuples(
    st.tuples(st.just(0.0), st.floats(1, 40), st.floats(5, 40)),
    st.lists(vehicle, max_size=6, unique_by=lambda v: round(v[0], 3)),
)


@settings(max_examples=300, deadline=None)
@given(scene=scenes)
def test_idm_and_mobil_equal_highway_envs_on_the_same_scene(scene):
    ego, others = scene
    road, me, _ = _road(ego, others)
    decoded = _scene(ego, others)
    p = IDMParameters()
    own, target = neighbours(decoded, 0, LANE_WIDTH), neighbours(decoded, 1, LANE_WIDTH)
    front, _ = road.neighbour_vehicles(me, me.lane_index)
    mine = Car(0.0, ego[1], ego[2])
    assert idm_acceleration(p, mine, own.ahead) == pytest.approx(
        me.acceleration(me, front), rel=1e-12, abs=1e-9
    )
    change, _, _ = mobil(p, mine, own, target)
    assert change == me.mobil(("a", "b", 1))


def test_the_parameters_are_highway_envs():
    p = IDMParameters()
    assert (p.comfort_acc_max, p.comfort_acc_min, p.distance_wanted, p.time_wanted, p.delta) == (
        IDMVehicle.COMFORT_ACC_MAX,
        IDMVehicle.COMFORT_ACC_MIN,
        IDMVehicle.DISTANCE_WANTED,
        IDMVehicle.TIME_WANTED,
        IDMVehicle.DELTA,
    )
    assert (p.politeness, p.min_acc_gain, p.max_braking_imposed) == (
        IDMVehicle.POLITENESS,
        IDMVehicle.LANE_CHANGE_MIN_ACC_GAIN,
        IDMVehicle.LANE_CHANGE_MAX_BRAKING_IMPOSED,
    )


def test_a_longer_vehicle_counts_with_its_bumper_gap():
    """A 15 m truck whose centre is 20 m ahead leaves the bumper gap of a 5 m car 15 m ahead."""
    truck = observation.decode(observation.encode(np.array([0.0, 0.0, 0.0, 20.0]), Mode.CRUISE, (0.0, 0.0, 0.0), 0, 0.0,
                                                  np.array([[20.0, 0.0, 10.0, 0.0]]), np.array([15.0]), K, 200.0))  # fmt: skip
    car = observation.decode(observation.encode(np.array([0.0, 0.0, 0.0, 20.0]), Mode.CRUISE, (0.0, 0.0, 0.0), 0, 0.0,
                                                np.array([[15.0, 0.0, 10.0, 0.0]]), np.array([5.0]), K, 200.0))  # fmt: skip
    assert neighbours(truck, 0, LANE_WIDTH).ahead == neighbours(car, 0, LANE_WIDTH).ahead


@pytest.mark.parametrize(
    "acceleration, mode",
    [
        (-3.0, Mode.BRAKING),
        (-2.0, Mode.BRAKING),
        (-1.9, Mode.CRUISE),
        (1.9, Mode.CRUISE),
        (2.0, Mode.ACCELERATION),
    ],
)
def test_the_idm_acceleration_picks_the_mode_of_the_nearest_acceleration(acceleration, mode, env):
    agent = make_agent("idm-mobil", env)
    assert agent._speed_mode(acceleration) == mode  # de = -4, ac = +4: the midpoints are -2 and +2


def test_an_episode_changes_lanes_by_mobil_and_never_abandons(make_env):
    """Behind a stopped car: MOBIL initiates once it is safe for the new follower and gains enough,
    and the change goes to its end (no Return)."""
    env = make_env({"scenario": "random", "traffic_settings": ["sparse-calm-stopped"]})
    episode = run_episode(env, make_agent("idm-mobil", env), seed=0)
    modes = [step.info["mode"] for step in episode.steps]
    first = modes.index("QLC")
    chose = episode.steps[first].diagnostics
    assert chose["mobil"] is True and chose["mobil_gain"] >= 0.2 and chose["braking_imposed"] <= 2.0
    assert all(step.diagnostics["mobil"] is False for step in episode.steps[:first])
    assert "Return" not in modes and episode.metrics["success"] and not episode.metrics["collision"]
