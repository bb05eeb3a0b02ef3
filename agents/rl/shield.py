"""A shield over the five modes: the fail-safe check of ``hmdp-mpc-safe`` as an action mask.

A shield in the sense of Alshiekh et al. ("Safe reinforcement learning via shielding", AAAI 2018):
before each decision, :meth:`agents.planning.fail_safe.FailSafeCheck.safe_modes` tells which modes
f allows leave, after one decision period, a fallback that no vehicle can touch under the safety
assumptions. The shield's mask is the env's action mask AND those modes (*preemptive* shielding:
a learner only ever chooses among them); a request outside it is replaced (*post-posed*
shielding), so no rejected mode reaches the env whatever asks for it.

When the shield leaves no mode (the others broke the assumptions), ``hmdp-mpc-safe`` itself
chooses from the observation (its last resort: the largest predicted clearance).
``fallbacks[mode]`` tells the verified fallback of each mode the shield allows.

Two ways in: :class:`Shield` for an agent (``decide`` then ``apply``), and :class:`ShieldedEnv`,
a Gymnasium wrapper whose ``action_masks()`` is the shield's mask (sb3-contrib's convention, for
training a MaskablePPO with the shield in the loop) and whose ``step`` applies the shield.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import gymnasium as gym
import numpy as np

from agents.base import check_observation, static_config
from agents.planning.fail_safe import FailSafeCheck
from hmdp_gym.hmdp import N_MODES, as_mode


def shielded_mask(check: FailSafeCheck, obs: np.ndarray, env_mask: np.ndarray):
    """The env's mask AND the modes ``check`` finds safe from ``obs``, ``(5,)`` bool; and per mode
    the verified fallback's modes for the coming periods (empty where there is none)."""
    safe, fallbacks = check.safe_modes(obs)
    return check_mask(env_mask) & safe, fallbacks


def check_mask(mask: object) -> np.ndarray:
    """An action mask as a ``(5,)`` bool array: one entry per mode, each True/False or 1/0.

    :raises ValueError: naming the shape or the entries
    """
    array = np.asarray(mask)
    if array.shape != (N_MODES,):
        raise ValueError(
            f"env_mask: expected one entry per mode, shape ({N_MODES},), got shape {array.shape}"
        )
    if not (array.dtype == bool or np.isin(array, (0, 1)).all()):
        raise ValueError(f"env_mask: expected booleans (or 0 / 1), got {array.tolist()}")
    return array.astype(bool)


@dataclass
class ShieldDecision:
    """The shield's answer for one decision.

    :param mask: modes that may be taken (the env's mask AND the safe modes), ``(5,)`` bool
    :param fallbacks: per mode, its verified fallback's modes for the coming periods
    :param fallback: the mode taken when ``mask`` is empty, else None
    :param source: where that mode came from: ``"hmdp-mpc-safe"`` (the planner's choice), else None
    """

    mask: np.ndarray
    fallbacks: list[list[int]]
    fallback: int | None = None
    source: str | None = None
    requested: int | None = field(default=None, init=False)
    mode: int | None = field(default=None, init=False)

    @property
    def empty(self) -> bool:
        return not self.mask.any()

    @property
    def choices(self) -> np.ndarray:
        """The modes a learner may pick: ``mask``, or only the fallback when it is empty."""
        if not self.empty:
            return self.mask.copy()
        only = np.zeros(N_MODES, dtype=bool)
        only[self.fallback] = True
        return only

    def to_dict(self) -> dict:
        """The decision in JSON's types (an agent's diagnostics, the wrapper's info)."""
        return {
            "safe_modes": np.flatnonzero(self.mask).tolist(),
            "requested": self.requested,
            "mode": self.mode,
            "replaced": self.requested is not None and self.requested != self.mode,
            "fallback": self.empty,
            "fallback_source": self.source,
        }


class Shield:
    """The shield of one env's ego, decision by decision.

    :param env: the env (its static config and spaces)
    :param check: the safety check (default ``FailSafeCheck.from_config`` of the env's config)
    """

    def __init__(self, env: gym.Env, check: FailSafeCheck | None = None) -> None:
        self.env = env
        self.check = check or FailSafeCheck.from_config(static_config(env))
        self._planner = None
        self.decision: ShieldDecision | None = None

    def reset(self) -> None:
        """A new episode."""
        self.decision = None

    def decide(self, obs: np.ndarray, env_mask: np.ndarray) -> ShieldDecision:
        """The shield's mask for the decision on ``obs`` and, if it is empty, the fallback mode.

        :raises ValueError: ``obs`` that does not fit the env (:func:`agents.base.check_observation`)
            or an ``env_mask`` that is not one boolean per mode
        """
        obs = check_observation(obs, self.env.observation_space)
        env_mask = check_mask(env_mask)
        mask, fallbacks = shielded_mask(self.check, obs, env_mask)
        decision = ShieldDecision(mask, fallbacks)
        if decision.empty:
            decision.fallback, decision.source = self._planner_mode(obs), "hmdp-mpc-safe"
        self.decision = decision
        return decision

    def apply(self, requested: int | None) -> int:
        """The mode to execute for a request on the last :meth:`decide`: the request if the shield
        allows it, else the lowest-numbered mode it allows, or the fallback when it allows none.

        :param requested: a mode 0..4, or None for no request
        :raises ValueError: a request that is not a mode (7, -1, 2.5, "x")
        """
        decision = self.decision
        if decision is None:
            raise RuntimeError("apply: call decide(obs, env_mask) first")
        if requested is not None:
            requested = int(as_mode(requested))
        if decision.empty:
            mode = decision.fallback
        else:
            allowed = requested is not None and decision.mask[requested]
            mode = requested if allowed else int(np.flatnonzero(decision.mask)[0])
        decision.requested, decision.mode = requested, int(mode)
        return int(mode)

    def _planner_mode(self, obs: np.ndarray) -> int:
        """The mode ``hmdp-mpc-safe`` chooses from ``obs`` (planned afresh)."""
        if self._planner is None:
            from agents.planning.hmdp_mpc_safe import HMDPMPCSafeAgent

            self._planner = HMDPMPCSafeAgent(self.env)
        self._planner.reset()
        return int(self._planner.act(obs))


class ShieldedEnv(gym.Wrapper):
    """``env`` behind a :class:`Shield`: ``action_masks()`` is the shield's mask (only the fallback
    when it allows nothing), ``step`` executes the shield's mode for the request, and each step's
    ``info["shield"]`` says what the shield did (:meth:`ShieldDecision.to_dict`)."""

    def __init__(self, env: gym.Env, check: FailSafeCheck | None = None) -> None:
        super().__init__(env)
        self.shield = Shield(env, check)

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        self.shield.reset()
        self.shield.decide(obs, info["action_mask"])
        return obs, info

    def step(self, action):
        """Step the env with the shield's mode for ``action`` (a mode 0..4; ValueError otherwise,
        as the env itself raises)."""
        decision = self.shield.decision
        mode = self.shield.apply(as_mode(action))
        obs, reward, terminated, truncated, info = self.env.step(mode)
        info["shield"] = decision.to_dict()
        if not (terminated or truncated):
            self.shield.decide(obs, info["action_mask"])
        return obs, reward, terminated, truncated, info

    def action_masks(self) -> np.ndarray:
        if self.shield.decision is None:
            raise RuntimeError("action_masks: call reset() first")
        return self.shield.decision.choices
