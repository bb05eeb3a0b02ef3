"""HMDP-MPC and the rule-based agent: the paper's timeline, the theorems, safety properties."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

import hmdp_gym  # noqa: F401  (registers the env)
from agents import make_agent
from agents.evaluation.rollout import run_episode
from hmdp_gym import hmdp, observation
from hmdp_gym.hmdp import Mode
from hmdp_gym.observation import decode
from hmdp_gym.scenarios import nominal_scenario, traffic_settings


def play(agent_name: str, config: dict, seed: int = 0, **agent_kwargs):
    """Run one episode; returns (infos, diagnostics per decision, observations), infos and
    observations from the reset on."""
    env = gym.make("hmdp-lane-change-v0", config=config)
    episode = run_episode(env, make_agent(agent_name, env, **agent_kwargs), seed)
    env.close()
    infos = [episode.reset_info] + [step.info for step in episode.steps]
    observations = [step.obs for step in episode.steps] + [episode.obs]
    return infos, [step.diagnostics for step in episode.steps], observations


# ----------------------------------------------------------------------------- the paper's case study
PAPER_TIMELINE = [  # (time [s], s(t), a(t)) in the env's time convention (docs/environment.md, info)
    (0.4, "QLC", "Initiate"),
    (0.8, "QLC", "Maintain"),
    (1.2, "Return", "Abandon"),
    (1.6, "Return", "Maintain"),
    (2.0, "QLC", "Initiate"),
]


@pytest.fixture(scope="module")
def paper_runs():
    config = {"scenario": "paper", "after_goal": "agent"}
    return {name: play(name, config) for name in ("hmdp-mpc", "rule-based")}


def test_paper_timeline_is_the_papers(paper_runs):
    infos, _, _ = paper_runs["hmdp-mpc"]
    by_time = {round(info["time"], 6): info for info in infos}
    for t, mode, action in PAPER_TIMELINE:
        assert (by_time[t]["mode"], by_time[t]["hmdp_action"]) == (mode, action), f"t = {t} s"
    # No other Abandon, the goal within 11 s, no collision.
    assert [i["time"] for i in infos if i["hmdp_action"] == "Abandon"] == [1.2]
    final = infos[-1]
    assert final["metrics"]["success"] and not final["metrics"]["collision"]
    assert final["metrics"]["time_to_goal"] <= 11.0


def test_rule_based_never_returns_and_comes_closer_to_ob(paper_runs):
    rule_infos, _, _ = paper_runs["rule-based"]
    hmdp_infos, _, _ = paper_runs["hmdp-mpc"]
    assert all(info["mode"] != "Return" for info in rule_infos)
    assert rule_infos[1]["hmdp_action"] == "Initiate"
    rule_gap = rule_infos[-1]["metrics"]["min_gap_rear_during_change"]
    hmdp_gap = hmdp_infos[-1]["metrics"]["min_gap_rear_during_change"]
    d_safe = 15.0  # the paper's safe distance [m]
    assert rule_gap < d_safe < hmdp_gap  # the rule-based agent comes within it while over the line


# ----------------------------------------------------------------------------- theorems (paper section 4)
def check_theorems(infos, diagnostics, observations, costs) -> None:
    """Theorem 1 (recursive feasibility), Theorem 2 (V*_N decreases by J) and the goal."""
    for k in range(len(diagnostics)):
        assert diagnostics[k]["feasible"], f"Theorem 1: decision {k} infeasible"
    for k in range(len(diagnostics) - 1):
        scene = decode(observations[k])
        at_goal = scene.mode == Mode.CRUISE and scene.ref_lane == 1
        if at_goal:
            break
        stage = hmdp.mode_cost(scene.mode, at_goal, costs)
        v_k, v_next = diagnostics[k]["value"], diagnostics[k + 1]["value"]
        assert v_next - v_k <= -stage + 1e-9, f"Theorem 2 at decision {k}: {v_k} -> {v_next}"
    assert infos[-1]["success"], "the goal is reached"


# The theorems are about reaching the goal; what follows it is not the HMDP's (the nominal scenarios'
# scripted vehicles react to nothing, so one may rear-end the ego after the goal).
THEOREM_CONFIG = {"low_level": "ideal", "after_goal": "terminate", "emergency_braking": False}


def test_theorems_hold_on_nominal_scenarios():
    config = {"scenario": "nominal", **THEOREM_CONFIG}
    costs = dict(hmdp.DEFAULT_COSTS)
    for seed in range(50):
        infos, diagnostics, observations = play("hmdp-mpc", config, seed=seed)
        assert diagnostics[0]["feasible"], f"seed {seed}: the generator drew an infeasible start"
        check_theorems(infos, diagnostics, observations, costs)


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    ego_speed=st.floats(18.0, 30.0),
    or_x=st.floats(120.0, 200.0),
    ob_gap=st.floats(2.0, 45.0),
    og_gap=st.floats(2.0, 70.0),
    ob_dv=st.floats(-6.0, 0.0),
    og_dv=st.floats(0.0, 6.0),
    ob_acc=st.floats(-0.4, 0.4),
    og_acc=st.floats(-0.4, 0.4),
)
def test_theorems_property(ego_speed, or_x, ob_gap, og_gap, ob_dv, og_dv, ob_acc, og_acc):
    duration = 15.0

    def profile(v0, acc):
        return [[0.0, v0], [duration, max(v0 + acc * duration, 1.0)]]

    scenario = {
        "ego": {"lane": "right", "x": 0.0, "speed": ego_speed},
        "vehicles": [
            {"name": "Or", "lane": "right", "x": or_x, "speed": 0.0, "behavior": "profile"},
            {
                "name": "Ob",
                "lane": "left",
                "x": -5.0 - ob_gap,
                "speed": profile(ego_speed + ob_dv, ob_acc),
                "behavior": "profile",
            },
            {
                "name": "Og",
                "lane": "left",
                "x": 5.0 + og_gap,
                "speed": profile(ego_speed + og_dv, og_acc),
                "behavior": "profile",
            },
        ],
        "duration": duration,
    }
    infos, diagnostics, observations = play("hmdp-mpc", {"scenario": scenario, **THEOREM_CONFIG})
    assume(diagnostics[0]["feasible"])  # the theorems start from a feasible first decision
    check_theorems(infos, diagnostics, observations, dict(hmdp.DEFAULT_COSTS))


def test_nominal_generator_is_seeded():
    a = nominal_scenario(np.random.default_rng(3))
    b = nominal_scenario(np.random.default_rng(3))
    c = nominal_scenario(np.random.default_rng(4))
    assert a == b and a != c


# ----------------------------------------------------------------------------- safety and robustness
@pytest.mark.parametrize("prediction", ["constant-acceleration", "interval"])
def test_planner_never_requests_a_masked_mode(prediction):
    config = {"scenario": "random", "low_level": "ideal"}
    for seed in range(12):
        infos, diagnostics, _ = play("hmdp-mpc", config, seed=seed, prediction=prediction)
        assert not any(info["invalid_action"] for info in infos[1:]), f"seed {seed}"


def boxed_in_scenario() -> dict:
    """Or 12 m ahead (inside d_safe), target-lane vehicles alongside: nothing is feasible."""
    return {
        "ego": {"lane": "right", "x": 0.0, "speed": 20.0},
        "vehicles": [
            {"name": "Or", "lane": "right", "x": 17.0, "speed": 20.0, "behavior": "profile"},
            {"name": "Ob", "lane": "left", "x": -6.0, "speed": 20.0, "behavior": "profile"},
            {"name": "Og", "lane": "left", "x": 6.0, "speed": 20.0, "behavior": "profile"},
        ],
        "duration": 2.0,
    }


def test_infeasible_problem_gives_the_fallback():
    env = gym.make("hmdp-lane-change-v0", config={"scenario": boxed_in_scenario()})
    agent = make_agent("hmdp-mpc", env)
    obs, info = env.reset(seed=0)
    action = agent.act(obs, info)
    assert agent.diagnostics["fallback"] and not agent.diagnostics["feasible"]
    assert agent.diagnostics["value"] == float("inf")
    assert info["action_mask"][action]
    assert action != Mode.QLC  # alongside target-lane vehicles, a lane change is the least safe


def test_nan_observation_raises_a_clear_error():
    env = gym.make("hmdp-lane-change-v0", config={"scenario": "paper"})
    obs, info = env.reset(seed=0)
    obs = obs.copy()
    dy = observation.N_EGO + observation.VEHICLE_FEATURES.index("dy")
    obs[dy] = np.nan
    for name in ("hmdp-mpc", "rule-based"):  # the one input check of every agent
        agent = make_agent(name, env)
        with pytest.raises(
            ValueError, match=rf"^obs\[{dy}\] \(vehicle 0 dy\): expected a finite number, got nan$"
        ):
            agent.act(obs, info)


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"prediction": "oracle"}, "prediction"),
        ({"horizon": 0}, "horizon"),
        ({"acceleration_range": (1.0, 2.0)}, "acceleration_range"),
        ({"d_safe": -1.0}, "d_safe"),
        ({"t_qlc": "long"}, "t_qlc"),
        ({"rollout_steps": 0}, "rollout_steps"),
        ({"costs": {"c9": 1.0}}, "costs.c9"),
    ],
)
def test_bad_planner_arguments_name_the_field(kwargs, field):
    env = gym.make("hmdp-lane-change-v0", config={"scenario": "paper"})
    with pytest.raises(ValueError, match=field):
        make_agent("hmdp-mpc", env, **kwargs)


def test_unknown_agent_name():
    env = gym.make("hmdp-lane-change-v0", config={"scenario": "paper"})
    with pytest.raises(ValueError, match="unknown agent 'oracle'"):
        make_agent("oracle", env)


def test_planner_ignores_the_simulator():
    """Same observation, same decision: an agent whose env is a different one decides alike."""
    env_a = gym.make("hmdp-lane-change-v0", config={"scenario": "paper"})
    env_b = gym.make("hmdp-lane-change-v0", config={"scenario": "random"})
    obs, info = env_a.reset(seed=0)
    env_b.reset(seed=5)
    a = make_agent("hmdp-mpc", env_a).act(obs, info)
    b = make_agent("hmdp-mpc", env_b).act(obs, info)
    assert a == b


@pytest.mark.parametrize("setting", traffic_settings())
def test_interval_planner_has_no_collision_in_any_traffic_setting(setting):
    """One seeded episode per setting here; the 500-episode figure is the benchmark's."""
    config = {"scenario": "random", "traffic_settings": setting}
    infos, _, _ = play("hmdp-mpc", config, seed=7, prediction="interval")
    assert not infos[-1]["metrics"]["collision"]


# ----------------------------------------------------------------------------- vehicle sizes
def _first_decision(agent_name: str, ob_length: float, ob_x: float, ob_speed: float) -> Mode:
    """The first mode an agent requests with a stopped Or far ahead and Ob behind in the target lane."""
    scenario = {
        "ego": {"x": 0.0, "speed": 25.0},
        "vehicles": [
            {"name": "Or", "lane": "right", "x": 120.0, "speed": 0.0, "behavior": "profile"},
            {
                "name": "Ob",
                "lane": "left",
                "x": ob_x,
                "speed": ob_speed,
                "behavior": "profile",
                "length": ob_length,
            },
        ],
    }
    env = gym.make("hmdp-lane-change-v0", config={"scenario": scenario, "low_level": "ideal"})
    obs, info = env.reset(seed=0)
    mode = Mode(make_agent(agent_name, env).act(obs, info))
    env.close()
    return mode


def test_planners_measure_bumper_gaps_with_each_vehicles_length():
    # Ob 14 m behind (centres), 3 m/s faster: its MSS over the change is 3 m/s x 2.4 s = 7.2 m, which
    # a car's 9 m bumper gap clears and a 12 m truck's 5.5 m does not.
    assert _first_decision("rule-based", 5.0, -14.0, 28.0) == Mode.QLC
    assert _first_decision("rule-based", 12.0, -14.0, 28.0) == Mode.BRAKING
    # Ob 25 m behind at the ego's speed: C2 (gap > d_safe = 15 m) holds for a car (20 m), not for
    # a 16 m truck (14.5 m).
    assert _first_decision("hmdp-mpc", 5.0, -25.0, 25.0) == Mode.QLC
    assert _first_decision("hmdp-mpc", 16.0, -25.0, 25.0) != Mode.QLC
