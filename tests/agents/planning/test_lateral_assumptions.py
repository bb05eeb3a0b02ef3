"""The lateral assumptions (``SafetyAssumptions``, :mod:`agents.planning.lateral_entry`): vehicles
that change lanes within the stated bounds never cause an at-fault collision of hmdp-mpc-safe or
of the shield, under the MPC low level, on three lanes."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import hmdp_gym
from agents import make_agent
from agents.evaluation.rollout import run_episode
from agents.planning.fail_safe import FailSafeCheck
from agents.planning.lateral_entry import entering_rows, quintic_inverse
from agents.planning.safety import SafetyAssumptions
from hmdp_gym.constants import LANE_WIDTH, VEHICLE_WIDTH
from hmdp_gym.hmdp import Mode
from hmdp_gym.lateral import quintic
from hmdp_gym.observation import Scene, encode
from hmdp_gym.scenarios.vehicle_schema import LANE_CHANGE_DURATIONS

ASSUMED = SafetyAssumptions()


def quintic_rate_shape(s: float) -> float:
    """d²/ds² of the quintic shape 10s³ - 15s⁴ + 6s⁵."""
    return 60.0 * s - 180.0 * s**2 + 120.0 * s**3


def _scene(dy: float, lateral_speed: float) -> Scene:
    return Scene(
        lat=0.0, speed=25.0, acceleration=0.0, mode=0, lc_elapsed=0.0, lc_duration=0.0, lc_start_lat=0.0,
        ref_lane=0, dx=np.array([0.0]), dy=np.array([dy]), dv=np.array([0.0]),
        others_acceleration=np.array([0.0]), others_length=np.array([5.0]),
        others_lateral_speed=np.array([lateral_speed]), others_width=np.array([VEHICLE_WIDTH]),
    )  # fmt: skip


def test_the_lateral_bounds_come_from_a_car_s_lateral_acceleration():
    """The shortest lane change is the quintic's whose peak lateral acceleration (5.77·W/T²) is a
    car's 8 m/s² on a dry road (the ego's ``max_lateral_acceleration``): 1.66 s per lane; the
    fastest sideways motion is that quintic's peak; a far-lane vehicle at rest sideways cannot
    have its body in the target lane before that path has covered the gap between its body and
    the lane, nor one of the ego's two lanes change lanes unseen."""
    from hmdp_gym.settings import MPC_DEFAULTS

    peak = max(quintic_rate_shape(s) for s in np.linspace(0.0, 1.0, 10001))
    assert peak == pytest.approx(10.0 / np.sqrt(3.0), rel=1e-6)
    a_lat = float(MPC_DEFAULTS["max_lateral_acceleration"])
    assert ASSUMED.shortest_lane_change == pytest.approx(np.sqrt(peak * LANE_WIDTH / a_lat), rel=1e-6)
    assert ASSUMED.shortest_lane_change > LANE_CHANGE_DURATIONS[0]  # the schema's 1 s breaks it
    assert ASSUMED.lateral_speed == pytest.approx(1.875 * LANE_WIDTH / ASSUMED.shortest_lane_change)
    gap = 0.5 * (LANE_WIDTH - VEHICLE_WIDTH)
    t_in = ASSUMED.shortest_lane_change * quintic_inverse(gap / LANE_WIDTH)
    assert quintic(t_in / ASSUMED.shortest_lane_change) == pytest.approx(gap / LANE_WIDTH, abs=1e-9)
    index, lanes, first, unseen = entering_rows(_scene(2 * LANE_WIDTH, 0.0), LANE_WIDTH, ASSUMED, 0.1)
    assert lanes.tolist() == [1] and unseen.tolist() == [True] and first.tolist() == [int(t_in / 0.1)]
    index, lanes, first, unseen = entering_rows(_scene(2 * LANE_WIDTH, -1.0), LANE_WIDTH, ASSUMED, 0.1)
    assert unseen.tolist() == [False] and first.tolist() == [int(gap / ASSUMED.lateral_speed / 0.1)]
    assert len(entering_rows(_scene(LANE_WIDTH, 0.0), LANE_WIDTH, ASSUMED, 0.1)[0]) == 0
    assert entering_rows(_scene(LANE_WIDTH, -0.5), LANE_WIDTH, ASSUMED, 0.1)[1].tolist() == [0]


def _three_lanes(ego_speed, cutter_x, cutter_dv, t_change, duration, lead_gap, mobil_x):
    """Lane 0: the ego and a stopped obstacle far ahead; lane 1: a lead; lane 2: a cutter that
    changes into lane 1 (duration within the schema's bounds) and a MOBIL driver."""
    return {
        "lanes_count": 3,
        "ego": {"lane": 0, "x": 0.0, "speed": ego_speed},
        "vehicles": [
            {"name": "Or", "lane": 0, "x": 150.0, "speed": 0.0, "behavior": "profile"},
            {"name": "Og", "lane": 1, "x": lead_gap, "speed": ego_speed, "behavior": "idm"},
            {"name": "Oc", "lane": 2, "x": cutter_x, "speed": ego_speed + cutter_dv, "behavior": "profile",
             "lane_changes": [[t_change, 1, duration]]},
            {"name": "M", "lane": 2, "x": mobil_x, "speed": ego_speed, "behavior": "mobil"},
        ],
        "duration": 12.0,
    }  # fmt: skip


def _shielded(env):
    pytest.importorskip("sb3_contrib")
    return make_agent("maskable-ppo-shielded", env)


@pytest.mark.slow
@settings(max_examples=6, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    agent=st.sampled_from(["hmdp-mpc-safe", "maskable-ppo-shielded"]),
    ego_speed=st.floats(18.0, 26.0),
    cutter_x=st.floats(-40.0, 40.0),
    cutter_dv=st.floats(-3.0, 6.0),
    t_change=st.floats(0.0, 4.0),
    duration=st.floats(ASSUMED.shortest_lane_change, 3.0),
    lead_gap=st.floats(40.0, 80.0),
    mobil_x=st.floats(-60.0, 60.0),
)
def test_no_at_fault_collision_with_lane_changing_vehicles_under_the_mpc(
    agent, ego_speed, cutter_x, cutter_dv, t_change, duration, lead_gap, mobil_x
):
    """A scripted far-lane cutter no faster than the shortest lane change (an unseen start at any
    time lies inside the assumptions), and a MOBIL driver."""
    if abs(mobil_x - cutter_x) < 10.0:
        mobil_x = cutter_x + 20.0  # the two far-lane vehicles do not start on top of each other
    scenario = _three_lanes(
        ego_speed, round(cutter_x, 3), cutter_dv, round(t_change, 3), round(duration, 3), lead_gap, mobil_x
    )
    env = gym.make(hmdp_gym.ENV_ID, config={"scenario": scenario, "low_level": "mpc"})
    chosen = _shielded(env) if agent == "maskable-ppo-shielded" else make_agent(agent, env)
    episode = run_episode(env, chosen, seed=0)
    env.close()
    assert not episode.metrics["collision_at_fault"], (agent, episode.metrics)


def _cutting_in(dx: float) -> np.ndarray:
    """The ego cruising at 25 m/s on the middle of three lanes, a vehicle of the lane on its other
    side ``dx`` [m] ahead of it (centres) moving sideways into the ego's lane at 1 m/s."""
    others = np.array([[dx, -LANE_WIDTH, 25.0, 0.0]])
    return encode(
        np.array([0.0, 0.0, 0.0, 25.0]), Mode.CRUISE, (0.0, 0.0, 0.0), 0, 0.0, others, np.array([5.0]),
        vehicles_count=4, perception_distance=150.0, lateral_speeds=np.array([1.0]), lanes_around=(0, 1),
    )  # fmt: skip


def test_a_vehicle_cutting_into_the_lane_the_ego_keeps_counts_only_while_the_ego_changes_lanes():
    """A vehicle moving sideways into the ego's lane beside it is the one cutting in while the ego
    keeps its lane (the env's fault rule): keeping the lane stays verified; beginning a lane change
    does not, for while the ego's body is still in its lane the entrant may be there beside it.
    Far enough ahead, the lane change is verified again."""
    check = FailSafeCheck.from_config(gym.make(hmdp_gym.ENV_ID).unwrapped.config)
    safe, _ = check.safe_modes(_cutting_in(0.0))
    assert safe[0] and safe[1] and not safe[2]  # Cruise and Braking kept, QLC rejected
    assert check.safe_modes(_cutting_in(60.0))[0][2]
