"""What a model sees: the features it was trained on, scaled to O(1) float32 inputs, and the HMDP action mask.

:class:`ObservationLayout` names the features a model takes (its training config records them,
``config["observation"]``); :class:`ScaledObservation` is the one observation transform shared by
training and acting: those features of the env's observation divided by
:func:`hmdp_gym.observation.feature_scale`, as float32. So a model always sees the inputs it was
trained on, also after the env's observation gained features.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from hmdp_gym import hmdp, observation
from hmdp_gym.constants import COMPLETE_TOLERANCE
from hmdp_gym.hmdp import Mode

OLDER_EGO_FEATURES = observation.EGO_FEATURES[:12]
"""The ego features before the observation gained the lanes around the ego."""
OLDER_VEHICLE_FEATURES = ("presence", "dx", "dy", "dv", "acceleration")
"""The vehicle rows before the observation gained ``length``; models trained on them are refused."""


def vehicles_count_of(space: gym.Space) -> int:
    """K, the number of vehicle rows in an observation space of the env."""
    size = math.prod(space.shape)
    k, rest = divmod(size - observation.N_EGO, observation.N_VEHICLE)
    if rest or k < 0:
        raise ValueError(
            f"observation_space: size {size} is not {observation.N_EGO} + {observation.N_VEHICLE}·K"
        )
    return k


@dataclass(frozen=True)
class ObservationLayout:
    """The features a model takes from the env's observation: ego features, then K vehicle rows."""

    ego_features: tuple[str, ...]
    vehicle_features: tuple[str, ...]
    vehicles_count: int

    @classmethod
    def current(cls, vehicles_count: int) -> ObservationLayout:
        """Every feature the env observes now."""
        return cls(observation.EGO_FEATURES, observation.VEHICLE_FEATURES, vehicles_count)

    @classmethod
    def from_config(cls, config: dict) -> ObservationLayout:
        """The layout a training config records (``config["observation"]``).

        :raises ValueError: the entry is missing or malformed, or names a feature the env lacks
        """
        entry = config.get("observation")
        try:
            layout = cls(
                tuple(entry["ego_features"]), tuple(entry["vehicle_features"]), int(entry["vehicles_count"])
            )
        except (KeyError, TypeError, ValueError) as error:
            raise ValueError(
                f"config.observation: expected ego_features, vehicle_features and vehicles_count, got {entry!r}"
            ) from error
        for name, known in (("ego", observation.EGO_FEATURES), ("vehicle", observation.VEHICLE_FEATURES)):
            unknown = [f for f in getattr(layout, f"{name}_features") if f not in known]
            if unknown:
                raise ValueError(
                    f"config.observation.{name}_features: unknown {unknown}, the env has {list(known)}"
                )
        return layout

    def to_dict(self) -> dict:
        """The ``config["observation"]`` entry of a training run."""
        return {
            "ego_features": list(self.ego_features),
            "vehicle_features": list(self.vehicle_features),
            "vehicles_count": self.vehicles_count,
        }

    @property
    def size(self) -> int:
        return len(self.ego_features) + len(self.vehicle_features) * self.vehicles_count

    def vehicles_count_of(self, size: int) -> int | None:
        """K of a model input of ``size`` values in this layout's features (None if none fits)."""
        k, rest = divmod(size - len(self.ego_features), len(self.vehicle_features))
        return None if rest or k < 0 else k

    def indices(self) -> np.ndarray:
        """Where the layout's features sit in the env's observation vector, shape ``(size,)``."""
        ego = [observation.EGO_FEATURES.index(f) for f in self.ego_features]
        row = [observation.VEHICLE_FEATURES.index(f) for f in self.vehicle_features]
        vehicles = [
            observation.N_EGO + k * observation.N_VEHICLE + j for k in range(self.vehicles_count) for j in row
        ]
        return np.array(ego + vehicles, dtype=np.int64)

    def scale(self) -> np.ndarray:
        """:func:`hmdp_gym.observation.feature_scale` of the selected features, shape ``(size,)``."""
        return observation.feature_scale(self.vehicles_count)[self.indices()]


class ModelInput:
    """A layout's features of an env observation, divided by their scales, as float32."""

    def __init__(self, layout: ObservationLayout) -> None:
        self.layout = layout
        self._indices = layout.indices()
        self._scale = layout.scale()

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        """One observation ``(observation_size,)`` or a batch ``(B, observation_size)``."""
        return (np.asarray(obs, dtype=np.float64)[..., self._indices] / self._scale).astype(np.float32)

    @property
    def space(self) -> spaces.Box:
        """The observation space a model with this input sees."""
        return spaces.Box(-np.inf, np.inf, shape=(self.layout.size,), dtype=np.float32)


def check_env_space(space: gym.Space) -> int:
    """K of an env observation space; a space that is not the env's raises ValueError."""
    if not isinstance(space, spaces.Box) or len(space.shape) != 1:
        raise ValueError(f"observation_space: expected a flat Box from hmdp-lane-change-v0, got {space}")
    return vehicles_count_of(space)


class ScaledObservation(gym.ObservationWrapper):
    """The env's observation as a model takes it (:class:`ModelInput`; by default every feature).

    ``action_masks()`` is forwarded from the env it wraps (a shield's, :class:`agents.rl.shield.ShieldedEnv`,
    if there is one, else the unwrapped env's), for sb3-contrib's MaskablePPO.
    """

    def __init__(self, env: gym.Env, layout: ObservationLayout | None = None) -> None:
        super().__init__(env)
        self.layout = layout or ObservationLayout.current(check_env_space(env.observation_space))
        self.model_input = ModelInput(self.layout)
        self.observation_space = self.model_input.space

    def observation(self, obs: np.ndarray) -> np.ndarray:
        return self.model_input(obs)

    def action_masks(self) -> np.ndarray:
        return self.env.get_wrapper_attr("action_masks")()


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
