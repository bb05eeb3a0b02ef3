"""hmdp-mpc-safe: collision-free within its stated assumptions; a verified fallback at every step."""

from __future__ import annotations

from dataclasses import replace

import gymnasium as gym
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import hmdp_gym
from agents import make_agent
from agents.evaluation.rollout import run_episode
from agents.planning.fail_safe import FailSafeCheck
from agents.planning.safety import SafetyAssumptions, rise_bound
from hmdp_gym.scenarios import adversarial_kinds, adversarial_scenario

ASSUMED = SafetyAssumptions()
SEGMENT = 1.5  # [s] each leg of a drawn speed profile


def _profile(v0: float, accelerations: list[float]) -> list[list[float]]:
    """Breakpoints of a speed profile with these accelerations, one per SEGMENT, speeds kept in [4, 40]."""
    points, v = [[0.0, v0]], v0
    for i, a in enumerate(accelerations):
        v = float(np.clip(v + a * SEGMENT, 4.0, 40.0))
        points.append([round((i + 1) * SEGMENT, 6), round(v, 6)])
    return points


def _inside(accelerations: list[float]) -> bool:
    """Whatever a scripted vehicle's acceleration was when sensed, every later one lies within the
    bounds: at most ``surprise`` below it and at most :func:`rise_bound` above it."""
    return all(
        later >= sensed - ASSUMED.surprise
        and later <= rise_bound(sensed, ASSUMED.surprise, ASSUMED.acceleration_surprise)
        for i, sensed in enumerate(accelerations)
        for later in accelerations[i:]
    )


@settings(max_examples=8, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    ego_speed=st.floats(18.0, 28.0),
    lead_gap=st.floats(8.0, 60.0),
    lead_dv=st.floats(-4.0, 4.0),
    lead_accelerations=st.lists(st.floats(-3.0, 2.0), min_size=6, max_size=6).filter(_inside),
    rear_gap=st.floats(8.0, 60.0),
    rear_dv=st.floats(-4.0, 4.0),
    obstacle=st.floats(30.0, 80.0),
)
def test_no_collision_while_the_others_stay_within_the_assumptions(
    ego_speed, lead_gap, lead_dv, lead_accelerations, rear_gap, rear_dv, obstacle
):
    """Scripted leaders whose accelerations stay within the surprise bound, IDM followers (they
    react within a simulation step and brake up to 9 m/s²), a stopped obstacle the ego can stop
    behind at de: hmdp-mpc-safe never collides, before, during or after its lane change."""
    assert _inside(lead_accelerations)
    stop = ego_speed**2 / (2.0 * 4.0)  # Braking at de from the start [m]
    scenario = {
        "ego": {"lane": "right", "x": 0.0, "speed": ego_speed},
        "vehicles": [
            {"name": "Or", "lane": "right", "x": 5.0 + stop + obstacle, "speed": 0.0, "behavior": "profile"},
            {"name": "Og", "lane": "left", "x": 5.0 + lead_gap, "speed": _profile(ego_speed + lead_dv, lead_accelerations), "behavior": "profile"},
            {"name": "Ob", "lane": "left", "x": -(5.0 + rear_gap), "speed": ego_speed + rear_dv, "max_acceleration": 3.0},
            {"name": "F0", "lane": "right", "x": -40.0, "speed": ego_speed, "max_acceleration": 3.0},
        ],
        "duration": 10.0,
    }  # fmt: skip
    env = gym.make(hmdp_gym.ENV_ID, config={"scenario": scenario})
    episode = run_episode(env, make_agent("hmdp-mpc-safe", env), seed=0)
    env.close()
    assert not episode.metrics["collision"], episode.metrics


@pytest.mark.slow
@pytest.mark.parametrize("kind", adversarial_kinds())
def test_nothing_collides_on_the_adversarial_families_and_every_plan_taken_is_verified(kind):
    """Each decision takes a plan whose fallback was verified (and says which), or — the scripted
    vehicles having broken the assumptions — the last resort; and nothing collides."""
    for seed in range(3):
        env = gym.make(hmdp_gym.ENV_ID, config={"scenario": adversarial_scenario(kind, seed)})
        episode = run_episode(env, make_agent("hmdp-mpc-safe", env), seed)
        env.close()
        for step in episode.steps:
            d = step.diagnostics
            assert (d["fail_safe"], d["fallback_source"]) in ((True, None), (False, "last-resort")), (
                kind,
                seed,
            )
            assert bool(d["fallback_modes"]) == d["fail_safe"], (kind, seed)
        assert not episode.metrics["collision"], (kind, seed)


def _two_periods_into_a_lane_change(x: float, low_level: str):
    """The env and its observation 0.8 s into a lane change at 25 m/s, a car ``x`` [m] ahead
    (centres) in the target lane at the same speed."""
    scenario = {
        "ego": {"lane": "right", "x": 0.0, "speed": 25.0},
        "vehicles": [{"name": "Side", "lane": "left", "x": x, "speed": 25.0, "behavior": "profile"}],
        "duration": 5.0,
    }
    env = gym.make(hmdp_gym.ENV_ID, config={"scenario": scenario, "low_level": low_level})
    env.reset(seed=0)
    for _ in range(2):
        obs, _, _, _, info = env.step(2)  # QLC
    assert info["mode"] == "QLC" and not info["crashed"]
    return env, obs


def test_the_safety_check_rejects_going_on_into_a_car_alongside():
    """Half a second into a lane change beside a car in the target lane: going on is rejected,
    abandoning it is not, and the fallback of abandoning is returned."""
    env, obs = _two_periods_into_a_lane_change(3.0, "ideal")
    mask, fallbacks = FailSafeCheck.from_config(env.unwrapped.config).safe_modes(obs)
    assert not mask[2] and mask[4]  # QLC (Maintain) rejected, Return (Abandon) kept
    assert fallbacks[4] and not fallbacks[2]


def test_a_return_begun_at_the_decision_counts_the_mpc_s_overshoot():
    """Under the MPC, 0.8 s into a lane change with a car 10 m ahead in the target lane: the Return
    begun now overshoots towards that lane by 0.46 s x the lateral speed (about 1.1 m), which
    the check counts from the first step, so the Return is not verified; without the overshoot
    (gain 0) it would be."""
    env, obs = _two_periods_into_a_lane_change(10.0, "mpc")
    config = env.unwrapped.config
    assert not FailSafeCheck.from_config(config).safe_modes(obs)[0][4]
    assert FailSafeCheck.from_config(config, {"tracking_reversal_gain": 0.0}).safe_modes(obs)[0][4]


def test_surprise_bounds_of_the_worst_case():
    """The worst case widens around the sensed acceleration by the surprise bound, never past the
    physical limits (a vehicle braking at 9 m/s² may brake at 10, not at 14)."""
    from agents.planning.abstract_model import parameters_from_config
    from agents.planning.safety import WorstCase
    from hmdp_gym.observation import Scene

    p = parameters_from_config(gym.make(hmdp_gym.ENV_ID).unwrapped.config)
    scene = Scene(
        lat=0.0, speed=25.0, acceleration=0.0, mode=0, lc_elapsed=0.0, lc_duration=0.0, lc_start_lat=0.0,
        ref_lane=0, dx=np.array([30.0]), dy=np.array([3.8]), dv=np.array([0.0]),
        others_acceleration=np.array([-9.0]), others_length=np.array([5.0]),
    )  # fmt: skip
    worst = WorstCase(scene, p, 20, ASSUMED)
    t = 1.0
    assert worst.low[0, 10] == pytest.approx(30.0 + 25.0 * t - 0.5 * ASSUMED.max_deceleration * t * t)
    assert worst.high[0, 10] == pytest.approx(30.0 + 25.0 * t - 0.5 * (9.0 - ASSUMED.surprise) * t * t)
    # a vehicle sensed cruising may accelerate by the acceleration surprise only, not by the surprise
    worst = WorstCase(replace(scene, others_acceleration=np.array([0.0])), p, 20, ASSUMED)
    assert worst.high[0, 10] == pytest.approx(30.0 + 25.0 * t + 0.5 * ASSUMED.acceleration_surprise * t * t)
    assert ASSUMED.acceleration_surprise < ASSUMED.surprise


def test_the_rise_bound_holds_for_every_idm_driver_of_the_traffic():
    """The acceleration surprise is an IDM driver's a_max: whatever its state, the traffic's IDM
    accelerates at most at a_max (3 m/s² by default), so from any sensed acceleration that is
    not an emergency brake (>= a_max - surprise) the next one lies within :func:`rise_bound`; a
    braking vehicle may come back to 0 and then rise as much, never more than the surprise."""
    from hmdp_gym.constants import IDM_MAX_ACCELERATION
    from hmdp_gym.idm import idm_acceleration

    assert IDM_MAX_ACCELERATION == ASSUMED.acceleration_surprise == ASSUMED.surge_acceleration
    rng = np.random.default_rng(0)
    states = rng.uniform((0, 0, 0.5, 0), (40, 45, 150, 45), size=(4000, 4))
    accelerations = [idm_acceleration(v, v0, s, lead, IDM_MAX_ACCELERATION, 9.0) for v, v0, s, lead in states]
    assert max(accelerations) <= IDM_MAX_ACCELERATION + 1e-12
    sensed = [a for a in accelerations if a >= IDM_MAX_ACCELERATION - ASSUMED.surprise]
    assert len(sensed) > 1000 and min(sensed) < 0.0  # braking ones among them
    highest = rise_bound(np.array(sensed), ASSUMED.surprise, ASSUMED.acceleration_surprise)
    assert np.all(max(accelerations) <= highest + 1e-12)
    assert rise_bound(-4.0, 5.0, 3.0) == pytest.approx(1.0)  # never more than the surprise above
    assert rise_bound(0.0, 5.0, 3.0) == pytest.approx(3.0)
    assert rise_bound(-1.0, 5.0, 3.0) == pytest.approx(3.0)  # braking: back to 0, then a_max
    assert rise_bound(2.0, 5.0, 3.0) == pytest.approx(5.0)
