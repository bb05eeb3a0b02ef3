"""``hmdp-mpc-safe``: the paper's HMDP-MPC made fail-safe.

The structure is the paper's Algorithm 1 (:class:`agents.planning.hmdp_mpc.HMDPMPCAgent`): the
five modes, the transition function f, the cost J, a search over the mode sequences of the
horizon with the baseline policy's cost-to-go J̄, on the paper's constant-acceleration model of the
others. What changes is what makes a plan admissible:

* **fail-safe** (Pek & Althoff): a plan is kept only if, after each of its periods, the ego still
  has a fallback — abandon the lane change and brake in the lane, or finish it and let the
  post-goal window follow (:mod:`agents.planning.fallback`) — that no vehicle can touch while it
  stays within the :class:`agents.planning.safety.SafetyAssumptions` (bounded surprise, bounded
  accelerations, followers that react). Its first period is so too, so the plan executed next is
  safe whatever the others do within those bounds, and at the next decision the verified fallback
  is still there if nothing better is;
* **emergency braking** in the fallback: Braking decelerates at de, or up to the vehicle's limit
  when the worst-case vehicle ahead needs it (:func:`hmdp_gym.braking.braking_acceleration`);
* the paper's fixed d_safe = 15 m is replaced, in the nominal constraints that rank the plans,
  by the distance the Braking mode stops short of the worst case (2 m): safety comes from the fail-safe check, not
  from a distance that dense traffic never offers;
* **hysteresis**: a lane change is begun only if its fallback keeps twice the margin that
  continuing one needs, so a decision does not flicker at the edge of feasibility.

If no plan is admissible, the agent follows the fallback verified at the previous decision; if
there is none (the assumptions were broken), the paper planner's last resort (largest clearance).
"""

from __future__ import annotations

from dataclasses import replace

import gymnasium as gym
import numpy as np

from agents.planning.abstract_model import (
    CRUISE,
    QLC,
    EgoBatch,
)
from agents.planning.constraints import Constraints
from agents.planning.fail_safe import FailSafeCheck, ending_from_config
from agents.planning.gap_acceptance import GapAcceptance, comfortable, safe_baseline_modes
from agents.planning.hmdp_mpc import HMDPMPCAgent, Plan, _advance, _fallback_plan
from agents.planning.prediction import OthersPrediction
from agents.planning.safety import SafetyAssumptions
from hmdp_gym.braking import STOP_MARGIN
from hmdp_gym.observation import Scene

NOMINAL_D_SAFE = STOP_MARGIN  # distance the nominal constraints keep [m]: where Braking stops


class HMDPMPCSafeAgent(HMDPMPCAgent):
    """HMDP-MPC with a fail-safe check on every period of every plan.

    :param env: the env (static config and spaces only)
    :param horizon: N_h, decisions predicted [-]
    :param rollout_steps: cap on the baseline rollout that gives J̄ [decisions]
    :param costs: J per mode (default: the env's)
    :param assumptions: overrides of :class:`SafetyAssumptions` (surprise, max_acceleration, ...)
    :param model: overrides of the model parameters (t_qlc, de, ac, collision_margin, d_safe)
    """

    name = "hmdp-mpc-safe"

    def __init__(
        self,
        env: gym.Env,
        horizon: int = 4,
        rollout_steps: int = 40,
        costs: dict | None = None,
        assumptions: dict | None = None,
        **model: float,
    ) -> None:
        model = {"d_safe": NOMINAL_D_SAFE, **model}
        super().__init__(env, horizon=horizon, rollout_steps=rollout_steps, costs=costs, **model)
        self.assumptions = SafetyAssumptions.from_kwargs(assumptions or {})
        self.ending = ending_from_config(self.config)
        self.check = FailSafeCheck(self.params, self.ending, self.assumptions, horizon)
        self._verified, self._source = False, None
        self._gaps = GapAcceptance(self.params, self.assumptions, self.ending)
        self._stored: list[int] = []  # the verified fallback's modes for the coming periods

    def reset(self, seed: int | None = None) -> None:
        super().reset(seed)
        self._stored = []

    def act(self, obs: np.ndarray, info: dict | None = None) -> int:
        mode = super().act(obs, info)
        self.diagnostics["fail_safe"] = self._verified
        self.diagnostics["fallback_source"] = self._source
        return mode

    # ------------------------------------------------------------------ the plan
    def plan(self, scene: Scene) -> Plan:
        p = self.params
        self.check.prepare(scene)
        steps = (self.horizon + self.rollout_steps) * p.substeps
        others = self._others = OthersPrediction(scene, p, steps, hold=self.horizon * p.period)
        constraints = Constraints(others, p)
        root = EgoBatch.from_scene(scene, p)
        found = self._expand_safe(root, constraints)
        leaves, sequences, running, goal_step, fallbacks, viable, easy = found
        plan = None
        if len(leaves):
            plan = self._choose(leaves, sequences, running, goal_step, viable, easy, others, constraints)
        if plan is not None:
            first = next(i for i, s in enumerate(sequences.tolist()) if s == plan.modes)
            self._stored = fallbacks[first]
            self._verified, self._source = True, None
            return plan
        self._verified = False
        if self._stored:
            mode = self._stored.pop(0)
            if root.allowed(p)[0, mode]:
                self._source = "stored"
                return _fallback_plan(np.array([mode]), leaves=0)
        self._stored, self._source = [], "last-resort"
        return self._fallback(root, others, constraints)

    def _choose(self, leaves, sequences, running, goal_step, viable, easy, others, constraints) -> Plan:
        """The best safe plan: the least J + J̄ among those that need no emergency braking nominally,
        else among all that may reach the goal; if none may, the cheapest safe plan (preferring
        those that need no emergency braking)."""
        for rows in (np.flatnonzero(viable & easy), np.flatnonzero(viable)):
            if len(rows):
                plan = self._best(
                    leaves.take(rows), sequences[rows], running[rows], goal_step[rows], others, constraints
                )
                if plan is not None:
                    return plan
        order = np.lexsort((np.arange(len(running)), running, ~easy))
        return replace(_fallback_plan(sequences[order[0]], leaves=len(leaves)), fallback=False)

    def _baseline(self, batch: EgoBatch, k, others: OthersPrediction) -> np.ndarray:
        """π̄: begin a lane change into a gap that survives the worst case (:mod:`gap_acceptance`)."""
        return safe_baseline_modes(batch, k, others, self.params, self._gaps)

    # ------------------------------------------------------------------ search
    def _expand_safe(self, root: EgoBatch, constraints: Constraints):
        """The mode sequences f allows whose every period leaves a verified fallback.

        Returns the leaves, their sequences ``(L, N)``, running costs, goal steps (as the paper
        planner's ``_expand``), per leaf the verified fallback after its first period (a list of
        modes), which leaves may go on to the goal (a lane change in progress that cannot be
        finished safely must be abandoned: its J̄ is not the baseline's), and which plans never
        need emergency braking nominally (:func:`comfortable`, preferred).
        """
        p, n = self.params, self.params.substeps
        batch = root
        sequences = np.zeros((1, 0), dtype=np.int64)
        running = self._stage_cost(root)
        goal_step = np.where(self._is_goal(root), 0.0, np.inf)
        executed = root.take(np.zeros(1, dtype=np.int64))  # each plan as the low level runs it at worst
        history = (np.zeros((0, 1)), np.zeros((0, 1)))  # its x, lat on the grid k = 1..
        lat0 = root.lat()
        fallbacks = [[]]
        easy = np.ones(1, dtype=bool)  # no node needs emergency braking nominally
        for i in range(self.horizon):
            k = i * n
            mask = batch.allowed(p)
            handed_over = np.isfinite(goal_step) & (self.ending.after_goal != "agent")
            mask[handed_over] = False
            mask[handed_over, CRUISE] = True  # after the goal the env decides, not the agent
            parent, child_mode = np.nonzero(mask)
            children = batch.take(parent)
            starting = (child_mode == QLC) & (children.mode != QLC)
            children.switch(child_mode, p)
            xs, lats, settled = _advance(children, p)
            executed = executed.take(parent)
            executed.switch(child_mode, p)
            xs_w, lats_w = self.check.driver.period(executed, k)
            sequences = np.column_stack([sequences[parent], child_mode])
            running, goal_step = running[parent], goal_step[parent]
            easy = easy[parent] & comfortable(children, (i + 1) * n, self._others, p)
            history = (np.vstack([history[0][:, parent], xs_w]), np.vstack([history[1][:, parent], lats_w]))
            keep = ~constraints.violated(k, xs, lats, settled)
            safe, finishable, found = self.check.nodes(executed, (i + 1) * n, history, lat0, starting)
            if i == 0:
                fallbacks = found
            else:
                fallbacks = [fallbacks[j] for j in parent.tolist()]
            keep &= safe | handed_over[parent]
            index = np.flatnonzero(keep)
            children, executed = children.take(index), executed.take(index)
            sequences, running, goal_step = sequences[index], running[index], goal_step[index]
            history, easy = (history[0][:, index], history[1][:, index]), easy[index]
            fallbacks = [fallbacks[j] for j in index.tolist()]
            viable = finishable[index]
            goal_step = np.where(np.isinf(goal_step) & self._is_goal(children), i + 1.0, goal_step)
            if i + 1 < self.horizon:
                running = running + self._stage_cost(children)
            batch = children
            if len(batch) == 0:
                break
        return batch, sequences, running, goal_step, fallbacks, viable, easy
