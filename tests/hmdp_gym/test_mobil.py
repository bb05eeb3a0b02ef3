"""MOBIL's criterion against highway-env's own ``IDMVehicle.mobil`` on the same scenes."""

from __future__ import annotations

import numpy as np
import pytest
from highway_env.road.lane import StraightLane
from highway_env.road.road import Road, RoadNetwork
from highway_env.vehicle.behavior import IDMVehicle

from hmdp_gym.mobil import mobil_accepts

WIDTH = 4.0  # highway-env's default lane width [m]


def straight_road(lanes: int) -> Road:
    network = RoadNetwork()
    for k in range(lanes):
        network.add_lane("a", "b", StraightLane([0.0, k * WIDTH], [1000.0, k * WIDTH], width=WIDTH))
    return Road(network=network, np_random=np.random.default_rng(0))


def criterion_inputs(me: IDMVehicle, lane_index) -> tuple[float, ...]:
    """The six IDM accelerations ``IDMVehicle.mobil`` weighs, computed with highway-env's IDM."""
    road = me.road
    new_ahead, new_behind = road.neighbour_vehicles(me, lane_index)
    old_ahead, old_behind = road.neighbour_vehicles(me)
    a = me.acceleration
    return (
        a(ego_vehicle=me, front_vehicle=old_ahead),
        a(ego_vehicle=me, front_vehicle=new_ahead),
        a(ego_vehicle=new_behind, front_vehicle=new_ahead),
        a(ego_vehicle=new_behind, front_vehicle=me),
        a(ego_vehicle=old_behind, front_vehicle=me),
        a(ego_vehicle=old_behind, front_vehicle=old_ahead),
    )


@pytest.mark.parametrize("politeness", [0.0, 0.5])
def test_the_criterion_is_highway_envs(politeness):
    rng = np.random.default_rng(0)
    decisions = []
    for _ in range(400):
        road = straight_road(3)
        vehicles = []
        for lane in range(3):
            for x in np.sort(rng.uniform(100.0, 300.0, size=int(rng.integers(0, 4)))):
                vehicles.append(IDMVehicle(road, road.network.get_lane(("a", "b", lane)).position(x, 0.0),
                                           speed=float(rng.uniform(5.0, 35.0)), target_speed=float(rng.uniform(20.0, 35.0))))  # fmt: skip
        me = IDMVehicle(road, road.network.get_lane(("a", "b", 1)).position(float(rng.uniform(150.0, 250.0)), 0.0),
                        speed=float(rng.uniform(5.0, 35.0)), target_speed=float(rng.uniform(20.0, 35.0)))  # fmt: skip
        vehicles = [
            v for v in vehicles if abs(v.position[0] - me.position[0]) > 6.0 or v.lane_index != me.lane_index
        ]
        road.vehicles = [*vehicles, me]
        me.POLITENESS = politeness
        for target in (("a", "b", 0), ("a", "b", 2)):
            expected = me.mobil(target)
            got = mobil_accepts(*criterion_inputs(me, target), politeness, me.LANE_CHANGE_MIN_ACC_GAIN,
                                me.LANE_CHANGE_MAX_BRAKING_IMPOSED)  # fmt: skip
            assert got == expected
            decisions.append(expected)
    assert 0.1 < np.mean(decisions) < 0.9  # both answers are exercised
