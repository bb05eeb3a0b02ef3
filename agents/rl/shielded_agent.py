"""``maskable-ppo-shielded``: a MaskablePPO that acts behind the shield (:mod:`agents.rl.shield`).

The model chooses among the modes the shield allows (the env's mask AND the modes ``hmdp-mpc-safe``'s
safety check finds safe); a choice outside them is replaced; when the shield allows none, the
agent takes the safe planner's fallback and says so (``diagnostics["fallback"]``, and
``diagnostics["shield"]``: the safe modes, the request, whether it was replaced, the fallback's
source).
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from agents.rl.agent import RLAgent
from agents.rl.loading import SHIELDED, default_model_path
from agents.rl.shield import Shield
from hmdp_gym.hmdp import Mode


class ShieldedRLAgent(RLAgent):
    """A MaskablePPO model behind a :class:`agents.rl.shield.Shield`.

    :param env: the env the agent acts in (read for its spaces and config only)
    :param model_path: a MaskablePPO zip saved by ``hmdp-train``; None loads the shipped model
        (trained with the shield in the loop, ``hmdp-train --shield``)
    :param deterministic: act greedily (True) or sample from the policy
    """

    name = SHIELDED

    def __init__(
        self, env: gym.Env, model_path: str | Path | None = None, deterministic: bool = True
    ) -> None:
        path = default_model_path(SHIELDED) if model_path is None else model_path
        super().__init__(env, "maskable-ppo", path, deterministic)
        self.name = SHIELDED
        self.shield = Shield(env)

    @classmethod
    def from_model(cls, env: gym.Env, algo: str, model: Any, deterministic: bool = True) -> ShieldedRLAgent:
        """Wrap an in-memory MaskablePPO model (the training script's validation) behind a shield."""
        agent = super().from_model(env, algo, model, deterministic)
        agent.name, agent.shield = SHIELDED, Shield(env)
        return agent

    def reset(self, seed: int | None = None) -> None:
        super().reset(seed)
        self.shield.reset()

    def act(self, obs: np.ndarray, info: dict | None = None) -> int:
        """The mode to execute: the model's choice among the shield's modes, or the fallback.

        :raises ValueError: ``obs`` is not of the env's shape or holds a NaN or infinity (named)
        """
        start = time.perf_counter()
        obs = self.checked(obs)
        decision = self.shield.decide(obs, self.env_mask(obs, info))
        requested = None if decision.empty else self.predict(obs, decision.mask)
        mode = self.shield.apply(requested)
        self.diagnostics = {
            "action": mode,
            "mode": Mode(mode).label,
            "masked": True,
            "fallback": decision.empty,
            "shield": decision.to_dict(),
            "decision_time_s": time.perf_counter() - start,
        }
        return mode
