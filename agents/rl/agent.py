"""Learning baselines: stable-baselines3 DQN and PPO, sb3-contrib MaskablePPO (DESIGN §4).

:class:`RLAgent` runs a trained model behind the :class:`agents.base.Agent` interface.
:class:`ScaledObservation` is the one observation transform shared by training
(:mod:`agents.training.run`) and acting, so a model always sees the inputs it was trained on:
the env's observation divided by :func:`hmdp_gym.observation.feature_scale`, as float32.

MaskablePPO acts with the HMDP's action mask (the modes the transition function f allows);
DQN and PPO act without it, and a request f does not allow keeps the mode (the env's rule).
"""

from __future__ import annotations

import json
import time
import zipfile
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from agents.base import Agent
from hmdp_gym import hmdp, observation
from hmdp_gym.constants import COMPLETE_TOLERANCE
from hmdp_gym.hmdp import Mode

ALGOS = ("dqn", "ppo", "maskable-ppo")
MODELS_DIR = Path(__file__).resolve().parent / "models"
# The SB3 policy class each algorithm saves, to tell a PPO zip loaded as DQN from a good one.
POLICY_CLASSES = {
    "dqn": ("DQNPolicy",),
    "ppo": ("ActorCriticPolicy",),
    "maskable-ppo": ("MaskableActorCriticPolicy",),
}


class ModelLoadError(ValueError):
    """A model file is missing, not a stable-baselines3 model, or does not fit the env."""


def algo_class(algo: str) -> type:
    """The stable-baselines3 / sb3-contrib class of ``algo`` ("dqn", "ppo", "maskable-ppo")."""
    if algo not in ALGOS:
        raise ValueError(f"algo: unknown algorithm {algo!r}, expected one of {list(ALGOS)}")
    try:
        if algo == "dqn":
            from stable_baselines3 import DQN

            return DQN
        if algo == "ppo":
            from stable_baselines3 import PPO

            return PPO
        from sb3_contrib import MaskablePPO

        return MaskablePPO
    except ImportError as error:  # pragma: no cover - depends on the install
        raise ImportError(
            f"algo {algo!r} needs stable-baselines3 and sb3-contrib: pip install 'hmdp-gym[rl]' ({error})"
        ) from error


def default_model_path(algo: str) -> Path:
    """The shipped model of ``algo``: ``agents/models/{dqn,ppo,maskable_ppo}.zip``."""
    if algo not in ALGOS:
        raise ValueError(f"algo: unknown algorithm {algo!r}, expected one of {list(ALGOS)}")
    return MODELS_DIR / f"{algo.replace('-', '_')}.zip"


# --------------------------------------------------------------------------- observation wrapper
def scaled_observation_space(space: gym.Space) -> spaces.Box:
    """The observation space a model sees for an env observation space ``space``."""
    if not isinstance(space, spaces.Box) or len(space.shape) != 1:
        raise ValueError(f"observation_space: expected a flat Box from hmdp-lane-change-v0, got {space}")
    return spaces.Box(-np.inf, np.inf, shape=space.shape, dtype=np.float32)


def vehicles_count_of(space: gym.Space) -> int:
    """K, the number of vehicle rows in an observation space of the env."""
    size = int(np.prod(space.shape))
    k, rest = divmod(size - observation.N_EGO, observation.N_VEHICLE)
    if rest or k < 0:
        raise ValueError(
            f"observation_space: size {size} is not {observation.N_EGO} + {observation.N_VEHICLE}·K"
        )
    return k


def scale_observation(obs: np.ndarray, scale: np.ndarray) -> np.ndarray:
    """``obs / scale`` as float32 (works on a single observation or a batch)."""
    return (np.asarray(obs, dtype=np.float64) / scale).astype(np.float32)


class ScaledObservation(gym.ObservationWrapper):
    """Divide the observation by :func:`hmdp_gym.observation.feature_scale` (O(1) inputs, float32).

    ``action_masks()`` is forwarded from the unwrapped env, for sb3-contrib's MaskablePPO.
    """

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        self.scale = observation.feature_scale(vehicles_count_of(env.observation_space))
        self.observation_space = scaled_observation_space(env.observation_space)

    def observation(self, obs: np.ndarray) -> np.ndarray:
        return scale_observation(obs, self.scale)

    def action_masks(self) -> np.ndarray:
        return self.env.unwrapped.action_masks()


def mask_from_observation(obs: np.ndarray) -> np.ndarray:
    """The HMDP action mask derived from a raw (unscaled) observation, shape ``(5,)``.

    Same as ``env.unwrapped.action_masks()``: the mode and the lateral-path progress are in the
    observation, and the reference lane tells whether the ego is already in the target lane.
    """
    scene = observation.decode(obs)
    in_manoeuvre = scene.mode in (Mode.QLC, Mode.RETURN)
    lateral_complete = in_manoeuvre and scene.lc_elapsed >= scene.lc_duration - COMPLETE_TOLERANCE
    at_target = scene.ref_lane == 1 and scene.mode != Mode.RETURN
    return hmdp.allowed_modes(scene.mode, lateral_complete=lateral_complete, at_target=at_target)


# --------------------------------------------------------------------------- loading
def load_model(path: str | Path, algo: str, observation_space: gym.Space, action_space: gym.Space) -> Any:
    """Load a saved model of ``algo`` on the CPU and check it fits the env's spaces.

    :param observation_space: the env's (raw) observation space; the model must expect its scaled form
    :raises ModelLoadError: missing file, not a stable-baselines3 zip, another algorithm, or
        spaces that differ; the message names the file and what is wrong
    """
    path = Path(path)
    cls = algo_class(algo)
    if not path.exists():
        raise ModelLoadError(f"model file {path}: no such file")
    if not path.is_file():
        raise ModelLoadError(f"model file {path}: not a file")
    if not zipfile.is_zipfile(path):
        raise ModelLoadError(
            f"model file {path}: not a zip archive, so not a stable-baselines3 model (corrupted?)"
        )
    from stable_baselines3.common.save_util import load_from_zip_file

    try:
        with zipfile.ZipFile(path) as archive:
            names = set(archive.namelist())
            if "data" not in names or "policy.pth" not in names:
                raise ModelLoadError(
                    f"model file {path}: not a stable-baselines3 model (the zip has no 'data' and 'policy.pth')"
                )
            json.loads(archive.read("data").decode())
        data, _, _ = load_from_zip_file(path, device="cpu")
    except ModelLoadError:
        raise
    except Exception as error:  # a damaged archive fails in zipfile, json or torch
        raise ModelLoadError(
            f"model file {path}: corrupted stable-baselines3 model ({type(error).__name__}: {error})"
        ) from error
    policy = getattr(data.get("policy_class"), "__name__", str(data.get("policy_class")))
    if policy not in POLICY_CLASSES[algo]:
        other = [name for name, classes in POLICY_CLASSES.items() if policy in classes]
        hint = f" (it looks like a {other[0]} model)" if other else ""
        raise ModelLoadError(
            f"model file {path}: not a {algo} model: its policy is {policy}, expected {POLICY_CLASSES[algo][0]}{hint}"
        )
    _check_spaces(path, data, observation_space, action_space)
    try:
        model = cls.load(path, device="cpu")
    except Exception as error:
        raise ModelLoadError(
            f"model file {path}: cannot be loaded as {algo} ({type(error).__name__}: {error})"
        ) from error
    return model


def _check_spaces(path: Path, data: dict, observation_space: gym.Space, action_space: gym.Space) -> None:
    saved_obs, saved_act = data.get("observation_space"), data.get("action_space")
    if not isinstance(saved_obs, spaces.Box) or not isinstance(saved_act, spaces.Space):
        raise ModelLoadError(f"model file {path}: its observation or action space could not be read")
    expected_obs = scaled_observation_space(observation_space)
    if saved_obs.shape != expected_obs.shape:
        try:
            hint = f" (trained with vehicles_count={vehicles_count_of(saved_obs)}, the env has {vehicles_count_of(expected_obs)})"
        except ValueError:
            hint = ""
        raise ModelLoadError(
            f"model file {path}: incompatible observation space: the model expects shape {saved_obs.shape}, "
            f"the env gives {expected_obs.shape}{hint}"
        )
    if saved_act != action_space:
        raise ModelLoadError(
            f"model file {path}: incompatible action space: the model has {saved_act}, the env has {action_space}"
        )


def _training_config(model_path: Path) -> dict | None:
    """The training config saved next to a model (``NAME.json`` or the run's ``config.json``), if any."""
    for candidate in (model_path.with_suffix(".json"), model_path.parent / "config.json"):
        if candidate.is_file():
            try:
                return json.loads(candidate.read_text())
            except (OSError, json.JSONDecodeError):
                return None
    return None


# --------------------------------------------------------------------------- agent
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
        self.model = load_model(self.model_path, algo, env.observation_space, env.action_space)
        self.training_config = _training_config(self.model_path)
        self._init_scale()

    @classmethod
    def from_model(cls, env: gym.Env, algo: str, model: Any, deterministic: bool = True) -> RLAgent:
        """Wrap an in-memory model (used by the training script's evaluation)."""
        agent = cls.__new__(cls)
        Agent.__init__(agent, env)
        agent.algo, agent.name, agent.deterministic = algo, algo, bool(deterministic)
        agent.model_path = None
        agent.model = model
        agent.training_config = None
        agent._init_scale()
        return agent

    def _init_scale(self) -> None:
        self.scale = observation.feature_scale(vehicles_count_of(self.observation_space))
        self.masked = self.algo == "maskable-ppo"

    def reset(self, seed: int | None = None) -> None:
        """Start an episode. When not deterministic, ``seed`` seeds the sampling.

        Sampling uses the global torch / numpy RNGs (stable-baselines3's ``set_random_seed``), so
        a deterministic agent leaves them alone.
        """
        super().reset(seed)
        if seed is not None and not self.deterministic:
            self.model.set_random_seed(seed)

    def act(self, obs: np.ndarray, info: dict | None = None) -> int:
        """The mode to request next; MaskablePPO only ever picks a mode that f allows."""
        start = time.perf_counter()
        x = scale_observation(obs, self.scale)
        if self.masked:
            mask = info.get("action_mask") if info else None
            mask = mask_from_observation(obs) if mask is None else np.asarray(mask, dtype=bool)
            action, _ = self.model.predict(x, deterministic=self.deterministic, action_masks=mask)
        else:
            mask = None
            action, _ = self.model.predict(x, deterministic=self.deterministic)
        action = int(np.asarray(action).reshape(()))
        self.diagnostics = {
            "action": action,
            "mode": Mode(action).label,
            "masked": self.masked,
            "decision_time_s": time.perf_counter() - start,
        }
        if mask is not None:
            self.diagnostics["action_mask"] = mask.tolist()
        return action


__all__ = [
    "ALGOS",
    "MODELS_DIR",
    "ModelLoadError",
    "RLAgent",
    "ScaledObservation",
    "algo_class",
    "default_model_path",
    "load_model",
    "mask_from_observation",
]
