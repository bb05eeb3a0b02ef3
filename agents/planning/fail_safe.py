"""The fail-safe check: which plans keep a fallback that no vehicle can touch under the assumptions.

One check, two users: the ``hmdp-mpc-safe`` planner runs it on every period of every plan it
searches, and a shield (:mod:`agents.rl.shield`) runs :meth:`FailSafeCheck.safe_modes` to remove
from an agent's action mask every mode whose first period would leave no such fallback.

A node is an ego hypothesis at a decision instant; its trajectory so far (the plan as the low
level executes it in the worst case) and a fallback simulated from it (finish the lane change in
progress, or abandon it and brake; :mod:`agents.planning.fallback`) must keep the margin to every
vehicle's worst case (:class:`agents.planning.safety.WorstCase`) until the ego is at rest with its
followers stopped behind it, or the episode's post-goal window is over.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from agents.planning import fail_safe_kernels as kernels
from agents.planning.abstract_model import (
    ALLOWED,
    RECOVER_GUARDED,
    ModelParameters,
    parameters_from_config,
)
from agents.planning.ego_kernels import ego_row, lat
from agents.planning.fail_safe_kernels import CheckParameters
from agents.planning.fallback import AfterGoal, Ending, LowLevelModel, low_level_model
from agents.planning.safety import SafetyAssumptions, WorstCase, WorstCaseTables
from hmdp_gym.constants import MAX_SPEED
from hmdp_gym.hmdp import N_MODES, Mode
from hmdp_gym.observation import Scene, decode
from hmdp_gym.settings import AFTER_GOAL


def ending_from_config(config: dict) -> Ending:
    """The env's low level and what follows the goal, from its static config."""
    after_goal = config.get("after_goal", "idm")
    if after_goal not in AFTER_GOAL:
        raise ValueError(f"config.after_goal: expected one of {list(AFTER_GOAL)}, got {after_goal!r}")
    return Ending(
        after_goal=after_goal,
        window=float(config.get("after_goal_duration", 5.0)),
        de=float(config["de"]),
        emergency=float(config.get("emergency_deceleration", config["de"])),
        emergency_braking=bool(config.get("emergency_braking", False)),
        low_level=str(config.get("low_level", "mpc")),
    )


class FailSafeInputs(NamedTuple):
    """What the compiled check takes for one decision (:meth:`FailSafeCheck.prepare`)."""

    worst: WorstCaseTables
    """The vehicles' worst case."""
    check: CheckParameters
    """The check's constants."""
    driver: LowLevelModel
    """The env's low level, replayed."""

    def fields(self) -> tuple[tuple, tuple, tuple]:
        """Each input as the plain tuple of its fields, as the kernels' entries take them."""
        return tuple(self.worst), tuple(self.check), tuple(self.driver)


class FailSafeCheck:
    """The worst-case check of nodes, for one decision at a time (:meth:`prepare`).

    :param p: the model parameters (:func:`agents.planning.abstract_model.parameters_from_config`)
    :param ending: the env's low level and what follows the goal (:func:`ending_from_config`)
    :param assumptions: the safety assumptions
    :param periods: decision periods of the plans checked (the planner's horizon)
    """

    def __init__(
        self, p: ModelParameters, ending: Ending, assumptions: SafetyAssumptions, periods: int
    ) -> None:
        self.p, self.ending, self.assumptions, self.periods = p, ending, assumptions, periods
        s, mpc = assumptions, ending.low_level == "mpc"
        self.mpc = mpc
        # the MPC's tracking errors (SafetyAssumptions): state-dependent bounds, 0 for the ideal low level
        self.margin = s.margin
        self.strict_margin = 2.0 * s.margin  # to begin a lane change
        self.rest_gap = max(self.margin, s.ellipse_gap) if mpc else self.margin
        self.peak_rate = 1.875 * p.lane_width / p.t_qlc  # a QLC's peak lateral speed [m/s]
        self.driver = low_level_model(p, ending, s.tracking_lateral if mpc else 0.0)
        self.worst: WorstCase | None = None
        self.inputs: FailSafeInputs | None = None

    @classmethod
    def from_config(cls, config: dict, assumptions: dict | None = None, periods: int = 1) -> FailSafeCheck:
        """The check an agent of an env with this static config runs (its own model parameters)."""
        return cls(
            parameters_from_config(config),
            ending_from_config(config),
            SafetyAssumptions.from_kwargs(assumptions or {}),
            periods,
        )

    def grid_steps(self, scene: Scene) -> int:
        """Grid length that covers the plan and the longest fallback after it [T_l steps]."""
        p = self.p
        top_speed = min(scene.speed + max(p.ac, 0.0) * self.periods * p.period, MAX_SPEED)
        tail = p.t_qlc + 2 * p.period + top_speed / abs(p.de)
        if self.ending.after_goal == "idm":
            tail = max(tail, p.t_qlc + p.period + self.ending.window)
        return self.periods * p.substeps + int(math.ceil(tail / p.dt)) + p.substeps

    def prepare(self, scene: Scene) -> None:
        """Bound the vehicles of this decision's observation."""
        p, s, ending = self.p, self.assumptions, self.ending
        self.worst = WorstCase(scene, p, self.grid_steps(scene), s)
        root = ego_row(scene, p)[0]
        root_reversal, offset = self._root_reversal(scene, root)
        start, rate = self._moving_into_lane_1(root)
        tracked = 1.0 if self.mpc else 0.0
        floor = (s.tracking_lateral + offset) * tracked
        check = CheckParameters(
            margin=float(self.margin),
            strict_margin=float(self.strict_margin),
            beside=p.vehicle_width + s.lateral_margin,
            lane_width=p.lane_width,
            vehicle_width=p.vehicle_width,
            after_goal=int(AfterGoal[ending.after_goal.upper()]),
            window_steps=int(round(ending.window / p.dt)),
            substeps=p.substeps,
            grid_steps=self.worst.steps,
            t_qlc=p.t_qlc,
            rest_gap=float(self.rest_gap),
            dt=p.dt,
            root_speed=float(scene.speed),
            root_reversal=float(root_reversal),
            lateral_floor=float(floor),
            reversal_gain=s.tracking_reversal_gain * tracked,
            tracking_speed=s.tracking_speed * tracked,
            reversal_speed=s.tracking_reversal_speed * tracked,
            longitudinal_floor=s.tracking_longitudinal * tracked,
            longitudinal_gain=s.tracking_longitudinal_gain * tracked,
            longitudinal_behind=s.tracking_longitudinal_behind * tracked,
            lane_change_longitudinal=s.tracking_lane_change * tracked,
            reversal_longitudinal=s.tracking_reversal_longitudinal * tracked,
            root_lateral_start=float(start),
            root_lateral_rate=float(rate),
            entrant_gap=float(s.entrant_gap),
            entrant_jam=float(s.entrant_jam),
            entrant_headway=float(s.entrant_headway),
            entrant_reaction=float(s.entrant_reaction),
        )
        self.driver = self.driver._replace(
            tracking_lateral=float(floor + s.tracking_reversal_gain * tracked * root_reversal)
        )
        self.inputs = FailSafeInputs(self.worst.tables(), check, self.driver)

    def _moving_into_lane_1(self, root: np.void) -> tuple[float, float]:
        """The grid index (<= 0) at which the ego (its hypothesis ``root``) began moving into
        lane 1 and its reference's lateral speed [m/s], if it is (else 1e9 and 0)."""
        if bool(root["manoeuvring"]) and float(root["target_lat"]) > float(root["start_lat"]):
            return -float(root["elapsed"]) / self.p.dt, float(kernels.lateral_rate(root, self.p.lane_width))
        return 1e9, 0.0

    def _root_reversal(self, scene: Scene, root: np.void) -> tuple[float, float]:
        """The reference lateral speed [m/s] of a reversal whose tracking error may be there now,
        and an offset [m] the lateral floor grows by: with the MPC low level, the peak's if the ego
        is in a Return, or its body is off its reference by more than the floor at a speed where
        a reversal's error may still grow; slower, the offset measured now (else 0, 0)."""
        if not self.mpc:
            return 0.0, 0.0
        returning = int(scene.mode) == Mode.RETURN and bool(root["manoeuvring"])
        off = abs(float(scene.lat) - float(lat(root, self.p.lane_width)))
        if returning or (
            off > self.assumptions.tracking_lateral
            and scene.speed >= self.assumptions.tracking_reversal_speed
        ):
            return self.peak_rate, 0.0
        return 0.0, off if off > self.assumptions.tracking_lateral else 0.0

    # ------------------------------------------------------------------ the shield's question
    def safe_modes(self, obs: np.ndarray) -> tuple[np.ndarray, list[list[int]]]:
        """Which modes f allows now leave a verified fallback after one period, ``(5,)`` bool;
        and per mode that fallback's modes (empty where there is none)."""
        scene = decode(obs)
        self.prepare(scene)
        root = ego_row(scene, self.p)
        safe, found, counts = kernels.safe_modes_entry(root, *self.inputs.fields(), ALLOWED, RECOVER_GUARDED)
        return safe, [found[m, : counts[m]].tolist() for m in range(N_MODES)]
