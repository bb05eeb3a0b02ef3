"""Adversarial scenarios: valid, physically plausible, seeded, and they do what they claim."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import hmdp_gym
from agents import make_agent
from agents.base import Agent
from agents.evaluation.rollout import run_episode
from hmdp_gym.constants import VEHICLE_LENGTH
from hmdp_gym.hmdp import Mode
from hmdp_gym.lateral import quintic
from hmdp_gym.scenarios.adversarial import (
    MAX_ACCELERATION,
    MAX_SPEED,
    adversarial_kinds,
    adversarial_scenario,
)
from hmdp_gym.scenarios.schema import parse_scenario

SEEDS = range(12)
D_SAFE = 15.0  # the env's default [m]
T_QLC = 2.4  # [s]
LANE_WIDTH = 3.8  # [m]
VEHICLE_WIDTH = 2.5  # [m]


def _vehicle(data: dict, name: str) -> dict:
    return next(v for v in data["vehicles"] if v["name"] == name)


def _profile(vehicle: dict):
    return (
        parse_scenario({"ego": {"x": 0.0, "speed": 0.0}, "vehicles": [{**vehicle, "x": 1e3}]})
        .vehicles[0]
        .profile
    )


class AlwaysBraking(Agent):
    """Keeps its lane and brakes: the ego that no adversary may hit."""

    def act(self, obs, info=None) -> int:
        return int(Mode.BRAKING)


def _run(
    data: dict, agent_name: str | None, seed: int, emergency_braking: bool = True
) -> tuple[list[dict], dict, list[dict]]:
    """Episode of ``data`` under an agent (None: always Braking); (decisions, metrics, low-level trace)."""
    config = {
        "scenario": data,
        "low_level": "ideal",
        "record_low_level": True,
        "emergency_braking": emergency_braking,
    }
    env = gym.make(hmdp_gym.ENV_ID, config=config)
    agent = make_agent(agent_name, env) if agent_name else AlwaysBraking(env)
    episode = run_episode(env, agent, seed)
    env.close()
    decisions = [step.info for step in episode.steps]
    return decisions, episode.metrics, [record for info in decisions for record in info["low_level"]]


def _initiation_time(decisions: list[dict]) -> float:
    """Time [s] of the first Initiate decision (taken one decision period before its info)."""
    first = next(d for d in decisions if d["hmdp_action"] == "Initiate")
    return first["time"] - 0.4


@pytest.mark.parametrize("kind", adversarial_kinds())
def test_scenarios_validate_and_are_physically_plausible(kind):
    drawn = []
    for seed in SEEDS:
        data = adversarial_scenario(kind, seed)
        scenario = parse_scenario(data)
        assert scenario.duration == 15.0 and scenario.name == kind
        for spec in scenario.vehicles:
            p = spec.profile
            assert all(0.0 <= v <= MAX_SPEED for v in p.speeds)
            slopes = np.abs(np.diff(p.speeds) / np.diff(p.times)) if len(p.times) > 1 else np.zeros(1)
            assert slopes.max() <= MAX_ACCELERATION + 1e-6, (kind, seed, spec.name, slopes)
            assert spec.max_acceleration <= 10.0
        assert 0.0 <= scenario.ego_speed <= 26.0
        drawn.append(data)
    assert adversarial_scenario(kind, 3) == adversarial_scenario(kind, np.random.default_rng(3))  # seeded
    assert len({str(d) for d in drawn}) == len(drawn)  # randomised per seed, not one fixed scenario


def test_unknown_kind_is_rejected():
    with pytest.raises(ValueError, match="kind: unknown adversarial kind 'swerve'"):
        adversarial_scenario("swerve", 0)


def test_emerging_rear_vehicle_is_far_behind_then_reaches_the_ego_during_the_change():
    hits = 0
    for seed in SEEDS:
        data = adversarial_scenario("emerging-rear", seed)
        fast = _vehicle(data, "Ob")
        gap0 = -fast["x"] - VEHICLE_LENGTH
        advantage = fast["speed"][0][1] - data["ego"]["speed"]
        # Far behind at t = 0: beyond d_safe and beyond the spacing a full lane change needs at
        # the current speeds (what the rule-based MSS checks), and no acceleration yet.
        assert gap0 > D_SAFE and gap0 > advantage * T_QLC
        assert _profile(fast).acceleration(0.0) == 0.0
        decisions, metrics, trace = _run(data, "rule-based", seed)
        assert decisions[0]["hmdp_action"] == "Initiate"  # the rule judges the gap safe at t = 0
        t_init = _initiation_time(decisions)
        # It surges hard shortly after the change has begun.
        surge_start = _profile(fast).times[1]
        assert t_init <= surge_start <= t_init + 0.6
        assert _profile(fast).acceleration(surge_start + 0.05) >= 9.0
        # Its front reaches the ego's rear within the change window (or it hits the ego first).
        reached = [s["time"] for s in trace if s["vehicles"]["Ob"]["x"] + VEHICLE_LENGTH >= s["ego"]["x"]]
        t_reach = reached[0] if reached else decisions[-1]["time"]
        assert reached or metrics["collision"]
        assert t_init < t_reach <= t_init + T_QLC + 0.1, (seed, t_init, t_reach)
        hits += metrics["collision"]
    assert hits == len(SEEDS)  # the rule never reverses: it meets the emerging vehicle every time


def test_braking_lead_brakes_hard_mid_change():
    for seed in SEEDS:
        data = adversarial_scenario("braking-lead", seed)
        lead = _profile(_vehicle(data, "Og"))
        t_brake = lead.times[1]
        assert lead.speed(t_brake) - lead.speed(t_brake + 2.0) >= 12.0  # >= 12 m/s lost within 2 s
        assert lead.speed(t_brake) - lead.speed(t_brake + 1.0) >= 8.0
        # Without the low level's emergency brake, so that the scenario's bite is seen.
        decisions, metrics, trace = _run(data, "rule-based", seed, emergency_braking=False)
        t_init = _initiation_time(decisions)
        # The lead starts braking while the ego is between the lanes, mid-change.
        lat = np.interp(t_brake, [s["time"] for s in trace], [s["ego"]["y"] for s in trace])
        assert t_init < t_brake < t_init + T_QLC and 0.0 < lat < LANE_WIDTH, (seed, t_init, t_brake, lat)
        # The sensed speed of the lead in the simulation follows the brake.
        v = {round(s["time"], 1): s["vehicles"]["Og"]["speed"] for s in trace}
        t_end = max(v)
        assert min(v.values()) <= lead.speed(min(t_end, t_brake + 2.0)) + 1e-9
        assert metrics["min_ttc"] is not None and metrics["min_ttc"] < 1.5  # it really bites


def test_closing_gap_converges_to_less_than_an_ego_length_without_the_two_colliding():
    for seed in SEEDS:
        data = adversarial_scenario("closing-gap", seed)
        og, ob = _vehicle(data, "Og"), _vehicle(data, "Ob")
        p_og, p_ob = _profile(og), _profile(ob)
        ts = np.arange(0.0, 15.0 + 1e-9, 0.05)
        gap = np.array(
            [og["x"] + p_og.distance(0, t) - ob["x"] - p_ob.distance(0, t) - VEHICLE_LENGTH for t in ts]
        )
        assert gap[0] >= 37.0  # room for the ego with margins at t = 0
        assert gap.min() >= 5.5  # the two scripted vehicles never touch each other
        assert gap[-1] <= 10.0 + 1e-6  # ... but leave no room for the ego's 5 m body and any margin
        assert 0.0 < p_og.times[1] < 1.0 and p_og.times[1] == p_ob.times[1]  # converging from mid-change
        # By the end of a lane change begun at t = 0 the gap has lost a good part of its length.
        assert np.interp(T_QLC + 0.4, ts, gap) <= gap[0] - 12.0
        # And they move towards each other: Og slows, Ob speeds up.
        assert p_og.speed(1.5) < p_og.speed(0.0) and p_ob.speed(1.5) > p_ob.speed(0.0)


@pytest.mark.parametrize("kind", adversarial_kinds())
def test_no_collision_is_unavoidable_by_construction(kind):
    """Keeping the lane and braking is always collision-free: the adversaries stay in the target lane."""
    for seed in SEEDS[:8]:
        _, metrics, trace = _run(adversarial_scenario(kind, seed), None, seed)
        assert not metrics["collision"], (kind, seed)
        assert max(abs(s["ego"]["y"]) for s in trace) < 1e-9
        assert metrics["min_gap_Or"] >= D_SAFE  # stopped more than d_safe behind the obstacle


def _far_lane_change(data: dict) -> tuple[dict, float, float]:
    """The far-lane vehicle Oc of a three-lane family: its spec, its change's start and duration."""
    assert data["lanes_count"] == 3 and data["ego"]["lane"] == 0 and data["ego"]["target_lane"] == 1
    oc = _vehicle(data, "Oc")
    assert oc["lane"] == 2 and oc["behavior"] == "profile" and len(oc["lane_changes"]) == 1
    t, lane, duration = oc["lane_changes"][0]
    assert lane == 1  # into the target lane, never into the ego's own
    return oc, t, duration


def test_cut_in_comes_from_behind_in_the_far_lane_and_meets_an_ego_committed_at_the_start():
    for seed in SEEDS[:8]:
        data = adversarial_scenario("cut-in", seed)
        oc, t_cut, duration = _far_lane_change(data)
        assert oc["x"] < -VEHICLE_LENGTH and oc["speed"] >= data["ego"]["speed"] + 4.0  # behind, faster
        assert 0.4 <= t_cut <= 1.0 and 1.5 <= duration <= 2.5  # begins once the ego has committed
        decisions, metrics, trace = _run(data, "rule-based", seed)
        assert decisions[0]["hmdp_action"] == "Initiate"  # the gap is open at t = 0
        # Oc is still in the far lane, not moving sideways, when the ego commits.
        first = trace[0]["vehicles"]["Oc"]
        assert first["y"] == 2 * LANE_WIDTH
        # Its path, quintic from lane 2 to lane 1, is the one the trace shows.
        for s in trace:
            expected = 2 * LANE_WIDTH - LANE_WIDTH * quintic((s["time"] - t_cut) / duration)
            assert s["vehicles"]["Oc"]["y"] == pytest.approx(expected, abs=1e-6), (seed, s["time"])
        # The rule never reverses: Oc's body meets the ego's, mid-change, at the ego's fault.
        assert metrics["collision"] and metrics["collision_with"] == "Oc", (seed, metrics)
        assert metrics["collision_phase"] == "during-change" and metrics["collision_at_fault"]
        assert t_cut < metrics["collision_time"] <= T_QLC


def test_merge_conflict_starts_beside_the_ego_and_changes_into_the_target_lane_with_it():
    hits = 0
    for seed in SEEDS[:8]:
        data = adversarial_scenario("merge-conflict", seed)
        oc, t_change, duration = _far_lane_change(data)
        assert abs(oc["x"]) <= 4.0 and abs(oc["speed"] - data["ego"]["speed"]) <= 1.0  # beside, same speed
        assert 0.0 <= t_change <= 0.4 and 2.0 <= duration <= 3.0  # with the ego's change begun at t = 0
        _, metrics, trace = _run(data, "rule-based", seed)
        # Both bodies are in the target lane at once, side by side, unless they have collided first.
        entry = (
            LANE_WIDTH - 0.5 * VEHICLE_WIDTH - 0.5 * LANE_WIDTH
        )  # the ego's lat when its body enters lane 1
        both = [
            s["time"]
            for s in trace
            if s["ego"]["y"] > entry and s["vehicles"]["Oc"]["y"] < 1.5 * LANE_WIDTH + 0.5 * VEHICLE_WIDTH
        ]
        assert both and both[0] <= t_change + duration, seed
        hits += metrics["collision"] and metrics["collision_with"] == "Oc"
        # Any collision happens while Oc moves sideways, mid-change, never before or after.
        assert not metrics["collision"] or t_change < metrics["collision_time"] <= t_change + duration
    assert hits >= 6  # an ego that commits at the start and never reverses is hit almost every time
