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

import math
from dataclasses import replace

import gymnasium as gym
import numpy as np

from agents.planning.abstract_model import (
    CRUISE,
    QLC,
    Constraints,
    EgoBatch,
    OthersPrediction,
)
from agents.planning.fallback import AFTER_GOAL, Ending, WorstCaseDriver
from agents.planning.gap_acceptance import GapAcceptance, comfortable, safe_baseline_modes
from agents.planning.hmdp_mpc import HMDPMPCAgent, Plan, _advance, _fallback_plan
from agents.planning.safety import SafetyAssumptions, WorstCase
from hmdp_gym.braking import STOP_MARGIN
from hmdp_gym.observation import Scene

NOMINAL_D_SAFE = STOP_MARGIN  # distance the nominal constraints keep [m]: where Braking stops


def ending_from_config(config: dict) -> Ending:
    """How the env goes on after the goal, from its static config."""
    after_goal = config.get("after_goal")
    if after_goal is None:  # an env of the goal-terminated protocol
        after_goal = "terminate" if config.get("terminate_on_goal", True) else "agent"
    if after_goal not in AFTER_GOAL:
        raise ValueError(f"config.after_goal: expected one of {list(AFTER_GOAL)}, got {after_goal!r}")
    return Ending(
        after_goal=after_goal,
        window=float(config.get("after_goal_duration", 5.0)),
        de=float(config["de"]),
        emergency=float(config.get("emergency_deceleration", config["de"])),
        emergency_braking=bool(config.get("emergency_braking", False)),
    )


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
        self._strict = replace(self.assumptions, margin=2.0 * self.assumptions.margin)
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
        worst = self._worst = WorstCase(scene, p, self._grid_steps(scene), self.assumptions)
        self._driver = WorstCaseDriver(worst, p, self.ending)
        steps = (self.horizon + self.rollout_steps) * p.substeps
        others = self._others = OthersPrediction(scene, p, steps, hold=self.horizon * p.period)
        constraints = Constraints(others, p)
        root = EgoBatch.from_scene(scene, p)
        found = self._expand_safe(root, scene, worst, constraints)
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

    def _grid_steps(self, scene: Scene) -> int:
        """Grid length that covers the plan and the longest fallback after it [T_l steps]."""
        p = self.params
        top_speed = min(scene.speed + max(p.ac, 0.0) * self.horizon * p.period, 45.0)
        tail = p.t_qlc + 2 * p.period + top_speed / abs(p.de)
        if self.ending.after_goal == "idm":
            tail = max(tail, p.t_qlc + p.period + self.ending.window)
        return self.horizon * p.substeps + int(math.ceil(tail / p.dt)) + p.substeps

    # ------------------------------------------------------------------ search
    def _expand_safe(self, root: EgoBatch, scene: Scene, worst: WorstCase, constraints: Constraints):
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
            xs_w, lats_w = self._driver.period(executed, k)
            sequences = np.column_stack([sequences[parent], child_mode])
            running, goal_step = running[parent], goal_step[parent]
            easy = easy[parent] & comfortable(children, (i + 1) * n, self._others, p)
            history = (np.vstack([history[0][:, parent], xs_w]), np.vstack([history[1][:, parent], lats_w]))
            keep = ~constraints.violated(k, xs, lats, settled)
            safe, finishable, found = self._fail_safe(executed, (i + 1) * n, history, lat0, starting)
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

    def _fail_safe(self, nodes: EgoBatch, k: int, history, lat0, starting: np.ndarray):
        """Which nodes (decision instants at grid index k) have a fallback no vehicle can touch.

        A node that begins a lane change needs its fallback to keep the strict (hysteresis)
        margin. Returns ``(B,)`` bool: safe (some fallback is), finishable (the lane change in
        progress can be completed, True where none is), and per node the modes of its fallback
        (finishing preferred).
        """
        b = len(nodes)
        changing = np.flatnonzero((nodes.mode == QLC) & nodes.m_active & ~nodes.lateral_complete())
        finishable = np.ones(b, dtype=bool)
        found: list[list[int]] = [[] for _ in range(b)]
        margin = np.where(starting, self._strict.margin, self.assumptions.margin)
        if len(changing):
            ok, modes = self._try("complete", nodes, changing, k, history, lat0, margin)
            finishable[changing] = ok
            for j in np.flatnonzero(ok).tolist():
                found[changing[j]] = modes[:, j].tolist()
        rest = np.flatnonzero(~finishable | ~np.isin(np.arange(b), changing))
        ok, modes = self._try("stop", nodes, rest, k, history, lat0, margin)
        safe = finishable & np.isin(np.arange(b), changing)
        safe[rest[ok]] = True
        for j in np.flatnonzero(ok).tolist():
            if not found[rest[j]]:
                found[rest[j]] = modes[:, j].tolist()
        return safe, finishable, found

    def _try(self, policy: str, nodes: EgoBatch, rows: np.ndarray, k: int, history, lat0, margin):
        """Simulate ``policy`` from the nodes ``rows`` and check their whole trajectories."""
        if not len(rows):
            return np.zeros(0, dtype=bool), np.zeros((0, 0), dtype=np.int64)
        trajectory = self._driver.fallback(nodes.take(rows), k, policy)
        xs = np.vstack([history[0][:, rows], trajectory.xs])
        lats = np.vstack([history[1][:, rows], trajectory.lats])
        return self._clear(xs, lats, lat0, trajectory, margin[rows]), trajectory.modes

    def _clear(self, xs, lats, lat0, trajectory, margin) -> np.ndarray:
        """Whether plan-plus-fallback trajectories on the grid k = 1.. stay clear, ``(B,)``."""
        worst = self._worst
        entry = worst.entries(np.vstack([np.broadcast_to(lat0, (1, xs.shape[1])), lats]))
        bad = worst.collisions(xs, lats, entry, start=1, margin=margin)
        active = np.vstack(
            [np.ones((xs.shape[0] - trajectory.active.shape[0], xs.shape[1]), dtype=bool), trajectory.active]
        )
        ok = ~(bad & active).any(axis=0)
        return ok & (
            ~trajectory.at_rest | worst.rest_clear(trajectory.x_rest, trajectory.lane_rest, entry, margin)
        )
