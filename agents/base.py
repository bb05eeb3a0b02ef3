"""The interface every decision maker implements (README, The agents).

An agent is built from an env only to read its static config and spaces; it decides from the
observation (and from ``info`` only what the observation also carries), never from the
simulator's objects.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import Any

import gymnasium as gym
import numpy as np


def static_config(env: gym.Env) -> dict:
    """The env's config dict (static parameters: lane width, d_safe, t_qlc, costs, ...)."""
    config = getattr(env.unwrapped, "config", None)
    if not isinstance(config, dict):
        raise ValueError(
            f"env: expected an hmdp-lane-change env with a config dict, got {type(env.unwrapped).__name__}"
        )
    return config


class Agent(ABC):
    """A policy over the env's five modes.

    :param env: the environment the agent will act in (read for config and spaces only)
    """

    name: str = "agent"

    def __init__(self, env: gym.Env) -> None:
        self.config = static_config(env)
        self.observation_space = env.observation_space
        self.action_space = env.action_space
        self.diagnostics: dict[str, Any] = {}

    def reset(self, seed: int | None = None) -> None:
        """Start a new episode; ``seed`` seeds any randomness the agent has."""
        self.diagnostics = {}

    @abstractmethod
    def act(self, obs: np.ndarray, info: dict | None = None) -> int:
        """The mode (0..4) to request next."""
