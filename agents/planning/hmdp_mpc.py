"""HMDP-MPC: the paper's Algorithm 1 as a policy over the env's modes.

At every decision the planner minimises ``Σ_{i<N_h} J(s(i)) + J̄(s(N_h))`` over the mode sequences
the transition function f allows (at most 5^N_h), on the abstract models of
:mod:`agents.planning.abstract_model` and :mod:`agents.planning.prediction`, subject to the safety
constraints at every predicted step (:func:`agents.planning.search_kernels.violated`,
:func:`agents.planning.search_kernels.qlc_blocked`); the first mode of the
best sequence is requested. J̄ is the cost-to-go of the baseline policy π̄ (the rule-based agent,
:func:`agents.planning.rule_based.rule_mode`) rolled out on the same model until the goal; a
rollout that breaks a constraint or misses the goal within ``rollout_steps`` gives J̄ = ∞. A
rollout stops as soon as its cost so far plus an admissible lower bound on the rest (the lane
change still to be driven, at c3 per period) exceeds the best value found: branch and bound,
still exact. Ties go to the sequence that reaches the goal sooner, then to the lower running
cost, then to the first in the order of expansion. The search runs compiled
(:mod:`agents.planning.search_kernels`).

If no sequence reaches the goal (J̄ = ∞ everywhere: the HMDP is infeasible), the planner falls
back in two tiers and says so in ``diagnostics["fallback"]``: first the cheapest horizon plan that
keeps the constraints and from which the ego can still brake to a safe standstill in a lane
(abandoning a change in progress); if there is none, the allowed first mode whose predicted
clearance to the vehicles it could hit is largest.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import gymnasium as gym
import numpy as np

from agents.base import Agent
from agents.planning import search_kernels as kernels
from agents.planning.abstract_model import ModelParameters, action_labels, parameters_from_config
from agents.planning.ego_kernels import EGO_STATE, ego_row
from agents.planning.prediction import PREDICTIONS, OthersPrediction
from agents.planning.rule_based import rule_policy
from hmdp_gym import hmdp
from hmdp_gym.hmdp import Mode
from hmdp_gym.observation import Scene, decode

# Tie-break of the last-resort fallback, by first mode: Braking, Return, Cruise, QLC, Acceleration.
FALLBACK_PREFERENCE = np.array([2, 0, 3, 4, 1])


@dataclass
class Plan:
    """Result of one decision: the best mode sequence and its value."""

    modes: list[int]
    value: float
    goal_step: float
    feasible: bool
    fallback: bool
    leaves: int  # leaves rolled out
    pruned: int = 0  # of which stopped early by the bound


class HMDPMPCAgent(Agent):
    """The HMDP-MPC planner (paper Algorithm 1).

    :param env: the env (static config and spaces only)
    :param horizon: N_h, decisions predicted [-]
    :param prediction: ``"constant-acceleration"`` (the paper's: others keep their sensed
        acceleration) or ``"interval"`` (any acceleration in ``acceleration_range`` for
        ``interval_duration`` seconds, constraints held for the worst case)
    :param acceleration_range: (min, max) acceleration of others under ``"interval"`` [m/s²]
    :param interval_duration: how long others may keep an extreme acceleration [s]
        (default: the horizon, N_h·T_h)
    :param rollout_steps: cap on the baseline rollout that gives J̄ [decisions]
    :param costs: J per mode (default: the env's)
    :param model: overrides of the model parameters: d_safe, t_qlc, de, ac, collision_margin
    """

    name = "hmdp-mpc"

    def __init__(
        self,
        env: gym.Env,
        horizon: int = 4,
        prediction: str = "constant-acceleration",
        acceleration_range: tuple[float, float] = (-6.0, 6.0),
        interval_duration: float | None = None,
        rollout_steps: int = 40,
        costs: dict | None = None,
        **model: float,
    ) -> None:
        super().__init__(env)
        if isinstance(horizon, bool) or not isinstance(horizon, int) or not 1 <= horizon <= 6:
            raise ValueError(f"horizon: expected an integer in 1..6, got {horizon!r}")
        if prediction not in PREDICTIONS:
            raise ValueError(f"prediction: expected one of {list(PREDICTIONS)}, got {prediction!r}")
        low, high = _pair(acceleration_range, "acceleration_range")
        if not low <= 0.0 <= high:
            raise ValueError(f"acceleration_range: expected (min <= 0, max >= 0), got {acceleration_range!r}")
        if isinstance(rollout_steps, bool) or not isinstance(rollout_steps, int) or rollout_steps < 1:
            raise ValueError(f"rollout_steps: expected an integer >= 1, got {rollout_steps!r}")
        self.params: ModelParameters = parameters_from_config(self.config, **model)
        self.horizon = horizon
        self.prediction = prediction
        self.acceleration_range = (low, high)
        period = self.params.period
        if interval_duration is None:
            interval_duration = horizon * period
        if not np.isfinite(interval_duration) or interval_duration < 0:
            raise ValueError(f"interval_duration: expected a finite number >= 0, got {interval_duration!r}")
        self.interval_duration = float(interval_duration)
        self.rollout_steps = rollout_steps
        self.costs = hmdp.validate_costs(costs if costs is not None else self.config["costs"])
        self._cost = hmdp.cost_vector(self.costs)  # pre-goal cost per mode
        self._goal_cost = self.costs["c1"]
        # The abstract models and π̄ of the rollouts as the fields the kernels' entries take
        self._model = tuple(self.params.search_model(self._cost, self._goal_cost))
        self._policy = tuple(rule_policy(respect_d_safe=True))
        self._rollouts = kernels.rule_rollouts_entry
        self._ego = np.empty(1, dtype=EGO_STATE)  # the root, rewritten at each decision

    # ------------------------------------------------------------------ policy
    def act(self, obs: np.ndarray, info: dict | None = None) -> int:
        start = time.perf_counter()
        scene = decode(self.checked(obs))
        plan = self.plan(scene)
        elapsed = time.perf_counter() - start
        self.diagnostics = {
            "value": plan.value,
            "feasible": plan.feasible,
            "fallback": plan.fallback,
            "plan": action_labels(plan.modes, int(scene.mode)),
            "modes": [Mode(m).label for m in plan.modes],
            "goal_step": plan.goal_step,
            "leaves": plan.leaves,
            "pruned": plan.pruned,
            "decision_time_s": elapsed,
        }
        return int(plan.modes[0])

    def plan(self, scene: Scene) -> Plan:
        """Solve the HMDP's finite-horizon problem from a decoded observation."""
        p = self.params
        steps = (self.horizon + self.rollout_steps) * p.substeps
        others = OthersPrediction(
            scene, p, steps, self.prediction, self.acceleration_range, self.interval_duration
        )
        vehicles = tuple(others.tables())  # the kernels' entries take named data as its fields
        root = ego_row(scene, p, self._ego)
        leaves, sequences, running, goal_step, _, _ = kernels.expand_entry(
            root, self.horizon, True, vehicles, self._model
        )
        if len(leaves):
            plan = self._best(leaves, sequences, running, goal_step, vehicles)
            if plan is None:
                plan = self._safe_stop(leaves, sequences, running, vehicles)
            if plan is not None:
                return plan
        return self._fallback(root, vehicles)

    # ------------------------------------------------------------------ search
    def _best(self, leaves, sequences, running, goal_step, vehicles) -> Plan | None:
        """The leaf of least value (then the earliest goal, the least running cost, the first).

        :param leaves: the leaves ``(L,)`` :data:`agents.planning.ego_kernels.EGO_STATE`
            (:func:`agents.planning.search_kernels.expand`)
        """
        values, goal_at, pruned = self._rollouts(
            leaves, running, self.horizon, self.rollout_steps, vehicles, self._model, self._policy
        )
        if not np.count_nonzero(np.isfinite(values)):
            return None
        goal = np.minimum(goal_step, goal_at)
        best = np.lexsort((np.arange(len(values)), running, goal, values))[0]
        return Plan(
            modes=sequences[best].tolist(),
            value=float(values[best]),
            goal_step=float(goal[best]),
            feasible=True,
            fallback=False,
            leaves=len(values),
            pruned=pruned,
        )

    # ------------------------------------------------------------------ fallback
    def _safe_stop(self, leaves, sequences, running, vehicles) -> Plan | None:
        """Goal out of reach: the cheapest safe horizon plan from which a safe stop exists.

        From each leaf, the ``"stop"`` policy brakes to a standstill in a lane (abandoning a lane
        change in progress); the leaf is kept if that rollout keeps C1 and C3. The first safe
        leaf in order of running cost is taken.
        """
        safe = kernels.safe_stops_entry(leaves, self.horizon, self.rollout_steps, vehicles, self._model)
        if not np.count_nonzero(safe):
            return None
        order = np.lexsort((np.arange(len(running)), running))
        return _fallback_plan(sequences[order[safe[order]][0]], leaves=len(leaves))

    def _fallback(self, root: np.ndarray, vehicles: tuple) -> Plan:
        """No feasible sequence: the allowed first mode with the largest predicted clearance."""
        _, sequences, _, _, first_bad, clearance = kernels.expand_entry(
            root, self.horizon, False, vehicles, self._model
        )
        # Latest first violation, then the largest clearance, then the gentlest first mode.
        preference = FALLBACK_PREFERENCE[sequences[:, 0]]
        best = np.lexsort((np.arange(len(clearance)), preference, -clearance, -first_bad))[0]
        return _fallback_plan(sequences[best], leaves=len(sequences))


def _fallback_plan(modes: np.ndarray, leaves: int) -> Plan:
    """A plan that does not reach the goal: V = ∞, infeasible, a fallback."""
    return Plan(
        modes=modes.tolist(),
        value=float("inf"),
        goal_step=float("inf"),
        feasible=False,
        fallback=True,
        leaves=leaves,
    )


def _pair(value, name: str) -> tuple[float, float]:
    try:
        low, high = (float(v) for v in value)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: expected a (min, max) pair of numbers, got {value!r}") from None
    if not (np.isfinite(low) and np.isfinite(high)):
        raise ValueError(f"{name}: expected finite numbers, got {value!r}")
    return low, high
