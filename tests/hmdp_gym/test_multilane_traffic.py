"""Multi-lane traffic: MOBIL decisions against highway-env's, the scripted lateral path, and the
leaders and collisions of a vehicle changing lanes."""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
import pytest
from highway_env.road.lane import StraightLane
from highway_env.road.road import Road, RoadNetwork
from highway_env.vehicle.behavior import IDMVehicle

from hmdp_gym import lane_changes
from hmdp_gym import traffic_kernels as kernels
from hmdp_gym.constants import IDM_MAX_ACCELERATION, LANE_WIDTH, VEHICLE_LENGTH, VEHICLE_WIDTH
from hmdp_gym.idm import BRAKE_LIMIT, COMFORT_DECELERATION, JAM_DISTANCE, TIME_HEADWAY, idm_acceleration
from hmdp_gym.scenarios.schema import parse_scenario
from hmdp_gym.scenarios.vehicle_schema import MOBIL_DEFAULTS
from hmdp_gym.traffic import Traffic

DT = 0.1
W = LANE_WIDTH
LANES = 3
GAIN = MOBIL_DEFAULTS["lane_change_gain"]
MAX_BRAKING = MOBIL_DEFAULTS["lane_change_max_braking"]
EPS = 1e-6
"""How far below / above a threshold a case sits [m/s²]: far above the two IDMs' rounding."""


class Car(NamedTuple):
    lane: int  # ours: 0 the rightmost
    x: float  # centre [m]
    speed: float  # [m/s]
    desired: float  # IDM desired speed [m/s]


def highway_lane(lane: int) -> int:
    """Our lane (0 the rightmost) as highway-env numbers it (0 the leftmost), and back."""
    return LANES - 1 - lane


class BumperIDM(IDMVehicle):
    """highway-env's IDM with the traffic's gap convention: bumper gaps and s0 = JAM_DISTANCE
    (highway-env's DISTANCE_WANTED is 5 m + a car's length, between centres); the rest is its own."""

    DISTANCE_WANTED = JAM_DISTANCE
    COMFORT_ACC_MAX = IDM_MAX_ACCELERATION
    COMFORT_ACC_MIN = -COMFORT_DECELERATION
    TIME_WANTED = TIME_HEADWAY

    def lane_distance_to(self, vehicle, lane=None) -> float:
        return super().lane_distance_to(vehicle, lane) - 0.5 * (self.LENGTH + vehicle.LENGTH)


def test_the_mobil_defaults_and_idm_parameters_are_highway_envs():
    assert (GAIN, MAX_BRAKING, MOBIL_DEFAULTS["politeness"]) == (
        IDMVehicle.LANE_CHANGE_MIN_ACC_GAIN,
        IDMVehicle.LANE_CHANGE_MAX_BRAKING_IMPOSED,
        IDMVehicle.POLITENESS,
    )
    assert (IDM_MAX_ACCELERATION, -COMFORT_DECELERATION, TIME_HEADWAY) == (
        IDMVehicle.COMFORT_ACC_MAX,
        IDMVehicle.COMFORT_ACC_MIN,
        IDMVehicle.TIME_WANTED,
    )
    assert JAM_DISTANCE + VEHICLE_LENGTH == IDMVehicle.DISTANCE_WANTED  # the same gap, bumper vs centre


def highway_scene(cars: list[Car], politeness: float) -> list[BumperIDM]:
    """The cars on highway-env's straight road of LANES lanes; car 0 is the MOBIL driver."""
    network = RoadNetwork()
    for h in range(LANES):
        network.add_lane("a", "b", StraightLane([-1000.0, h * W], [5000.0, h * W], width=W, speed_limit=None))
    road = Road(network=network, np_random=np.random.default_rng(0))
    vehicles = [
        BumperIDM(road, np.array([c.x, highway_lane(c.lane) * W]), speed=c.speed, target_speed=c.desired)
        for c in cars
    ]
    road.vehicles = vehicles
    vehicles[0].POLITENESS = politeness
    vehicles[0].LANE_CHANGE_MIN_ACC_GAIN = GAIN
    vehicles[0].LANE_CHANGE_MAX_BRAKING_IMPOSED = MAX_BRAKING
    return vehicles


def highway_terms(cars: list[Car], politeness: float, lane: int) -> tuple[float, float]:
    """highway-env's MOBIL terms for car 0 and our ``lane``: (the total gain ``IDMVehicle.mobil``
    compares with the threshold, the new follower's acceleration behind car 0)."""
    me = highway_scene(cars, politeness)[0]
    road, a = me.road, me.acceleration
    new_ahead, new_behind = road.neighbour_vehicles(me, ("a", "b", highway_lane(lane)))
    old_ahead, old_behind = road.neighbour_vehicles(me)
    new_after = a(ego_vehicle=new_behind, front_vehicle=me)
    followers = (
        new_after
        - a(ego_vehicle=new_behind, front_vehicle=new_ahead)
        + a(ego_vehicle=old_behind, front_vehicle=old_ahead)
        - a(ego_vehicle=old_behind, front_vehicle=me)
    )
    own = a(ego_vehicle=me, front_vehicle=new_ahead) - a(ego_vehicle=me, front_vehicle=old_ahead)
    return own + politeness * followers, new_after


def highway_decision(cars: list[Car], politeness: float) -> int | None:
    """The lane (ours) highway-env's ``change_lane_policy`` sends car 0 to, or None."""
    me = highway_scene(cars, politeness)[0]
    me.timer = me.LANE_CHANGE_DELAY + DT  # a decision is due
    before = me.target_lane_index
    me.change_lane_policy()
    return None if me.target_lane_index == before else highway_lane(me.target_lane_index[2])


def our_decision(cars: list[Car], politeness: float) -> int | None:
    """The lane our traffic's MOBIL (``lane_changes.mobil_choice``) sends car 0 to, or None; a
    step of the traffic with the decision due begins that very change."""
    vehicles = [
        {"lane": c.lane, "x": c.x, "speed": c.desired, "behavior": "mobil" if k == 0 else "idm"}
        for k, c in enumerate(cars)
    ]
    vehicles[0].update(politeness=politeness, lane_change_gain=GAIN, lane_change_max_braking=MAX_BRAKING)
    data = {"lanes_count": LANES, "ego": {"x": -1e4, "speed": 0.0}, "vehicles": vehicles}
    traffic = Traffic(parse_scenario(data))
    traffic.speed[:] = [c.speed for c in cars]  # speeds apart from the desired ones
    kernels.occupy(traffic.bodies, traffic.road, traffic.slots)
    nobody = kernels.Ego(False, 0.0, 0.0, 0.0, 0.5 * VEHICLE_LENGTH, 0.5 * VEHICLE_WIDTH, kernels.NO_LANE)
    drivers = lane_changes.Drivers(traffic.target_speed, traffic.max_acceleration)
    lane = lane_changes.mobil_choice(
        0, traffic.mobil, drivers, traffic.bodies, traffic.slots, nobody, traffic.road
    )
    traffic._mobil_timer[:] = lane_changes.DECISION_PERIOD  # due at the next step
    traffic.step(DT)
    assert traffic.manoeuvres.target_lane[0] == lane
    return None if lane == kernels.NO_LANE else int(lane)


def solve(f, lo: float, hi: float, target: float) -> float:
    """x in [lo, hi] with f(x) = target, f monotone, by bisection."""
    f_lo = f(lo) - target
    assert f_lo * (f(hi) - target) < 0.0, "the bracket holds no solution"
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if mid in (lo, hi):
            break
        if (f(mid) - target) * f_lo > 0.0:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


def _blocker(side: int) -> Car:
    """A slow car just ahead in the lane on the other side of the middle lane: no gain there."""
    return Car(2 - side, 12.0, 10.0, 10.0)


def gain_cars(side: int, target_leader_x: float) -> list[Car]:
    """The middle lane's driver behind a leader at its speed; the ``side`` lane's leader at x."""
    return [
        Car(1, 0.0, 20.0, 30.0),
        Car(1, 40.0, 20.0, 20.0),
        Car(side, target_leader_x, 20.0, 20.0),
        _blocker(side),
    ]


def braking_cars(side: int, follower_x: float) -> list[Car]:
    """A large gain into the free ``side`` lane, whose follower at x is faster than the driver."""
    return [
        Car(1, 0.0, 20.0, 30.0),
        Car(1, 40.0, 15.0, 15.0),
        Car(side, follower_x, 25.0, 25.0),
        _blocker(side),
    ]


def polite_cars(side: int, follower_x: float) -> list[Car]:
    """A modest gain into the free ``side`` lane, at its follower's expense (it brakes under 2 m/s²)."""
    return [
        Car(1, 0.0, 20.0, 30.0),
        Car(1, 70.0, 20.0, 20.0),
        Car(side, follower_x, 25.0, 25.0),
        _blocker(side),
    ]


@pytest.mark.parametrize("side", [0, 2], ids=["right", "left"])
@pytest.mark.parametrize("offset", [-EPS, EPS], ids=["below", "above"])
def test_mobil_changes_at_highway_envs_gain_threshold(side, offset):
    x = solve(lambda x: highway_terms(gain_cars(side, x), 0.0, side)[0], 41.0, 400.0, GAIN + offset)
    cars = gain_cars(side, x)
    assert highway_terms(cars, 0.0, side)[0] - GAIN == pytest.approx(offset, rel=1e-3)
    expected = highway_decision(cars, 0.0)
    assert expected == (side if offset > 0 else None)  # the case is what it claims
    assert our_decision(cars, 0.0) == expected


@pytest.mark.parametrize("side", [0, 2], ids=["right", "left"])
@pytest.mark.parametrize("offset", [-EPS, EPS], ids=["over", "under"])
def test_mobil_changes_at_highway_envs_braking_threshold(side, offset):
    """The new follower would brake just over / under LANE_CHANGE_MAX_BRAKING_IMPOSED."""
    x = solve(
        lambda x: highway_terms(braking_cars(side, x), 0.0, side)[1], -200.0, -30.0, -MAX_BRAKING + offset
    )
    cars = braking_cars(side, x)
    total, imposed = highway_terms(cars, 0.0, side)
    assert total > GAIN + 1.0 and imposed + MAX_BRAKING == pytest.approx(offset, rel=1e-3)
    expected = highway_decision(cars, 0.0)
    assert expected == (side if offset > 0 else None)
    assert our_decision(cars, 0.0) == expected


@pytest.mark.parametrize("politeness", [0.5, 0.75, 1.0])
@pytest.mark.parametrize("side", [0, 2], ids=["right", "left"])
@pytest.mark.parametrize("offset", [-EPS, EPS], ids=["below", "above"])
def test_mobil_weighs_the_followers_by_politeness_as_highway_env(politeness, side, offset):
    x = solve(
        lambda x: highway_terms(polite_cars(side, x), politeness, side)[0], -300.0, -20.0, GAIN + offset
    )
    cars = polite_cars(side, x)
    assert highway_terms(cars, politeness, side)[1] > -MAX_BRAKING  # the gain decides, not the braking
    expected = highway_decision(cars, politeness)
    assert expected == (side if offset > 0 else None)
    assert our_decision(cars, politeness) == expected
    assert highway_decision(cars, 0.0) == our_decision(cars, 0.0) == side  # an impolite driver goes


@pytest.mark.parametrize("lane", [0, 1, 2])
def test_mobil_picks_highway_envs_side_when_both_sides_gain(lane):
    """Behind a slow leader with free lanes on both sides, highway-env's change_lane_policy keeps
    the last accepted of its side lanes (its lane - 1, then + 1: our left, then our right)."""
    cars = [Car(lane, 0.0, 25.0, 30.0), Car(lane, 30.0, 15.0, 15.0)]
    expected = highway_decision(cars, 0.0)
    assert expected == {0: 1, 1: 0, 2: 1}[lane]  # from the middle lane: the right one
    assert our_decision(cars, 0.0) == expected


# ---------------------------------------------------------------------------- the lateral path
def _quintic(s: float) -> float:
    s = min(max(s, 0.0), 1.0)
    return 10 * s**3 - 15 * s**4 + 6 * s**5


def _quintic_rate(s: float) -> float:
    return 30 * s**2 * (1 - s) ** 2 if 0.0 <= s <= 1.0 else 0.0


@pytest.mark.parametrize("start, end, t0, duration", [(1, 0, 0.5, 3.0), (1, 2, 0.3, 1.7), (2, 3, 1.0, 4.0)])
def test_a_scripted_lane_change_follows_the_quintic_path(start, end, t0, duration):
    speed = 20.0
    data = {
        "lanes_count": 4,
        "ego": {"x": -1e4, "speed": 0.0},
        "vehicles": [{"lane": start, "x": 0.0, "speed": speed, "behavior": "profile",
                      "lane_changes": [[t0, end, duration]]}],
    }  # fmt: skip
    traffic = Traffic(parse_scenario(data))
    changed = []
    for k in range(1, int((t0 + duration) / DT) + 12):
        traffic.step(DT)
        s = (k * DT - t0) / duration
        y = W * (start + (end - start) * _quintic(s))
        assert traffic.y[0] == pytest.approx(y, abs=1e-9), f"t = {k * DT}"
        heading = math.atan(W * (end - start) * _quintic_rate(s) / duration / speed)
        assert traffic.heading[0] == pytest.approx(heading, abs=1e-9), f"t = {k * DT}"
        changed.append(bool(traffic.changing[0]))
    assert traffic.y[0] == end * W and traffic.lane[0] == end and not changed[-1]
    assert any(changed)


# ---------------------------------------------------------------------------- leaders and collisions
def _overlaps(y: float, lane: int) -> bool:
    """Whether a body of VEHICLE_WIDTH centred at y overlaps ``lane`` (its centre at lane · W)."""
    return y - 0.5 * VEHICLE_WIDTH < (lane + 0.5) * W and y + 0.5 * VEHICLE_WIDTH > (lane - 0.5) * W


def test_a_changing_vehicle_leads_in_both_lanes_while_its_body_overlaps_them():
    """A scripted change from lane 1 to 0 ahead of an IDM follower in each lane: the follower of
    a lane brakes for it (behind it by the IDM) exactly while its body overlaps that lane."""
    data = {
        "ego": {"x": -1e4, "speed": 0.0},
        "vehicles": [
            {"name": "C", "lane": 1, "x": 30.0, "speed": 20.0, "behavior": "profile", "lane_changes": [[0.5, 0, 3.0]]},
            {"name": "F0", "lane": 0, "x": 0.0, "speed": 20.0},
            {"name": "F1", "lane": 1, "x": -3.0, "speed": 20.0},
        ],
    }  # fmt: skip
    traffic = Traffic(parse_scenario(data))
    seen = {(0, True): 0, (0, False): 0, (1, True): 0, (1, False): 0}
    for _ in range(50):
        y, x, v = traffic.y[0], traffic.x.copy(), traffic.speed.copy()  # the state the step reads
        traffic.step(DT)
        for follower, lane in ((1, 0), (2, 1)):
            behind = _overlaps(y, lane)
            seen[lane, behind] += 1
            free = idm_acceleration(v[follower], 20.0, math.inf, 0.0, IDM_MAX_ACCELERATION, BRAKE_LIMIT)
            if behind:
                gap = x[0] - x[follower] - VEHICLE_LENGTH
                expected = idm_acceleration(v[follower], 20.0, gap, v[0], IDM_MAX_ACCELERATION, BRAKE_LIMIT)
                assert traffic.leader[follower] == 0
                assert traffic.acceleration[follower] == pytest.approx(expected, abs=1e-12)
                assert expected < free - 0.05  # it brakes for it
            else:  # alone in its lane: the free road's IDM
                assert traffic.leader[follower] == kernels.NOBODY and traffic.acceleration[follower] == free
    assert min(seen.values()) > 0  # before, during and after the overlap in each lane
    assert traffic.y[0] == 0.0 and traffic.leader[2] == kernels.NOBODY and traffic.leader[1] == 0


def _crash_run(other_x: float) -> tuple[list[bool], list[float]]:
    """A profile car cuts from lane 1 into lane 0 beside a profile car at ``other_x`` (both react
    to nothing): per step, whether they are crashed, and the cutter's y."""
    data = {
        "ego": {"x": -1e4, "speed": 0.0},
        "vehicles": [
            {"lane": 1, "x": 0.0, "speed": 20.0, "behavior": "profile", "lane_changes": [[0.2, 0, 2.0]]},
            {"lane": 0, "x": other_x, "speed": 20.0, "behavior": "profile"},
        ],
    }
    traffic = Traffic(parse_scenario(data))
    crashed, ys = [], []
    for _ in range(30):
        traffic.step(DT)
        traffic.mark_same_lane_collisions()
        crashed.append(bool(traffic.crashed.all()))
        ys.append(float(traffic.y[0]))
        assert traffic.crashed[0] == traffic.crashed[1]
    return crashed, ys


def test_a_cut_in_into_an_occupied_spot_crashes_once_the_bodies_overlap():
    crashed, ys = _crash_run(other_x=2.0)
    across = [abs(y) < VEHICLE_WIDTH for y in ys]  # 2 m apart along: they overlap once they do across
    first = across.index(True)
    assert any(_overlaps(y, 0) for y in ys[:first]), "it shares the lane before the bodies touch"
    assert crashed == [False] * first + [True] * (len(ys) - first)


def test_a_cut_in_into_a_free_spot_crashes_nothing():
    crashed, ys = _crash_run(other_x=2.0 + VEHICLE_LENGTH + 0.5)
    assert ys[-1] == 0.0 and not any(crashed)
