"""What a model sees: the env's observation scaled to O(1) float32 inputs, and the HMDP action mask.

:class:`ScaledObservation` is the one observation transform shared by training and acting, so a
model always sees the inputs it was trained on: the env's observation divided by
:func:`hmdp_gym.observation.feature_scale`, as float32.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from hmdp_gym import hmdp, observation
from hmdp_gym.constants import COMPLETE_TOLERANCE
from hmdp_gym.hmdp import Mode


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


def feature_name(index: int) -> str:
    """The name of entry ``index`` of an observation, e.g. ``"speed"`` or ``"vehicle 0 dx"``."""
    if index < observation.N_EGO:
        return observation.EGO_FEATURES[index]
    row, column = divmod(index - observation.N_EGO, observation.N_VEHICLE)
    return f"vehicle {row} {observation.VEHICLE_FEATURES[column]}"


def check_observation(obs: object, space: gym.Space) -> np.ndarray:
    """``obs`` as a float64 array if it has the shape of ``space`` and only finite entries.

    :raises ValueError: naming the shape, or the first entry that is NaN or infinite
    """
    array = np.asarray(obs, dtype=np.float64)
    if array.shape != space.shape:
        raise ValueError(f"obs: expected shape {space.shape}, got {array.shape}")
    bad = np.flatnonzero(~np.isfinite(array))
    if len(bad):
        index = int(bad[0])
        raise ValueError(
            f"obs[{index}] ({feature_name(index)}): expected a finite number, got {float(array[index])!r}"
        )
    return array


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
