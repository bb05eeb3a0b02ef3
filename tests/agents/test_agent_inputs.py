"""Bad inputs to the agents and the shield: one check of the observation for every agent, modes and
masks checked like the env checks its action."""

from __future__ import annotations

import numpy as np
import pytest

from agents import MODEL_AGENTS, make_agent
from agents.rl.shield import Shield, ShieldedEnv
from hmdp_gym import observation

PLANNERS = ("hmdp-mpc", "hmdp-mpc-safe", "rule-based", "idm-mobil")
K = 8  # vehicles_count of the default env
OBS_SIZE = observation.observation_size(K)


@pytest.fixture(scope="module")
def first(env):
    obs, info = env.reset(seed=5)
    return obs, info


@pytest.mark.parametrize("name", [*PLANNERS, "dqn", "maskable-ppo-shielded"])
@pytest.mark.parametrize("size", [OBS_SIZE - 6, OBS_SIZE + 6])
def test_every_agent_refuses_an_observation_of_another_length(name, size, env, first):
    if name in MODEL_AGENTS:
        pytest.importorskip("stable_baselines3")
    agent = make_agent(name, env)
    agent.reset(seed=0)
    obs = np.zeros(size)
    with pytest.raises(ValueError, match=rf"^obs: expected shape \({OBS_SIZE},\), got \({size},\)$"):
        agent.act(obs, first[1])


@pytest.mark.parametrize("name", [*PLANNERS, "dqn"])
@pytest.mark.parametrize("dtype", [np.int64, np.int32, np.float16, bool])
def test_every_agent_refuses_an_observation_that_is_not_float64_or_float32(name, dtype, env, first):
    if name in MODEL_AGENTS:
        pytest.importorskip("stable_baselines3")
    agent = make_agent(name, env)
    agent.reset(seed=0)
    with pytest.raises(
        ValueError, match=rf"^obs: expected an array of float64 or float32 .*, got {np.dtype(dtype)}$"
    ):
        agent.act(first[0].astype(dtype), first[1])


@pytest.mark.parametrize("name", PLANNERS)
def test_a_float32_observation_is_accepted(name, env):
    agent = make_agent(name, env)
    obs, info = env.reset(seed=11)
    agent.reset(seed=0)
    mode = agent.act(obs.astype(np.float32), info)
    assert 0 <= mode < 5 and info["action_mask"][mode]


@pytest.mark.parametrize("action", [7, -1, 2.5, "x", True, None])
def test_the_shielded_env_checks_the_action_as_the_env_does(action, make_env):
    plain, shielded = make_env(), ShieldedEnv(make_env())
    plain.reset(seed=0)
    shielded.reset(seed=0)
    with pytest.raises(ValueError) as from_env:
        plain.step(action)
    with pytest.raises(ValueError) as from_shield:
        shielded.step(action)
    assert str(from_shield.value) == str(from_env.value)
    assert str(from_env.value) == f"action: expected an integer mode in 0..4, got {action!r}"


def test_the_shield_refuses_a_mask_that_is_not_one_boolean_per_mode(env, first):
    obs, info = first
    shield = Shield(env)
    with pytest.raises(
        ValueError, match=r"^env_mask: expected one entry per mode, shape \(5,\), got shape \(2,\)$"
    ):
        shield.decide(obs, np.ones(2, dtype=bool))
    with pytest.raises(
        ValueError, match=r"^env_mask: expected booleans \(or 0 / 1\), got \[2, 0, 0, 0, 0\]$"
    ):
        shield.decide(obs, np.array([2, 0, 0, 0, 0]))
    with pytest.raises(ValueError, match="^obs: expected shape"):
        shield.decide(obs[: OBS_SIZE - 6], info["action_mask"])


@pytest.mark.parametrize("request_", [7, -1, 2.5, "x"])
def test_the_shield_refuses_a_request_that_is_not_a_mode(request_, env, first):
    shield = Shield(env)
    shield.decide(*first[:1], first[1]["action_mask"])
    with pytest.raises(ValueError, match=rf"^action: expected an integer mode in 0\.\.4, got {request_!r}$"):
        shield.apply(request_)
    # no request: a mode the shield allows, or its fallback where it allows none (at this first
    # observation the sensed accelerations of the target lane are about -9 m/s², and under the
    # MPC's measured tracking bounds no mode is verified)
    allowed = np.flatnonzero(shield.decision.mask)
    assert shield.apply(None) in (allowed if len(allowed) else [shield.decision.fallback])
