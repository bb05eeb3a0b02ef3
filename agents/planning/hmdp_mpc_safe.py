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
  is still there while they stay within them;
* **emergency braking** in the fallback: Braking decelerates at de, or up to the vehicle's limit
  when the worst-case vehicle ahead needs it (:func:`hmdp_gym.braking.braking_acceleration`);
* the paper's fixed d_safe = 15 m is replaced, in the nominal constraints that rank the plans,
  by the distance the Braking mode stops short of the worst case (2 m): safety comes from the fail-safe check, not
  from a distance that dense traffic never offers;
* **hysteresis**: a lane change is begun only if its fallback keeps twice the margin that
  continuing one needs, so a decision does not flicker at the edge of feasibility.

If no plan is admissible — the others broke the assumptions, so what was verified under them no
longer holds — the agent takes the paper planner's last resort: the first mode whose nominal
prediction keeps the largest clearance. Following instead the fallback verified at the previous
decision (under the assumptions just broken) drove the ego, finishing its lane change, into the
surging followers of the adversarial families. ``diagnostics["fallback_modes"]`` is the verified
fallback of the plan taken.
"""

from __future__ import annotations

from dataclasses import replace

import gymnasium as gym
import numpy as np

from agents.planning import safe_search_kernels as safe_kernels
from agents.planning import search_kernels as kernels
from agents.planning.ego_kernels import ego_row
from agents.planning.fail_safe import FailSafeCheck, ending_from_config
from agents.planning.gap_acceptance import GapAcceptance
from agents.planning.hmdp_mpc import HMDPMPCAgent, Plan, _fallback_plan
from agents.planning.prediction import OthersPrediction
from agents.planning.safety import SafetyAssumptions
from hmdp_gym.hmdp import Mode
from hmdp_gym.models import STOP_MARGIN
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
        self._verified, self._source, self._fallback_modes = False, None, []
        self._gaps = GapAcceptance(self.params, self.assumptions, self.ending)
        # π̄ of the rollouts: begin a lane change only into a gap that survives the worst case
        self._policy = tuple(self._gaps.kernel_policy(hold=self.horizon * self.params.period))
        self._rollouts = kernels.gap_rollouts_entry

    def act(self, obs: np.ndarray, info: dict | None = None) -> int:
        mode = super().act(obs, info)
        self.diagnostics["fail_safe"] = self._verified
        self.diagnostics["fallback_source"] = self._source
        self.diagnostics["fallback_modes"] = self._fallback_modes
        return mode

    # ------------------------------------------------------------------ the plan
    def plan(self, scene: Scene) -> Plan:
        p = self.params
        self.check.prepare(scene)
        steps = (self.horizon + self.rollout_steps) * p.substeps
        vehicles = tuple(OthersPrediction(scene, p, steps, hold=self.horizon * p.period).tables())
        root = ego_row(scene, p, self._ego)
        handover = self.ending.after_goal != "agent"
        worst, check, driver = self.check.inputs.fields()
        leaves, sequences, running, goal_step, fallbacks, counts, viable, easy = (
            safe_kernels.expand_safe_entry(
                root, self.horizon, handover, vehicles, self._model, worst, check, driver
            )
        )
        plan = None
        if len(leaves):
            plan = self._choose(leaves, sequences, running, goal_step, viable, easy, vehicles)
        if plan is not None:
            first = next(i for i, s in enumerate(sequences.tolist()) if s == plan.modes)
            self._fallback_modes = [Mode(m).label for m in fallbacks[first, : counts[first]]]
            self._verified, self._source = True, None
            return plan
        self._verified, self._source, self._fallback_modes = False, "last-resort", []
        return self._fallback(root, vehicles)

    def _choose(self, leaves, sequences, running, goal_step, viable, easy, vehicles) -> Plan:
        """The best safe plan: the least J + J̄ among those that need no emergency braking nominally,
        else among all that may reach the goal; if none may, the cheapest safe plan (preferring
        those that need no emergency braking)."""
        for rows in (np.flatnonzero(viable & easy), np.flatnonzero(viable)):
            if len(rows):
                plan = self._best(leaves[rows], sequences[rows], running[rows], goal_step[rows], vehicles)
                if plan is not None:
                    return plan
        order = np.lexsort((np.arange(len(running)), running, ~easy))
        return replace(_fallback_plan(sequences[order[0]], leaves=len(leaves)), fallback=False)
