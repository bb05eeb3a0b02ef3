"""HMDP-MPC: the paper's Algorithm 1 as a policy over the env's modes.

At every decision the planner minimises ``Σ_{i<N_h} J(s(i)) + J̄(s(N_h))`` over the mode sequences
the transition function f allows (at most 5^N_h, all expanded at once in numpy), on the abstract
models of :mod:`agents.abstract_model`, subject to the safety constraints at every predicted
step; the first mode of the best sequence is requested. J̄ is the cost-to-go of the baseline
policy π̄ (the rule-based agent, :func:`agents.rule_based.baseline_modes`) rolled out on the same
model until the goal; a rollout that breaks a constraint or misses the goal within
``rollout_steps`` gives J̄ = ∞. Leaves are rolled out in increasing order of their running cost
and the search stops once no leaf can beat the best (J̄ >= 0): branch and bound, still exact.
Ties go to the sequence that reaches the goal sooner.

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

from agents.abstract_model import (
    PREDICTIONS,
    Constraints,
    EgoBatch,
    ModelParameters,
    OthersPrediction,
    action_labels,
    parameters_from_config,
)
from agents.base import Agent
from agents.rule_based import baseline_modes
from hmdp_gym import hmdp
from hmdp_gym.hmdp import Mode
from hmdp_gym.observation import Scene, decode

LENGTH = 5.0  # vehicle length [m]
CHUNK = 64  # leaves rolled out per branch-and-bound batch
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
    leaves: int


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

    # ------------------------------------------------------------------ policy
    def act(self, obs: np.ndarray, info: dict | None = None) -> int:
        start = time.perf_counter()
        scene = decode(obs)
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
        constraints = Constraints(others, p)
        root = EgoBatch.from_scene(scene, p)
        leaves, sequences, running, goal_step = self._expand(root, others, constraints, prune=True)
        if len(leaves):
            plan = self._best(leaves, sequences, running, goal_step, others, constraints)
            if plan is None:
                plan = self._safe_stop(leaves, sequences, running, others, constraints)
            if plan is not None:
                return plan
        return self._fallback(root, others, constraints)

    # ------------------------------------------------------------------ search
    def _stage_cost(self, batch: EgoBatch) -> np.ndarray:
        goal = (batch.mode == Mode.CRUISE) & batch.at_target(self.params)
        return np.where(goal, self._goal_cost, self._cost[batch.mode])

    def _expand(self, root: EgoBatch, others: OthersPrediction, constraints: Constraints, prune: bool):
        """All mode sequences f allows over the horizon; with ``prune``, only the safe ones.

        Returns the leaves (EgoBatch at step N), their sequences ``(L, N)``, running costs
        ``Σ_{i<N} J(s(i))`` and the first step at which each reached the goal (inf if none).
        Without pruning, the running cost is replaced by ``(first_bad, clearance)``: the first
        period in which a constraint breaks (inf if none) and the smallest clearance [m] seen.
        """
        p = self.params
        batch = root
        sequences = np.zeros((1, 0), dtype=np.int64)
        running = self._stage_cost(root)
        goal_step = np.where(self._is_goal(root), 0.0, np.inf)
        clearance = np.full(1, np.inf)
        first_bad = np.full(1, np.inf)  # first period with a broken constraint
        for i in range(self.horizon):
            k = i * p.substeps
            mask = batch.allowed(p)
            if prune:
                mask[:, Mode.QLC] &= ~constraints.qlc_blocked(k, batch.x)
            parent, child_mode = np.nonzero(mask)
            children = batch.take(parent)
            children.switch(child_mode, p)
            xs, lats, settled = _advance(children, p)
            sequences = np.column_stack([sequences[parent], child_mode])
            running, goal_step, clearance = running[parent], goal_step[parent], clearance[parent]
            if prune:
                keep = ~constraints.violated(k, xs, lats, settled)
                children = children.take(keep)
                sequences, running, goal_step = sequences[keep], running[keep], goal_step[keep]
            else:
                clearance = np.minimum(clearance, constraints.clearance(k, xs, lats, settled))
                bad = constraints.violated(k, xs, lats, settled)
                first_bad = np.where(np.isinf(first_bad[parent]) & bad, float(i), first_bad[parent])
            goal_step = np.where(np.isinf(goal_step) & self._is_goal(children), i + 1.0, goal_step)
            if i + 1 < self.horizon:
                running = running + self._stage_cost(children)
            batch = children
            if len(batch) == 0:
                break
        if prune:
            return batch, sequences, running, goal_step
        return batch, sequences, (first_bad, clearance), goal_step

    def _is_goal(self, batch: EgoBatch) -> np.ndarray:
        return (batch.mode == Mode.CRUISE) & batch.at_target(self.params)

    def _best(self, leaves, sequences, running, goal_step, others, constraints) -> Plan | None:
        """Branch and bound over the leaves: roll out π̄ in order of running cost."""
        order = np.lexsort((np.arange(len(running)), running))
        best_value, best_goal, best_index = np.inf, np.inf, -1
        evaluated = 0
        for start in range(0, len(order), CHUNK):
            chunk = order[start : start + CHUNK]
            if running[chunk[0]] > best_value:
                break
            terminal, terminal_goal = self._rollout(leaves.take(chunk), others, constraints)
            evaluated += len(chunk)
            value = running[chunk] + terminal
            goal = np.minimum(goal_step[chunk], terminal_goal)
            for j in range(len(chunk)):  # small: keep the tie rules explicit
                if value[j] < best_value or (value[j] == best_value and goal[j] < best_goal):
                    best_value, best_goal, best_index = value[j], goal[j], chunk[j]
        if best_index < 0 or not np.isfinite(best_value):
            return None
        return Plan(
            modes=sequences[best_index].tolist(),
            value=float(best_value),
            goal_step=float(best_goal),
            feasible=True,
            fallback=False,
            leaves=evaluated,
        )

    def _rollout(self, batch: EgoBatch, others: OthersPrediction, constraints: Constraints):
        """J̄ of each state by π̄ until the goal: (cost (E,), goal step (E,)); inf if unsafe."""
        p = self.params
        total = np.zeros(len(batch))
        goal_at = np.full(len(batch), np.inf)
        ids = np.arange(len(batch))
        reached = self._is_goal(batch)
        goal_at[reached] = self.horizon
        batch, ids = batch.take(~reached), ids[~reached]
        k = self.horizon * p.substeps
        for step in range(self.rollout_steps):
            if len(ids) == 0:
                break
            total[ids] += self._cost[batch.mode]
            modes = baseline_modes(batch, k, others, p, respect_d_safe=True)
            unsafe = (modes == Mode.QLC) & constraints.qlc_blocked(k, batch.x)
            batch.switch(modes, p)
            xs, lats, settled = _advance(batch, p)
            unsafe |= constraints.violated(k, xs, lats, settled)
            total[ids[unsafe]] = np.inf
            reached = self._is_goal(batch) & ~unsafe
            goal_at[ids[reached]] = self.horizon + step + 1
            keep = ~unsafe & ~reached
            batch, ids = batch.take(keep), ids[keep]
            k += p.substeps
        total[ids] = np.inf  # never reached the goal within the cap
        return total, goal_at

    # ------------------------------------------------------------------ fallback
    def _safe_stop(self, leaves, sequences, running, others, constraints) -> Plan | None:
        """Goal out of reach: the cheapest safe horizon plan from which a safe stop exists.

        From each leaf, :func:`stop_modes` brakes to a standstill in a lane (abandoning a lane
        change in progress); the leaf is kept if that rollout keeps C1 and C3.
        """
        p = self.params
        order = np.lexsort((np.arange(len(running)), running))
        for start in range(0, len(order), CHUNK):
            chunk = order[start : start + CHUNK]
            batch, ids = leaves.take(chunk), np.arange(len(chunk))
            safe = np.ones(len(chunk), dtype=bool)
            k = self.horizon * p.substeps
            for _ in range(self.rollout_steps):
                stopped = (batch.v <= 0.0) & (batch.settled_lane() >= 0) & (batch.mode == Mode.BRAKING)
                batch, ids = batch.take(~stopped), ids[~stopped]
                if len(ids) == 0:
                    break
                batch.switch(stop_modes(batch), p)
                xs, lats, settled = _advance(batch, p)
                unsafe = constraints.violated(k, xs, lats, settled)
                safe[ids[unsafe]] = False
                batch, ids = batch.take(~unsafe), ids[~unsafe]
                k += p.substeps
            safe[ids] = False  # not stopped within the cap
            if safe.any():
                best = chunk[np.flatnonzero(safe)[0]]
                return Plan(
                    modes=sequences[best].tolist(),
                    value=float("inf"),
                    goal_step=float("inf"),
                    feasible=False,
                    fallback=True,
                    leaves=start + len(chunk),
                )
        return None

    def _fallback(self, root: EgoBatch, others: OthersPrediction, constraints: Constraints) -> Plan:
        """No feasible sequence: the allowed first mode with the largest predicted clearance."""
        _, sequences, (first_bad, clearance), _ = self._expand(root, others, constraints, prune=False)
        # Latest first violation, then the largest clearance, then the gentlest first mode.
        preference = FALLBACK_PREFERENCE[sequences[:, 0]]
        best = np.lexsort((np.arange(len(clearance)), preference, -clearance, -first_bad))[0]
        return Plan(
            modes=sequences[best].tolist(),
            value=float("inf"),
            goal_step=float("inf"),
            feasible=False,
            fallback=True,
            leaves=len(sequences),
        )


def stop_modes(batch: EgoBatch) -> np.ndarray:
    """The safe-stop policy: abandon or finish the lateral motion, then brake to a standstill."""
    complete = batch.lateral_complete()
    moving_laterally = ((batch.mode == Mode.QLC) | (batch.mode == Mode.RETURN)) & ~complete
    return np.where(
        moving_laterally,
        Mode.RETURN,
        np.where((batch.mode == Mode.QLC) | (batch.mode == Mode.RETURN), Mode.CRUISE, Mode.BRAKING),
    ).astype(np.int64)


def _advance(batch: EgoBatch, p: ModelParameters) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Advance one period; also the lane held without lateral motion throughout (-1 if none)."""
    before = batch.settled_lane()
    xs, lats = batch.advance(p)
    after = batch.settled_lane()
    return xs, lats, np.where(before == after, before, -1)


def _pair(value, name: str) -> tuple[float, float]:
    try:
        low, high = (float(v) for v in value)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: expected a (min, max) pair of numbers, got {value!r}") from None
    if not (np.isfinite(low) and np.isfinite(high)):
        raise ValueError(f"{name}: expected finite numbers, got {value!r}")
    return low, high
