"""The hybrid MDP of the paper (sections 2 and 5.1): modes, actions, transitions, costs, goal.

This module is the single place where the HMDP is written down. The environment's action mask
and reward, the HMDP-MPC planner's search, the rule-based agent and the RL action mask all read
it from here, so a user can swap the transition table in one place.

Modes are the MDP states ζ1..ζ5; the environment's ``Discrete(5)`` action is the index of the mode
requested for the next decision period. HMDP actions α1..α6 label the transitions.
"""

from __future__ import annotations

from enum import IntEnum

import numpy as np

from hmdp_gym.validation import finite_number


class Mode(IntEnum):
    """MDP states (paper ζ1..ζ5); the value is the env action that requests the mode."""

    CRUISE = 0
    BRAKING = 1
    QLC = 2
    ACCELERATION = 3
    RETURN = 4

    @property
    def label(self) -> str:
        return MODE_LABELS[self]

    @property
    def paper_id(self) -> int:
        """Numeric id in the paper's case study (1..5)."""
        return int(self) + 1


class Action(IntEnum):
    """HMDP actions (paper α1..α6); ``paper_id`` is the case study's number (6..11)."""

    SPEED_UP = 0
    WAIT = 1
    INITIATE = 2
    RECOVER = 3
    ABANDON = 4
    MAINTAIN = 5

    @property
    def label(self) -> str:
        return ACTION_LABELS[self]

    @property
    def paper_id(self) -> int:
        return int(self) + 6


MODE_LABELS = {
    Mode.CRUISE: "Cruise",
    Mode.BRAKING: "Braking",
    Mode.QLC: "QLC",
    Mode.ACCELERATION: "Acceleration",
    Mode.RETURN: "Return",
}
ACTION_LABELS = {
    Action.SPEED_UP: "Speed up",
    Action.WAIT: "Wait",
    Action.INITIATE: "Initiate",
    Action.RECOVER: "Recover",
    Action.ABANDON: "Abandon",
    Action.MAINTAIN: "Maintain",
}
N_MODES = len(Mode)
N_ACTIONS = len(Action)

# The transition function f(s, a) (the manual's table, docs/hmdp.md). Missing pairs are not allowed.
TRANSITIONS: dict[Mode, dict[Action, Mode]] = {
    Mode.CRUISE: {
        Action.SPEED_UP: Mode.ACCELERATION,
        Action.WAIT: Mode.BRAKING,
        Action.INITIATE: Mode.QLC,
        Action.MAINTAIN: Mode.CRUISE,
    },
    Mode.BRAKING: {
        Action.SPEED_UP: Mode.ACCELERATION,
        Action.WAIT: Mode.BRAKING,
        Action.INITIATE: Mode.QLC,
        Action.RECOVER: Mode.CRUISE,
        Action.MAINTAIN: Mode.BRAKING,
    },
    Mode.QLC: {
        Action.RECOVER: Mode.CRUISE,  # guard: lateral path complete
        Action.ABANDON: Mode.RETURN,
        Action.MAINTAIN: Mode.QLC,
    },
    Mode.ACCELERATION: {
        Action.SPEED_UP: Mode.ACCELERATION,
        Action.WAIT: Mode.BRAKING,
        Action.INITIATE: Mode.QLC,
        Action.RECOVER: Mode.CRUISE,
        Action.MAINTAIN: Mode.ACCELERATION,
    },
    Mode.RETURN: {
        Action.INITIATE: Mode.QLC,
        Action.RECOVER: Mode.CRUISE,  # guard: back in the original lane
        Action.MAINTAIN: Mode.RETURN,
    },
}

# Modes whose Recover transition is guarded by the lateral manoeuvre being complete.
GUARDED_RECOVER = (Mode.QLC, Mode.RETURN)

# Longitudinal acceleration of each mode [m/s²] as a multiple of (de, ac): paper eq. (accupdate).
DE = -4.0  # deceleration of Braking [m/s²]
AC = 4.0  # acceleration of Acceleration [m/s²]

# Mode costs (paper 5.2: c1..c5 = 0, 3, 2, 10, 5) and c0 for Cruise before the manoeuvre.
DEFAULT_COSTS = {"c0": 1.0, "c1": 0.0, "c2": 3.0, "c3": 2.0, "c4": 10.0, "c5": 5.0}


def as_mode(action: object) -> Mode:
    """An env action (an integer of ``Discrete(5)``, a numpy integer or a one-element array) as
    its mode; ValueError naming the value outside it (a float, a string, a bool, 7, -1)."""
    if isinstance(action, np.ndarray) and action.shape in ((), (1,)):
        action = action.reshape(()).item()
    if isinstance(action, (bool, np.bool_)) or not isinstance(action, (int, np.integer)):
        raise ValueError(f"action: expected an integer mode in 0..{N_MODES - 1}, got {action!r}")
    if not 0 <= int(action) < N_MODES:
        raise ValueError(f"action: expected an integer mode in 0..{N_MODES - 1}, got {action!r}")
    return Mode(int(action))


def transition(mode: Mode, action: Action) -> Mode | None:
    """f(s, a): the next mode, or None where f does not allow the action (no guard applied)."""
    return TRANSITIONS[Mode(mode)].get(Action(action))


def action_for(mode_from: Mode, mode_to: Mode) -> Action | None:
    """The HMDP action that takes ``mode_from`` to ``mode_to``, or None if there is none.

    A self-transition is labelled Maintain; any other pair has at most one action.
    """
    if mode_from == mode_to:
        return Action.MAINTAIN
    for action, target in TRANSITIONS[Mode(mode_from)].items():
        if target == mode_to:
            return action
    return None


def allowed_modes(mode: Mode, lateral_complete: bool, at_target: bool) -> np.ndarray:
    """Boolean mask over modes that may be requested next (shape ``(5,)``).

    :param mode: current mode
    :param lateral_complete: the current QLC or Return path has reached its end
    :param at_target: the ego is centred in the target lane (nothing left to change)
    """
    mask = np.zeros(N_MODES, dtype=bool)
    for action, target in TRANSITIONS[Mode(mode)].items():
        if action == Action.RECOVER and mode in GUARDED_RECOVER and not lateral_complete:
            continue
        if target == Mode.QLC and mode != Mode.QLC and at_target:
            continue
        mask[target] = True
    return mask


def mode_acceleration(mode: Mode, de: float = DE, ac: float = AC) -> float:
    """Longitudinal acceleration of the abstract ego model in ``mode`` [m/s²] (eq. accupdate)."""
    if mode == Mode.BRAKING:
        return de
    if mode == Mode.ACCELERATION:
        return ac
    return 0.0


def mode_cost(mode: Mode, at_goal: bool, costs: dict[str, float] | None = None) -> float:
    """J(s): c0 for Cruise before the goal, c1 at the goal, c2..c5 for the other modes."""
    costs = DEFAULT_COSTS if costs is None else costs
    if mode == Mode.CRUISE:
        return costs["c1"] if at_goal else costs["c0"]
    return costs[f"c{int(mode) + 1}"]


def cost_vector(costs: dict[str, float] | None = None) -> np.ndarray:
    """Costs indexed by mode for the pre-goal case, shape ``(5,)``; Cruise carries c0."""
    return np.array([mode_cost(m, at_goal=False, costs=costs) for m in Mode])


def is_goal(mode: Mode, at_target: bool) -> bool:
    """Goal state: Cruise with the lane change complete (ego centred in the target lane)."""
    return mode == Mode.CRUISE and at_target


def validate_costs(costs: dict) -> dict[str, float]:
    """Check a cost dict; the error names the bad key. Returns a full dict of floats."""
    merged = dict(DEFAULT_COSTS)
    for key, value in costs.items():
        if key not in DEFAULT_COSTS:
            raise ValueError(f"costs.{key}: unknown cost, expected one of {sorted(DEFAULT_COSTS)}")
        merged[key] = finite_number(
            f"costs.{key}", value, at_least=0.0, why="costs are non-negative (paper eq. 5)"
        )
    if merged["c1"] != 0.0:
        raise ValueError(f"costs.c1: the goal's cost must be 0 (J = 0 iff goal), got {merged['c1']!r}")
    for key in ("c0", "c2", "c3", "c4", "c5"):
        if merged[key] <= 0.0:
            raise ValueError(f"costs.{key}: must be > 0 away from the goal, got {merged[key]!r}")
    return merged
