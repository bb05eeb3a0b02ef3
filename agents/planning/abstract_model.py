"""The parameters of the planners' abstract models and the transition function f as tables.

The models themselves are compiled (numba), one hypothesis at a time: the ego
(:mod:`agents.planning.ego_kernels`: longitudinal double integrator with the mode's acceleration,
quintic lateral reference, paper eqs. exaegomodel, accupdate, yupdate), the surrounding vehicles
(:class:`agents.planning.prediction.OthersPrediction`, eq. exasurroundingmodel) and the safety
constraints of paper 5.1.3 (:mod:`agents.planning.search_kernels`). Positions are relative to the
ego's position at the decision instant (x = 0).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from typing import NamedTuple

import numpy as np

from hmdp_gym.hmdp import GUARDED_RECOVER, N_MODES, TRANSITIONS, Action, Mode, mode_acceleration
from hmdp_gym.validation import finite_number

# allowed[m, m'] is True where f has a transition m -> m' (guards applied separately).
ALLOWED = np.zeros((5, 5), dtype=bool)
for _mode, _row in TRANSITIONS.items():
    for _target in _row.values():
        ALLOWED[_mode, _target] = True
RECOVER_GUARDED = np.zeros(5, dtype=bool)
RECOVER_GUARDED[list(GUARDED_RECOVER)] = True


class SearchModel(NamedTuple):
    """The abstract models as the compiled search takes them (:meth:`ModelParameters.search_model`)."""

    lane_width: float
    """[m]"""
    vehicle_width: float
    """The ego's width [m]."""
    t_qlc: float
    """Duration of a full lane change [s]."""
    de: float
    """Braking's deceleration [m/s²] (< 0)."""
    d_safe: float
    """Safety distance of constraints C1 and C2, bumper to bumper [m]."""
    dt: float
    """T_l [s]."""
    substeps: int
    """T_h / T_l."""
    period: float
    """T_h [s]."""
    collision_margin: float
    """Bumper-to-bumper clearance constraint C3 demands at every sub-step [m]."""
    goal_cost: float
    """c1, the cost J of a period at the goal."""
    acceleration: np.ndarray
    """Longitudinal acceleration per mode [m/s²] ``(5,)``."""
    cost: np.ndarray
    """The cost J of a period in each mode before the goal ``(5,)``."""
    transitions: np.ndarray
    """f as a table: ``transitions[m, m']`` where f has a transition m -> m' ``(5, 5)`` bool."""
    recover_guarded: np.ndarray
    """The modes whose Recover waits for the lateral manoeuvre to complete ``(5,)`` bool."""


@dataclass(frozen=True)
class ModelParameters:
    """Static parameters of the abstract models (from the env config and the agent's kwargs)."""

    lane_width: float
    vehicle_width: float
    t_qlc: float
    de: float
    ac: float
    d_safe: float
    dt: float  # T_l [s]
    substeps: int  # T_h / T_l
    collision_margin: float  # extra bumper-to-bumper clearance demanded at every sub-step [m]

    @property
    def period(self) -> float:
        return self.dt * self.substeps

    @cached_property
    def acceleration(self) -> np.ndarray:
        """Longitudinal acceleration per mode [m/s²], shape ``(5,)``."""
        values = np.array([mode_acceleration(m, self.de, self.ac) for m in Mode])
        values.flags.writeable = False
        return values

    def search_model(self, cost: np.ndarray | None = None, goal_cost: float = 0.0) -> SearchModel:
        """These parameters as the compiled kernels take them, with J per mode before the goal
        ``cost`` ``(5,)`` (zero if None: a policy that ranks nothing) and c1 ``goal_cost``."""
        return SearchModel(
            lane_width=self.lane_width,
            vehicle_width=self.vehicle_width,
            t_qlc=self.t_qlc,
            de=self.de,
            d_safe=self.d_safe,
            dt=self.dt,
            substeps=self.substeps,
            period=self.period,
            collision_margin=self.collision_margin,
            goal_cost=float(goal_cost),
            acceleration=np.array(self.acceleration),
            cost=np.zeros(N_MODES) if cost is None else np.ascontiguousarray(cost, dtype=np.float64),
            transitions=ALLOWED,
            recover_guarded=RECOVER_GUARDED,
        )


def parameters_from_config(config: dict, **overrides) -> ModelParameters:
    """Model parameters from an env config; ``overrides`` replace d_safe, t_qlc, de, ac, ..."""
    substeps = int(round(config["simulation_frequency"] / config["policy_frequency"]))
    values = {
        "lane_width": float(config["lane_width"]),
        "vehicle_width": float(config["vehicle_width"]),
        "t_qlc": float(config["t_qlc"]),
        "de": float(config["de"]),
        "ac": float(config["ac"]),
        "d_safe": float(config["d_safe"]),
        "dt": 1.0 / config["simulation_frequency"],
        "substeps": substeps,
        "collision_margin": 0.5,
    }
    for key, value in overrides.items():
        if key not in values:
            raise ValueError(f"{key}: unknown model parameter, expected one of {sorted(values)}")
        values[key] = finite_number(key, value)
    for key in ("lane_width", "t_qlc", "dt"):
        if values[key] <= 0:
            raise ValueError(f"{key}: must be > 0, got {values[key]!r}")
    for key in ("d_safe", "collision_margin"):
        if values[key] < 0:
            raise ValueError(f"{key}: must be >= 0, got {values[key]!r}")
    if values["de"] >= 0 or values["ac"] <= 0:
        key = "de" if values["de"] >= 0 else "ac"
        raise ValueError(f"{key}: de must be < 0 and ac > 0, got {values[key]!r}")
    values["substeps"] = int(values["substeps"])
    return ModelParameters(**values)


def action_labels(modes: list[int], start: int) -> list[str]:
    """HMDP action names of a mode sequence starting from mode ``start``."""
    from hmdp_gym.hmdp import action_for

    labels, current = [], Mode(start)
    for m in modes:
        action = action_for(current, Mode(m))
        labels.append(Action(action).label if action is not None else "?")
        current = Mode(m)
    return labels
