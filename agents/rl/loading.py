"""Loading trained models: the algorithm classes, the shipped models, and errors that name the file."""

from __future__ import annotations

import json
import zipfile
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from agents.rl.observation import (
    OLDER_EGO_FEATURES,
    OLDER_VEHICLE_FEATURES,
    ModelInput,
    ObservationLayout,
    check_env_space,
)

ALGOS = ("dqn", "ppo", "maskable-ppo")
SHIELDED = "maskable-ppo-shielded"  # MaskablePPO behind the shield (agents.rl.shield), a model of its own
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


def default_model_path(name: str) -> Path:
    """The shipped model of an RL agent: ``agents/rl/models/{dqn,ppo,maskable_ppo,maskable_ppo_shielded}.zip``."""
    if name not in (*ALGOS, SHIELDED):
        raise ValueError(f"name: no shipped model for {name!r}, expected one of {[*ALGOS, SHIELDED]}")
    return MODELS_DIR / f"{name.replace('-', '_')}.zip"


def load_model(
    path: str | Path,
    algo: str,
    observation_space: gym.Space,
    action_space: gym.Space,
    config: dict | None,
) -> tuple[Any, ObservationLayout]:
    """Load a saved model of ``algo`` on the CPU, check it fits the env's spaces; the model and the
    features it takes (:func:`model_layout`).

    :param observation_space: the env's (raw) observation space
    :param config: the model's training config (:func:`training_config`), or None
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
    layout = _check_spaces(path, data, observation_space, action_space, config)
    try:
        model = cls.load(path, device="cpu")
    except Exception as error:
        raise ModelLoadError(
            f"model file {path}: cannot be loaded as {algo} ({type(error).__name__}: {error})"
        ) from error
    return model, layout


def model_layout(path: Path, config: dict | None, saved_size: int, env_k: int) -> ObservationLayout:
    """The features a model takes: its config's ``observation`` entry; a model without any config,
    every feature the env observes now.

    :raises ModelLoadError: naming the file: a config without the entry, or a model without a
        config whose input is the old vehicle rows (no ``length``), was trained on an older
        observation; a malformed entry
    """
    current = ObservationLayout.current(env_k)
    if config is None:
        k, rest = divmod(saved_size - len(OLDER_EGO_FEATURES), len(OLDER_VEHICLE_FEATURES))
        if current.vehicles_count_of(saved_size) is None and not rest and k > 0:
            raise ModelLoadError(f"model file {path}: {older_observation(saved_size)}")
        return current
    if config.get("observation") is None:
        raise ModelLoadError(f"model file {path}: {older_observation(saved_size)}")
    try:
        return ObservationLayout.from_config(config)
    except ValueError as error:
        raise ModelLoadError(f"model file {path}: its training config: {error}") from error


def older_observation(saved_size: int) -> str:
    """Why a model trained before the observation gained vehicle lengths is refused."""
    return (
        f"trained on an older observation (its input of {saved_size} values has vehicle rows "
        f"{list(OLDER_VEHICLE_FEATURES)}, without 'length', and its config records no observation "
        "layout); the env's observation has changed since: retrain it with hmdp-train"
    )


def _check_spaces(
    path: Path, data: dict, observation_space: gym.Space, action_space: gym.Space, config: dict | None
) -> ObservationLayout:
    saved_obs, saved_act = data.get("observation_space"), data.get("action_space")
    if not isinstance(saved_obs, spaces.Box) or not isinstance(saved_act, spaces.Space):
        raise ModelLoadError(f"model file {path}: its observation or action space could not be read")
    env_k = check_env_space(observation_space)
    layout = model_layout(path, config, int(np.prod(saved_obs.shape)), env_k)
    expected_obs = ModelInput(ObservationLayout(layout.ego_features, layout.vehicle_features, env_k)).space
    if saved_obs.shape != expected_obs.shape or layout.vehicles_count != env_k:
        trained_k = layout.vehicles_count_of(int(np.prod(saved_obs.shape)))
        hint = (
            f" (trained with vehicles_count={trained_k}, the env has {env_k})"
            if trained_k is not None
            else ""
        )
        raise ModelLoadError(
            f"model file {path}: incompatible observation space: the model expects shape {saved_obs.shape}, "
            f"the env gives {expected_obs.shape}{hint}"
        )
    if saved_act != action_space:
        raise ModelLoadError(
            f"model file {path}: incompatible action space: the model has {saved_act}, the env has {action_space}"
        )
    return layout


def training_config(model_path: Path) -> dict | None:
    """The training config saved next to a model (``NAME.json`` or the run's ``config.json``), if any."""
    for candidate in (model_path.with_suffix(".json"), model_path.parent / "config.json"):
        if candidate.is_file():
            try:
                return json.loads(candidate.read_text())
            except (OSError, json.JSONDecodeError):
                return None
    return None
