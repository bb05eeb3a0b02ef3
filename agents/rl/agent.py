"""Learning baselines as agents: stable-baselines3 DQN and PPO, sb3-contrib MaskablePPO.

:class:`RLAgent` runs a trained model behind the :class:`agents.base.Agent` interface, through the
same observation transform as training (:class:`agents.rl.observation.ModelInput`), on the
features the model was trained on (its config's ``observation`` layout)
MaskablePPO acts with the HMDP's action mask (the modes the transition function f allows); DQN
and PPO act without it, and a request f does not allow keeps the mode (the env's rule). Greedy
actions of an MLP policy come from :class:`agents.rl.policy_network.PolicyNetwork` (the model's
weights evaluated in a fixed order, the same on every machine); sampled ones, and those of other
policies, from the model itself.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from agents.base import Agent
from agents.rl.loading import ALGOS, default_model_path, load_model, training_config
from agents.rl.observation import (
    ModelInput,
    ObservationLayout,
    check_env_space,
    mask_from_observation,
)
from agents.rl.policy_network import fixed_order_network
from hmdp_gym.hmdp import Mode


class RLAgent(Agent):
    """A trained stable-baselines3 model as an :class:`agents.base.Agent`.

    :param env: the env the agent acts in (read for its spaces and config only)
    :param algo: ``"dqn"``, ``"ppo"`` or ``"maskable-ppo"``
    :param model_path: a model zip saved by ``hmdp-train``; None loads the shipped model
    :param deterministic: act greedily (True) or sample from the policy

    ``training_config`` holds the config the model was trained with (the JSON next to it), or None.
    """

    def __init__(
        self, env: gym.Env, algo: str, model_path: str | Path | None = None, deterministic: bool = True
    ) -> None:
        super().__init__(env)
        if algo not in ALGOS:
            raise ValueError(f"algo: unknown algorithm {algo!r}, expected one of {list(ALGOS)}")
        self.algo = algo
        self.name = algo
        self.deterministic = bool(deterministic)
        self.model_path = Path(model_path) if model_path is not None else default_model_path(algo)
        self.training_config = training_config(self.model_path)
        self.model, layout = load_model(
            self.model_path, algo, env.observation_space, env.action_space, self.training_config
        )
        self._init_input(layout)

    @classmethod
    def from_model(cls, env: gym.Env, algo: str, model: Any, deterministic: bool = True) -> RLAgent:
        """Wrap an in-memory model (used by the training script's evaluation)."""
        agent = cls.__new__(cls)
        Agent.__init__(agent, env)
        agent.algo, agent.name, agent.deterministic = algo, algo, bool(deterministic)
        agent.model_path = None
        agent.model = model
        agent.training_config = None
        agent._init_input(ObservationLayout.current(check_env_space(env.observation_space)))
        return agent

    def _init_input(self, layout: ObservationLayout) -> None:
        self.model_input = ModelInput(layout)
        self.masked = self.algo == "maskable-ppo"
        self.network = fixed_order_network(self.model)

    def reset(self, seed: int | None = None) -> None:
        """Start an episode. When not deterministic, ``seed`` seeds the sampling.

        Sampling uses the global torch / numpy RNGs (stable-baselines3's ``set_random_seed``), so
        a deterministic agent leaves them alone.
        """
        super().reset(seed)
        if seed is not None and not self.deterministic:
            self.model.set_random_seed(seed)

    def act(self, obs: np.ndarray, info: dict | None = None) -> int:
        """The mode to request next; MaskablePPO only ever picks a mode that f allows.

        :raises ValueError: ``obs`` is not of the env's shape or holds a NaN or infinity (named)
        """
        start = time.perf_counter()
        obs = self.checked(obs)
        mask = self.env_mask(obs, info) if self.masked else None
        action = self.predict(obs, mask)
        self.diagnostics = {
            "action": action,
            "mode": Mode(action).label,
            "masked": self.masked,
            "decision_time_s": time.perf_counter() - start,
        }
        if mask is not None:
            self.diagnostics["action_mask"] = mask.tolist()
        return action

    @staticmethod
    def env_mask(obs: np.ndarray, info: dict | None) -> np.ndarray:
        """The env's action mask: ``info["action_mask"]``, or rebuilt from the observation."""
        mask = info.get("action_mask") if info else None
        return mask_from_observation(obs) if mask is None else np.asarray(mask, dtype=bool)

    def predict(self, obs: np.ndarray, mask: np.ndarray | None) -> int:
        """The model's mode for a checked raw observation, among ``mask`` if one is given."""
        x = self.model_input(obs)
        if self.deterministic and self.network is not None:
            return self.network.action(x, mask)
        if mask is None:
            action, _ = self.model.predict(x, deterministic=self.deterministic)
        else:
            action, _ = self.model.predict(x, deterministic=self.deterministic, action_masks=mask)
        return int(np.asarray(action).reshape(()))
