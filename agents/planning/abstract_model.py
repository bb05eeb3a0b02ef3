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

import numpy as np

from hmdp_gym.constants import MAX_SPEED
from hmdp_gym.hmdp import GUARDED_RECOVER, TRANSITIONS, Action, Mode, mode_acceleration
from hmdp_gym.validation import finite_number

# Mode ids as plain ints: an IntEnum member lookup costs a microsecond in the hot loops.
CRUISE, BRAKING, QLC, ACCELERATION, RETURN = (int(m) for m in Mode)

# allowed[m, m'] is True where f has a transition m -> m' (guards applied separately).
ALLOWED = np.zeros((5, 5), dtype=bool)
for _mode, _row in TRANSITIONS.items():
    for _target in _row.values():
        ALLOWED[_mode, _target] = True
RECOVER_GUARDED = np.zeros(5, dtype=bool)
RECOVER_GUARDED[list(GUARDED_RECOVER)] = True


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

    def scalars(self, goal_cost: float) -> np.ndarray:
        """The scalars the compiled kernels take (layout in :mod:`agents.planning.ego_kernels`)."""
        return np.array(
            [self.lane_width, self.vehicle_width, self.t_qlc, self.de, self.d_safe, self.dt,
             self.collision_margin, MAX_SPEED, self.period, float(self.substeps), float(goal_cost)]
        )  # fmt: skip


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
