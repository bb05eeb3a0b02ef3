"""The shield: no mode the safety check rejects reaches the env; the fallback when none is left."""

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
from agents.rl.shield import Shield, ShieldedEnv
from hmdp_gym.hmdp import Mode
from hmdp_gym.scenarios import adversarial_kinds


class _Recorder(gym.Wrapper):
    """Records, before each step, the observation, the env's mask and the mode the env is sent."""

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        self.sent: list[tuple[np.ndarray, np.ndarray, int]] = []

    def reset(self, **kwargs):
        self.obs, self.info = self.env.reset(**kwargs)
        return self.obs, self.info

    def step(self, action):
        self.sent.append((self.obs, self.info["action_mask"], int(action)))
        self.obs, reward, terminated, truncated, self.info = self.env.step(action)
        return self.obs, reward, terminated, truncated, self.info


@settings(max_examples=6, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    scenario=st.sampled_from(["random", "adversarial"]),
    seed=st.integers(0, 2**31 - 1),
    requests=st.lists(st.integers(0, 4), min_size=40, max_size=40),
)
def test_the_shield_never_lets_a_rejected_mode_through(scenario, seed, requests):
    recorder = _Recorder(gym.make(hmdp_gym.ENV_ID, config={"scenario": scenario}))
    env = ShieldedEnv(recorder)
    check = FailSafeCheck.from_config(env.unwrapped.config)  # the same check, run independently
    env.reset(seed=seed)
    done, i = False, 0
    while not done:
        mask = env.action_masks()
        _, _, terminated, truncated, info = env.step(requests[i % len(requests)])
        obs, env_mask, sent = recorder.sent[-1]
        safe, _ = check.safe_modes(obs)
        allowed = safe & env_mask
        if allowed.any():
            assert allowed[sent] and np.array_equal(mask, allowed)
            assert info["shield"]["replaced"] == (requests[i % len(requests)] != sent)
        else:  # nothing is safe: the one mode offered is the fallback, and that is what was sent
            assert info["shield"]["fallback"] and np.flatnonzero(mask).tolist() == [sent]
        done, i = terminated or truncated, i + 1


class _ScriptedCheck:
    """A stand-in safety check: the safe modes and fallbacks of each decision, in turn."""

    def __init__(self, answers: list[tuple[list[int], list[list[int]]]]) -> None:
        self.answers = iter(answers)

    def safe_modes(self, obs):
        safe, fallbacks = next(self.answers)
        mask = np.zeros(5, dtype=bool)
        mask[safe] = True
        return mask, fallbacks


def test_a_rejected_request_is_replaced_and_with_no_safe_mode_the_safe_planner_decides(env):
    obs, _ = env.reset(seed=4)
    every = np.ones(5, dtype=bool)
    fallbacks = [[], [1, 1], [4, 0], [], []]  # after a QLC: Return, then Cruise
    shield = Shield(env, _ScriptedCheck([([0, 1, 2], fallbacks), ([], [[]] * 5)]))
    shield.decide(obs, every)
    assert shield.apply(3) == 0  # rejected: replaced by the lowest-numbered safe mode
    assert shield.decision.to_dict() == {
        "safe_modes": [0, 1, 2],
        "requested": 3,
        "mode": 0,
        "replaced": True,
        "fallback": False,
        "fallback_source": None,
    }
    decision = shield.decide(obs, every)  # no safe mode: the planner's last resort, planned afresh
    planner = make_agent("hmdp-mpc-safe", env)
    assert (decision.fallback, decision.source) == (planner.act(obs), "hmdp-mpc-safe")
    assert np.flatnonzero(decision.choices).tolist() == [decision.fallback]
    assert shield.apply(3) == decision.fallback and shield.decision.to_dict()["fallback"]


class _RejectedModeModel:
    """A stub policy that always asks for a mode outside the mask it is given (one the shield or
    the env rejects), whenever there is one."""

    def __init__(self) -> None:
        self.asked = 0

    def predict(self, x, deterministic=True, action_masks=None):
        rejected = np.flatnonzero(~np.asarray(action_masks, dtype=bool))
        self.asked += len(rejected) > 0
        return (int(rejected[-1]) if len(rejected) else int(Mode.ACCELERATION)), None


@pytest.mark.parametrize("kind", adversarial_kinds())
def test_the_shielded_agent_never_collides_on_the_adversarial_families_whatever_its_model_asks(kind):
    pytest.importorskip("sb3_contrib")
    from agents.rl.shielded_agent import ShieldedRLAgent

    env = gym.make(hmdp_gym.ENV_ID, config={"scenario": "adversarial", "adversarial_kinds": [kind]})
    model = _RejectedModeModel()
    agent = ShieldedRLAgent.from_model(env, "maskable-ppo", model)
    replaced = 0
    for seed in range(4):
        episode = run_episode(env, agent, seed)
        assert not episode.info["crashed"], (kind, seed)
        assert episode.masked_requests == 0 and episode.invalid_requests == 0
        replaced += sum(step.diagnostics["shield"]["replaced"] for step in episode.steps)
    assert model.asked > 0 and replaced == model.asked


def test_the_training_env_masks_with_the_shield(env):
    pytest.importorskip("stable_baselines3")
    from agents.training.trainer import make_env

    shielded = make_env({"scenario": "adversarial"}, shield=True)
    obs, _ = shielded.reset(seed=2)
    inner = shielded.get_wrapper_attr("shield")
    assert np.array_equal(shielded.get_wrapper_attr("action_masks")(), inner.decision.choices)
    plain = make_env({"scenario": "adversarial"})
    plain.reset(seed=2)
    assert np.array_equal(plain.get_wrapper_attr("action_masks")(), plain.unwrapped.action_masks())


@pytest.mark.slow
@pytest.mark.parametrize(("setting", "index"), [("dense-sudden-stopped", 0), ("medium-moderate-stopped", 40)])
def test_the_shielded_agent_s_known_collisions_under_the_mpc_low_level_are_gone(setting, index):
    """The committed run's two collisions of ``maskable-ppo-shielded`` (random suite, seed 0): the
    check modelled the ideal low level while the MPC lagged its lateral reference (so its
    emergency brake watched the car beside, not the stopped one ahead) and swerved round the
    stopped car at its safety ellipse; it now bounds the MPC's tracking errors."""
    pytest.importorskip("sb3_contrib")
    from agents.evaluation.runner import play
    from agents.evaluation.tasks import EpisodeTask, episode_seed

    seed = episode_seed(0, "random", setting, index)
    task = EpisodeTask("maskable-ppo-shielded", "random", setting, index, seed, low_level="mpc")
    _, episode, env = play(task)
    env.close()
    assert seed == {"dense-sudden-stopped": 2717816228}.get(setting, seed)
    assert not episode.metrics["collision"], episode.metrics
