"""The world the env owns, stepped on its own, and the env's highway-env road that mirrors it."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from highway_env.road.lane import StraightLane

import hmdp_gym
from hmdp_gym.config import parse_scenario_config
from hmdp_gym.hmdp import Mode
from hmdp_gym.recording import RecordTrajectories
from hmdp_gym.world import World


def _env(**config) -> gym.Env:
    return gym.make(hmdp_gym.ENV_ID, config={"scenario": "paper", "low_level": "ideal", **config})


def test_a_world_steps_on_its_own_and_calls_its_observer_every_step():
    env = _env()
    env.reset(seed=0)
    config = env.unwrapped.config
    world = World(parse_scenario_config("paper"), config, controller=None)
    seen = []
    world.observer = lambda w: seen.append((w.time, float(w.ego.state[0])))
    world.ego.switch(Mode.QLC, world.time)
    for _ in range(5):
        world.step()
    assert [t for t, _ in seen] == pytest.approx([0.1, 0.2, 0.3, 0.4, 0.5])
    assert seen[-1][1] == pytest.approx(25.0 * 0.5)  # Cruise speed kept, 25 m/s
    assert 0.0 < world.ego.state[1] < config["lane_width"]  # the QLC has begun
    assert world.snapshot().mode == "QLC" and not world.crashed


def test_the_env_and_a_world_of_its_own_give_the_same_steps():
    env = _env(record_low_level=True)
    env.reset(seed=0)
    _, _, _, _, info = env.step(int(Mode.QLC))
    world = World(parse_scenario_config("paper"), env.unwrapped.config, controller=None)
    world.ego.switch(Mode.QLC, 0.0)
    records = []
    world.observer = lambda w: records.append(w.record())
    for _ in range(4):
        world.step()
    assert records == info["low_level"]


def test_the_low_level_callback_runs_every_step_with_the_env():
    env = _env()
    env.reset(seed=0)
    times = []
    env.unwrapped.set_low_level_callback(lambda e: times.append(e.world.time))
    env.step(int(Mode.CRUISE))
    assert times == pytest.approx([0.1, 0.2, 0.3, 0.4])
    with pytest.raises(ValueError, match="callback: expected a callable"):
        env.unwrapped.set_low_level_callback(3)


@pytest.mark.parametrize("setting", ["medium-calm-stopped", "4lane-dense-cutin-slow"])
def test_the_road_is_highway_envs_with_the_vehicles_as_they_are_now(setting):
    """highway-env's lanes and frame: its lane 0 the leftmost, y to the right of the driving
    direction, so a position y [m] of the road (lane k's centre at k lane widths) is at
    (lanes - 1) lane widths - y, a heading h at -h."""
    env = gym.make(
        hmdp_gym.ENV_ID, config={"scenario": "random", "traffic_settings": [setting], "low_level": "ideal"}
    )
    _, info = env.reset(seed=4)
    unwrapped = env.unwrapped
    for action in (Mode.CRUISE, Mode.QLC, Mode.QLC):
        _, _, _, _, info = env.step(int(action))
    road, width = unwrapped.road, unwrapped.config["lane_width"]
    lanes = road.network.lanes_list()
    count = unwrapped.scenario.lanes_count
    assert len(lanes) == count and all(isinstance(lane, StraightLane) for lane in lanes)
    assert [lane.start[1] for lane in lanes] == pytest.approx([k * width for k in range(count)])
    edge = (count - 1) * width
    assert road.vehicles[0] is unwrapped.vehicle
    ego = unwrapped.vehicle
    assert ego.position == pytest.approx([info["ego"]["x"], edge - info["ego"]["y"]])
    world = unwrapped.world
    assert ego.heading == pytest.approx(
        -world.direction * world.ego.state[2]
    )  # the frame's heading on the road
    assert ego.speed == info["ego"]["speed"]
    traffic = unwrapped.world.traffic
    present = traffic.active
    assert len(road.vehicles) == 1 + len(present)
    xs = np.array([v.position[0] for v in road.vehicles[1:]])
    assert np.array_equal(xs, traffic.x[present])
    ys = np.array([v.position[1] for v in road.vehicles[1:]])
    assert np.allclose(ys, edge - traffic.y[present], rtol=0.0, atol=1e-12)
    headings = np.array([v.heading for v in road.vehicles[1:]])
    assert np.array_equal(headings, -traffic.heading[present])
    env.step(int(Mode.QLC))
    assert unwrapped.vehicle.position[0] > ego.position[0] - 1e-9  # synced again when read


def test_the_road_cannot_be_replaced():
    env = _env()
    env.reset(seed=0)
    with pytest.raises(AttributeError, match="road: the env's road mirrors its world"):
        env.unwrapped.road = env.unwrapped.road


def test_agents_need_no_world_the_observation_does_not_change_when_the_road_is_read():
    plain, reading = _env(scenario="random"), _env(scenario="random")
    a, _ = plain.reset(seed=2)
    b, _ = reading.reset(seed=2)
    for action in (Mode.QLC, Mode.QLC, Mode.CRUISE):
        assert reading.unwrapped.road is not None
        a = plain.step(int(action))[0]
        b = reading.step(int(action))[0]
        assert np.array_equal(a, b)


def _changing_scenario(lanes: int, origin: int, target: int) -> dict:
    """The ego changing from ``origin`` to ``target``; M, 60 m ahead, from ``target`` into
    ``origin`` over 2 s; S keeping the lane beyond ``origin`` or ``target`` (there is always one
    on three lanes or more)."""
    vehicles = [
        {"name": "M", "lane": target, "x": 60.0, "speed": 20.0, "behavior": "profile",
         "lane_changes": [[0.0, origin, 2.0]]},
    ]  # fmt: skip
    spare = [k for k in range(lanes) if k not in (origin, target)]
    if spare:
        vehicles.append({"name": "S", "lane": spare[0], "x": -30.0, "speed": 20.0, "behavior": "profile"})
    return {
        "lanes_count": lanes,
        "ego": {"lane": origin, "target_lane": target, "x": 0.0, "speed": 20.0},
        "vehicles": vehicles,
        "duration": 10.0,
    }


LANE_CHANGES = [(n, n - 2, n - 1) for n in range(2, 6)] + [(n, 1, 0) for n in range(2, 6)] + [(4, 2, 1)]


@pytest.mark.parametrize("lanes, origin, target", LANE_CHANGES)
def test_the_road_maps_every_lane_and_lateral_position_to_highway_envs(lanes, origin, target):
    """Our lane k is highway-env's lane N - 1 - k; a vehicle mid-change lies between the two lanes'
    centres, its heading mirrored; the ego's change, to the left or to the right, ends in
    highway-env's lane N - 1 - target."""
    env = _env(scenario=_changing_scenario(lanes, origin, target))
    env.reset(seed=0)
    unwrapped, width = env.unwrapped, env.unwrapped.config["lane_width"]
    road = unwrapped.road
    assert [lane.start[1] for lane in road.network.lanes_list()] == pytest.approx(
        [k * width for k in range(lanes)]
    )
    assert road.network.get_closest_lane_index(unwrapped.vehicle.position)[2] == lanes - 1 - origin
    for vehicle, lane in zip(road.vehicles[1:], unwrapped.world.traffic.lane.tolist(), strict=True):
        assert road.network.get_closest_lane_index(vehicle.position)[2] == lanes - 1 - lane
    for _ in range(2):  # 0.8 s: M is 40 % through its change
        env.step(int(Mode.QLC))
    road = unwrapped.road
    mover = road.vehicles[1]
    traffic = unwrapped.world.traffic
    assert mover.position[1] == pytest.approx((lanes - 1) * width - traffic.y[0])
    ends = sorted([(lanes - 1 - origin) * width, (lanes - 1 - target) * width])
    assert ends[0] + 0.2 * width < mover.position[1] < ends[1] - 0.2 * width
    direction = 1 if target > origin else -1
    assert mover.heading == -traffic.heading[0] and np.sign(mover.heading) == direction  # M heads to origin
    for _ in range(10):
        env.step(int(Mode.QLC))
    ego = unwrapped.road.vehicles[0]
    assert ego is unwrapped.vehicle
    assert road.network.get_closest_lane_index(ego.position)[2] == lanes - 1 - target
    assert ego.position[1] == pytest.approx((lanes - 1 - target) * width, abs=0.05)


@pytest.mark.parametrize("lanes, origin, target", [(4, 2, 1), (3, 0, 1)])
def test_the_recording_holds_the_lateral_positions_and_headings_of_the_traffic(lanes, origin, target):
    """After every decision the recording's last step is the world's now, in road coordinates:
    each vehicle's y and heading as the traffic has them, the ego's frame turned onto the road."""
    env = RecordTrajectories(_env(scenario=_changing_scenario(lanes, origin, target)))
    env.reset(seed=0)
    world, recording = env.unwrapped.world, env.recording
    assert (recording.lanes_count, recording.origin_lane, recording.target_lane) == (lanes, origin, target)
    changed = False
    for _ in range(8):
        env.step(int(Mode.QLC))
        k = recording.steps - 1
        assert k == round(world.time / recording.dt)
        traffic = world.traffic
        for i in traffic.active.tolist():
            x, y, heading, speed = recording.vehicles[traffic.names[i]][k]
            assert (x, y, heading, speed) == (
                traffic.x[i],
                traffic.y[i],
                traffic.heading[i],
                traffic.speed[i],
            )
            changed |= heading != 0.0
        x, lat, heading, speed = world.ego.state.tolist()
        assert recording.ego[k] == pytest.approx(
            (x, world.road_lateral(lat), world.direction * heading, speed)
        )
    ys = [step[1] for step in recording.vehicles["M"].values()]
    width = env.unwrapped.config["lane_width"]
    assert changed and ys[0] == pytest.approx(target * width) and ys[-1] == pytest.approx(origin * width)
    assert recording.ego[-1][1] == pytest.approx(target * width, abs=0.3)  # the ego nearly in its target lane


@pytest.mark.parametrize("setting", ["4lane-dense-mobil-slow", "3lane-medium-cutin-stopped"])
def test_the_snapshots_roles_are_the_vehicles_its_gaps_are_measured_to(setting):
    """The frame colours the vehicle of each role: the one whose gap ``info["gaps"]`` gives, found
    from the lanes its body overlaps (a vehicle changing lanes plays a role in either)."""
    env = _env(scenario="random", traffic_settings=[setting])
    env.reset(seed=3)
    seen = set()
    for action in [Mode.CRUISE] * 3 + [Mode.QLC] * 8:
        env.step(int(action))
        snapshot = env.unwrapped.snapshot()
        for role, index in snapshot.roles.items():
            gap = snapshot.gaps[role]
            assert (index is None) == (gap is None), role
            if index is not None:
                reach = 0.5 * (snapshot.length[index] + 5.0)  # the ego's length 5 m
                assert abs(snapshot.x[index] - snapshot.ego[0]) - reach == pytest.approx(gap)
                seen.add(role)
    assert seen == {"Or", "Og", "Ob"}
