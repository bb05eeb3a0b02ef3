"""The interface every decision maker implements (the manual's Agents page).

An agent is built from an env only to read its static config and spaces; it decides from the
observation (and from ``info`` only what the observation also carries), never from the
simulator's objects.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import Any

import gymnasium as gym
import numpy as np

from hmdp_gym import observation

OBSERVATION_DTYPES = (np.float64, np.float32)
"""The element types an agent's ``act`` accepts (the env's observation is float64): integers
would round the positions and speeds the agents decide on."""


def json_native(value: Any) -> Any:
    """``value`` with numpy scalars and arrays turned into Python numbers and lists, tuples into
    lists, recursively: what ``json.dumps`` can write."""
    if isinstance(value, dict):
        return {key: json_native(item) for key, item in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_native(item) for item in value]
    if isinstance(value, np.ndarray):
        return json_native(value.tolist())
    if isinstance(value, np.generic):
        return value.item()
    return value


def feature_name(index: int) -> str:
    """The name of entry ``index`` of an observation, e.g. ``"speed"`` or ``"vehicle 0 dx"``."""
    if index < observation.N_EGO:
        return observation.EGO_FEATURES[index]
    row, column = divmod(index - observation.N_EGO, observation.N_VEHICLE)
    return f"vehicle {row} {observation.VEHICLE_FEATURES[column]}"


def check_observation(obs: object, space: gym.Space) -> np.ndarray:
    """``obs`` as a float64 array if it is a float64 or float32 array (or a sequence of floats) of
    the shape of ``space`` with only finite entries: the one check of every agent's input.

    :raises ValueError: naming the element type, the shape, or the first entry that is NaN or infinite
    """
    array = np.asarray(obs)
    if array.dtype not in OBSERVATION_DTYPES:
        raise ValueError(
            f"obs: expected an array of float64 or float32 (the env's observation is float64), got {array.dtype}"
        )
    array = array.astype(np.float64, copy=False)
    if array.shape != space.shape:
        raise ValueError(f"obs: expected shape {space.shape}, got {array.shape}")
    bad = np.flatnonzero(~np.isfinite(array))
    if len(bad):
        index = int(bad[0])
        raise ValueError(
            f"obs[{index}] ({feature_name(index)}): expected a finite number, got {float(array[index])!r}"
        )
    return array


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

    ``diagnostics`` is a dict about the last decision; whatever an agent stores there is kept in
    JSON's types (:func:`json_native`), so ``json.dumps(agent.diagnostics)`` always works.
    """

    name: str = "agent"

    def __init__(self, env: gym.Env) -> None:
        self.config = static_config(env)
        self.observation_space = env.observation_space
        self.action_space = env.action_space
        self.diagnostics: dict[str, Any] = {}

    @property
    def diagnostics(self) -> dict[str, Any]:
        return self._diagnostics

    @diagnostics.setter
    def diagnostics(self, value: dict[str, Any]) -> None:
        self._diagnostics = json_native(value)

    def reset(self, seed: int | None = None) -> None:
        """Start a new episode; ``seed`` seeds any randomness the agent has."""
        self.diagnostics = {}

    def checked(self, obs: object) -> np.ndarray:
        """``obs`` as float64 if it fits the env's observation space (:func:`check_observation`)."""
        return check_observation(obs, self.observation_space)

    @abstractmethod
    def act(self, obs: np.ndarray, info: dict | None = None) -> int:
        """The mode (0..4) to request next."""
