"""HMDP-MPC: the paper's Algorithm 1 as a policy over the env's modes.

At every decision the planner minimises ``Σ_{i<N_h} J(s(i)) + J̄(s(N_h))`` over the mode sequences
the transition function f allows (at most 5^N_h, all expanded at once in numpy), on the abstract
models of :mod:`agents.planning.abstract_model`, subject to the safety constraints at every predicted
step; the first mode of the best sequence is requested. J̄ is the cost-to-go of the baseline
policy π̄ (the rule-based agent, :func:`agents.rule_based.baseline_modes`) rolled out on the same
model until the goal; a rollout that breaks a constraint or misses the goal within
``rollout_steps`` gives J̄ = ∞. All leaves are rolled out together, one period at a time, and a
rollout stops as soon as its cost so far plus an admissible lower bound on the rest (the lane
change still to be driven, at c3 per period) exceeds the best value found: branch and bound,
still exact. Two shortcuts leave every value as stepping would give it: a rollout in a QLC
from the right lane is finished in closed form (π̄ never reverses one), and when only a few
rollouts are left, all waiting in the right lane, the periods before the first of them switches
mode are evaluated at once. Ties go to the sequence that reaches the goal sooner, then to the
lower running cost, then to the first in the order of expansion.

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
from agents.planning.abstract_model import (
    ACCELERATION,
    BRAKING,
    CRUISE,
    QLC,
    EgoBatch,
    ModelParameters,
    action_labels,
    constant_acceleration,
    indices,
    parameters_from_config,
)
from agents.planning.constraints import Constraints
from agents.planning.fallback import stop_modes
from agents.planning.prediction import PREDICTIONS, OthersPrediction
from agents.planning.rule_based import baseline_modes
from hmdp_gym import hmdp
from hmdp_gym.constants import COMPLETE_TOLERANCE
from hmdp_gym.hmdp import Mode
from hmdp_gym.observation import Scene, decode

WINDOW = 20  # periods a waiting rollout is jumped ahead at most at once
WINDOW_ROWS = 16  # jump ahead only when this few rollouts are left (else one of them switches soon)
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
        goal = (batch.mode == CRUISE) & batch.at_target(self.params)
        return np.where(goal, self._goal_cost, self._cost[batch.mode])

    def _expand(self, root: EgoBatch, others: OthersPrediction, constraints: Constraints, prune: bool):
        """All mode sequences f allows over the horizon; with ``prune``, only the safe ones.

        Returns the leaves (EgoBatch at step N), their sequences ``(L, N)``, running costs
        ``Σ_{i<N} J(s(i))`` and the first step at which each reached the goal (inf if none).
        Without pruning, the running cost is replaced by ``(first_bad, clearance)``: the first
        period with a predicted collision (inf if none) and the smallest clearance [m] seen.
        """
        p = self.params
        batch = root
        sequences = np.zeros((1, 0), dtype=np.int64)
        running = self._stage_cost(root)
        goal_step = np.where(self._is_goal(root), 0.0, np.inf)
        clearance = np.full(1, np.inf)
        first_bad = np.full(1, np.inf)  # first period with a predicted collision
        for i in range(self.horizon):
            k = i * p.substeps
            mask = batch.allowed(p)
            if prune:
                mask[:, QLC] &= ~constraints.qlc_blocked(k, batch.x)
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
                period_clearance = constraints.clearance(k, xs, lats, settled)
                clearance = np.minimum(clearance, period_clearance)
                touching = period_clearance < 0.0  # the last resort ranks collisions, not C1/C2
                first_bad = np.where(np.isinf(first_bad[parent]) & touching, float(i), first_bad[parent])
            goal_step = np.where(np.isinf(goal_step) & self._is_goal(children), i + 1.0, goal_step)
            if i + 1 < self.horizon:
                running = running + self._stage_cost(children)
            batch = children
            if len(batch) == 0:
                break
        if prune:
            return batch, sequences, running, goal_step
        return batch, sequences, (first_bad, clearance), goal_step

    def _baseline(self, batch: EgoBatch, k, others: OthersPrediction) -> np.ndarray:
        """π̄, the baseline policy of the rollouts: the rule-based agent with the QLC constraint."""
        return baseline_modes(batch, k, others, self.params, respect_d_safe=True)

    def _is_goal(self, batch: EgoBatch) -> np.ndarray:
        return (batch.mode == CRUISE) & batch.at_target(self.params)

    def _best(self, leaves, sequences, running, goal_step, others, constraints) -> Plan | None:
        """The leaf of least value (then the earliest goal, the least running cost, the first).

        All leaves are rolled out together; a rollout stops as soon as its cost so far plus a
        lower bound on the rest (:meth:`_cost_to_go_bound`) exceeds the best value found, so it
        could neither win nor tie (branch and bound, exact).
        """
        value, goal, pruned = self._rollout(leaves, running, goal_step, others, constraints)
        if not np.count_nonzero(np.isfinite(value)):
            return None
        best = np.lexsort((np.arange(len(value)), running, goal, value))[0]
        return Plan(
            modes=sequences[best].tolist(),
            value=float(value[best]),
            goal_step=float(goal[best]),
            feasible=True,
            fallback=False,
            leaves=len(value),
            pruned=pruned,
        )

    def _rollout(
        self, leaves: EgoBatch, running, goal_step, others: OthersPrediction, constraints: Constraints
    ):
        """Value ``running + J̄`` of each leaf by rolling out π̄ until the goal, ``(L,)``; inf if
        unsafe, capped or pruned (value above the best). Also the goal step and the pruned count."""
        p = self.params
        count = len(leaves)
        total = np.zeros(count)
        goal_at = np.full(count, np.inf)
        reached = self._is_goal(leaves)
        goal_at[reached] = self.horizon
        best = running[reached].min() if np.count_nonzero(reached) else np.inf
        ids = indices(~reached)
        batch = leaves.take(ids)
        base = running[ids]  # running cost + J̄ so far, per live rollout
        pruned = 0
        k = self.horizon * p.substeps
        step, steady = 0, False
        while step < self.rollout_steps:
            if len(ids) == 0:
                break
            if steady and len(ids) <= WINDOW_ROWS:  # few rollouts, all waiting: jump ahead
                jump, unsafe = self._wait(batch, step, k, others, constraints)
                if jump:
                    if np.count_nonzero(unsafe):
                        total[ids[unsafe]] = np.inf
                        keep = indices(~unsafe)
                        ids, base, batch = ids.take(keep), base.take(keep), batch.take(keep)
                    for _ in range(jump):  # the mode's cost per period, summed in order
                        cost = self._cost[batch.mode]
                        total[ids] += cost
                        base = base + cost
                    step, k = step + jump, k + jump * p.substeps
                    steady = False
                    continue
            if np.isfinite(best):  # bound: prune what can no longer win or tie
                hopeless = base + self._cost_to_go_bound(batch) > best + 1e-9 * max(1.0, abs(best))
                if np.count_nonzero(hopeless):
                    pruned += np.count_nonzero(hopeless)
                    total[ids[hopeless]] = np.inf
                    keep = indices(~hopeless)
                    ids, base, batch = ids.take(keep), base.take(keep), batch.take(keep)
                    if len(ids) == 0:
                        break
            cost = self._cost[batch.mode]
            total[ids] += cost
            base = base + cost
            modes = self._baseline(batch, k, others)
            unsafe = (modes == QLC) & constraints.qlc_blocked(k, batch.x)
            steady = np.array_equal(modes, batch.mode)
            batch.switch(modes, p)
            xs, lats, settled = _advance(batch, p)
            unsafe |= constraints.violated(k, xs, lats, settled)
            reached = self._is_goal(batch) & ~unsafe
            done = unsafe | reached
            if np.count_nonzero(done):
                total[ids[unsafe]] = np.inf
                goal_at[ids[reached]] = self.horizon + step + 1
                if np.count_nonzero(reached):
                    best = min(best, (running[ids[reached]] + total[ids[reached]]).min())
                keep = indices(~done)
                ids, base, batch = ids.take(keep), base.take(keep), batch.take(keep)
            k += p.substeps
            step += 1
            # A lane change under way is never reversed by π̄: finish it in closed form.
            changing = (batch.mode == QLC) & (batch.lane == 0) & batch.m_active
            if np.count_nonzero(changing):
                rows = indices(changing)
                periods, unsafe = self._finish_lane_change(batch.take(rows), step, k, constraints)
                finished = ids.take(rows)
                part = total[finished]
                for j in range(int(periods.max(initial=0)) + 1):  # c3 per period, summed in order
                    part = np.where(j <= periods, part + self._cost[QLC], part)
                total[finished] = np.where(unsafe, np.inf, part)
                goal_at[finished] = np.where(unsafe, np.inf, self.horizon + step + periods + 1)
                if not np.all(unsafe):
                    best = min(best, (running[finished] + total[finished]).min())
                keep = indices(~changing)
                ids, base, batch = ids.take(keep), base.take(keep), batch.take(keep)
        total[ids] = np.inf  # never reached the goal within the cap
        return running + total, np.minimum(goal_step, goal_at), pruned

    def _wait(self, batch: EgoBatch, step: int, k: int, others: OthersPrediction, constraints: Constraints):
        """Rollouts waiting in the right lane (Braking or Acceleration), from rollout step ``step``:
        the periods over which π̄ keeps every one of them in its mode, evaluated at once.

        The mode is assumed held for up to WINDOW periods; π̄ is evaluated at each of their
        starts (one stacked call) and the window is cut before the first period in which any
        hypothesis would switch. Returns that number of periods J (0: nothing gained) and
        which hypotheses break C1/C3 within them, ``(B,)``.
        """
        p = self.params
        n, b = p.substeps, len(batch)
        waiting = (
            (batch.lane == 0) & ~batch.m_active & ((batch.mode == BRAKING) | (batch.mode == ACCELERATION))
        )
        span = min(WINDOW, self.rollout_steps - step)
        if span < 2 or np.count_nonzero(waiting) < b:
            return 0, None
        xs, vs = constant_acceleration(
            batch.x, batch.v, p.acceleration[batch.mode], span * n, p.dt, every_speed=True
        )
        starts_x = np.vstack([batch.x[None, :], xs[n - 1 :: n][: span - 1]]).ravel()  # (span·B,)
        starts_v = np.vstack([batch.v[None, :], vs[n - 1 :: n][: span - 1]]).ravel()
        zeros = np.zeros(span * b)
        stacked = EgoBatch(
            batch.lane_width, x=starts_x, v=starts_v, mode=np.tile(batch.mode, span),
            lane=np.zeros(span * b, dtype=np.int64), m_active=np.zeros(span * b, dtype=bool),
            m_start=zeros, m_target=zeros, m_elapsed=zeros, m_duration=zeros,
        )  # fmt: skip
        grid = np.repeat(k + n * np.arange(span), b)
        switches = (self._baseline(stacked, grid, others) != stacked.mode).reshape(span, b)
        changed = switches.any(axis=1)
        jump = int(np.argmax(changed)) if changed.any() else span
        if jump == 0:
            return 0, None
        held = xs[: jump * n]
        bad = constraints.violations(k, held, np.zeros_like(held), np.zeros(b, dtype=np.int64))
        batch.x, batch.v = held[-1].copy(), vs[jump * n - 1].copy()
        return jump, bad.any(axis=0)

    def _finish_lane_change(self, batch: EgoBatch, step: int, k: int, constraints: Constraints):
        """π̄ from rollout step ``step`` (grid index k) for hypotheses in a QLC from the right lane.

        The rule holds the QLC until its lateral path is complete (R more periods, C2 checked at
        each of their decisions), then recovers to Cruise for one period, reaching the goal. All
        R + 1 periods are evaluated at once, exactly as stepping would (constant speed, the
        manoeuvre clock summed per T_l). Returns R ``(B,)`` and whether the rollout is unsafe or
        misses the cap ``(B,)``.
        """
        p = self.params
        n, b = p.substeps, len(batch)
        left = self.rollout_steps - step  # periods before the cap
        estimate = np.ceil((batch.m_duration - batch.m_elapsed) / p.period + 1e-6)
        span = int(min(estimate.max(initial=0.0) + 2.0, left))  # periods computed
        if span < 1:
            return np.zeros(b, dtype=np.int64), np.ones(b, dtype=bool)
        elapsed = np.empty((span * n + 1, b))
        elapsed[0] = batch.m_elapsed
        elapsed[1:] = p.dt
        elapsed = np.cumsum(elapsed, axis=0)[1:]  # (span·n, B)
        complete = elapsed[n - 1 :: n] >= batch.m_duration - COMPLETE_TOLERANCE  # at each period's end
        periods = np.where(complete.any(axis=0), np.argmax(complete, axis=0) + 1, span)  # R
        capped = periods + 1 > left  # the goal after period R is past the cap
        xs, _ = constant_acceleration(batch.x, batch.v, np.zeros(b), span * n, p.dt)
        lats = batch._lat_at(elapsed, batch.lane * batch.lane_width)
        period_of = np.arange(span * n)[:, None] // n  # (span·n, 1)
        settled = np.where(period_of == periods, 1, -1)  # the final Cruise period holds the left lane
        bad = constraints.violations(k, xs, lats, settled) & (period_of <= periods)
        unsafe = capped | bad.any(axis=0)
        # C2 at each decision that holds the QLC (periods 0 .. R-1), from the x it starts at.
        starts = np.vstack([batch.x[None, :], xs[n - 1 :: n][: span - 1]])  # (span, B)
        for j in range(int(min(periods.max(initial=0), span))):
            unsafe |= (j < periods) & constraints.qlc_blocked(k + j * n, starts[j])
        return periods, unsafe

    def _cost_to_go_bound(self, batch: EgoBatch) -> np.ndarray:
        """Admissible lower bound on J̄ of each state (B,), this period's cost included.

        The goal needs the lane change complete: from the right lane, a QLC must run its whole
        duration (from the current reference at the earliest, which a Return only lowers), and
        every period it takes costs c3. States already in or at the left lane get their mode's
        cost only.
        """
        p = self.params
        cost = self._cost[batch.mode]
        qlc = batch.mode == QLC
        remaining = np.where(
            qlc & batch.m_active,
            batch.m_duration - batch.m_elapsed,
            p.t_qlc * np.abs(p.lane_width - batch.lat()) / p.lane_width,
        )
        periods = np.maximum(np.ceil(remaining / p.period - 1e-6), 0.0)
        c3 = self._cost[QLC]
        bound = np.where(qlc, c3 * (periods + 1.0), cost + c3 * periods)
        return np.where(batch.lane == 1, cost, bound)

    # ------------------------------------------------------------------ fallback
    def _safe_stop(self, leaves, sequences, running, others, constraints) -> Plan | None:
        """Goal out of reach: the cheapest safe horizon plan from which a safe stop exists.

        From each leaf, :func:`stop_modes` brakes to a standstill in a lane (abandoning a lane
        change in progress); the leaf is kept if that rollout keeps C1 and C3. The first safe
        leaf in order of running cost is taken.
        """
        p = self.params
        safe = np.ones(len(leaves), dtype=bool)
        batch, ids = leaves.take(np.arange(len(leaves))), np.arange(len(leaves))
        k = self.horizon * p.substeps
        for _ in range(self.rollout_steps):
            stopped = (batch.v <= 0.0) & (batch.settled_lane() >= 0) & (batch.mode == BRAKING)
            if np.count_nonzero(stopped):
                batch, ids = batch.take(~stopped), ids[~stopped]
            if len(ids) == 0:
                break
            batch.switch(stop_modes(batch), p)
            xs, lats, settled = _advance(batch, p)
            unsafe = constraints.violated(k, xs, lats, settled)
            if np.count_nonzero(unsafe):
                safe[ids[unsafe]] = False
                batch, ids = batch.take(~unsafe), ids[~unsafe]
            k += p.substeps
        safe[ids] = False  # not stopped within the cap
        if not np.count_nonzero(safe):
            return None
        order = np.lexsort((np.arange(len(running)), running))
        return _fallback_plan(sequences[order[safe[order]][0]], leaves=len(leaves))

    def _fallback(self, root: EgoBatch, others: OthersPrediction, constraints: Constraints) -> Plan:
        """No feasible sequence: the allowed first mode with the largest predicted clearance."""
        _, sequences, (first_bad, clearance), _ = self._expand(root, others, constraints, prune=False)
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
