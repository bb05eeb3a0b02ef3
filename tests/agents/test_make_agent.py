"""make_agent: keyword errors that list what an agent accepts, JSON diagnostics, checked RL input."""

from __future__ import annotations

import json

import numpy as np
import pytest

from agents import AGENT_NAMES, MODEL_AGENTS, REGISTRY, AgentKeywordError, AgentSpec, make_agent
from agents.base import Agent
from hmdp_gym import observation


def test_an_unknown_keyword_lists_every_keyword_the_planner_accepts(env):
    with pytest.raises(AgentKeywordError) as error:
        make_agent("hmdp-mpc", env, horizn=3)
    message = str(error.value)
    assert message.startswith("horizn: unknown keyword argument; agent 'hmdp-mpc' accepts ")
    for keyword in (
        "horizon",
        "prediction",
        "rollout_steps",
        "costs",
        "interval_duration",
        "d_safe",
        "t_qlc",
    ):
        assert keyword in message, keyword


def test_a_keyword_of_another_agent_is_named_not_a_raw_type_error(env):
    with pytest.raises(
        ValueError, match=r"^model_path: unknown keyword argument; agent 'rule-based' accepts t_qlc, d_safe$"
    ):
        make_agent("rule-based", env, model_path="runs/dqn/model.zip")
    with pytest.raises(TypeError, match="model_path"):  # what Python says for an unexpected keyword, too
        make_agent("rule-based", env, model_path="runs/dqn/model.zip")


def test_a_bad_value_of_a_known_keyword_keeps_its_own_message(env):
    with pytest.raises(ValueError, match=r"^horizon: expected an integer in 1\.\.6, got 9$"):
        make_agent("hmdp-mpc", env, horizon=9)


class _Toy(Agent):
    def __init__(self, env, speed_up: bool = False, *, patience: int = 3) -> None:
        super().__init__(env)

    def act(self, obs, info=None) -> int:
        return 0


class _ToySpec(AgentSpec):
    def agent_class(self, name: str | None = None) -> type[Agent]:
        return _Toy


def test_a_new_agent_gets_the_keyword_check_from_its_signature(env, monkeypatch):
    monkeypatch.setitem(REGISTRY, "toy", _ToySpec("tests:_Toy", "a toy"))
    assert isinstance(make_agent("toy", env, patience=1), _Toy)
    with pytest.raises(
        AgentKeywordError,
        match=r"^patiense: unknown keyword argument; agent 'toy' accepts speed_up, patience$",
    ):
        make_agent("toy", env, patiense=1)


@pytest.mark.parametrize("name", AGENT_NAMES)
def test_diagnostics_are_json_serialisable(name, env):
    if name in MODEL_AGENTS:
        pytest.importorskip("stable_baselines3")
    agent = make_agent(name, env)
    obs, info = env.reset(seed=3)
    agent.reset(seed=3)
    for _ in range(4):
        obs, _, terminated, truncated, info = env.step(agent.act(obs, info))
        written = json.loads(json.dumps(agent.diagnostics))
        assert written.keys() == agent.diagnostics.keys() and "decision_time_s" in written
        if terminated or truncated:
            break


@pytest.mark.parametrize("name", MODEL_AGENTS)
def test_rl_agents_reject_a_nan_or_a_wrongly_shaped_observation(name, env):
    pytest.importorskip("stable_baselines3")
    agent = make_agent(name, env)
    obs, info = env.reset(seed=0)
    bad = obs.copy()
    dx = observation.N_EGO + observation.VEHICLE_FEATURES.index("dx")  # the first vehicle's dx
    bad[dx] = np.nan
    with pytest.raises(
        ValueError, match=rf"^obs\[{dx}\] \(vehicle 0 dx\): expected a finite number, got nan$"
    ):
        agent.act(bad, info)
    bad[dx], bad[1] = obs[dx], np.inf
    with pytest.raises(ValueError, match=r"^obs\[1\] \(speed\): expected a finite number, got inf$"):
        agent.act(bad, info)
    (size,) = env.observation_space.shape
    with pytest.raises(ValueError, match=rf"^obs: expected shape \({size},\), got \({size - 1},\)$"):
        agent.act(obs[:-1], info)
    assert 0 <= agent.act(obs, info) < 5
