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

import numpy as np

from agents.planning.abstract_model import QLC, EgoBatch, ModelParameters, parameters_from_config
from agents.planning.fallback import AFTER_GOAL, Ending, Run, WorstCaseDriver
from agents.planning.safety import SafetyAssumptions, WorstCase
from hmdp_gym.constants import MAX_SPEED
from hmdp_gym.hmdp import N_MODES
from hmdp_gym.observation import Scene, decode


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
    )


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
        self.strict_margin = 2.0 * assumptions.margin  # to begin a lane change (hysteresis)
        self.worst: WorstCase | None = None
        self.driver: WorstCaseDriver | None = None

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
        self.worst = WorstCase(scene, self.p, self.grid_steps(scene), self.assumptions)
        self.driver = WorstCaseDriver(self.worst, self.p, self.ending)

    def nodes(self, nodes: EgoBatch, k: int, history, lat0, starting: np.ndarray):
        """Which nodes (decision instants at grid index k) have a fallback no vehicle can touch.

        :param history: the ego x and lat of each node's plan on the grid k = 1.., ``(k, B)`` each
        :param lat0: the ego's lateral position at the decision
        :param starting: the node's last period began a lane change (it must keep the strict margin)
        :return: ``(B,)`` bool safe (some fallback is), ``(B,)`` bool finishable (the lane change in
            progress can be completed; True where there is none), and per node the modes of its
            fallback (finishing preferred)
        """
        b = len(nodes)
        changing = np.flatnonzero((nodes.mode == QLC) & nodes.m_active & ~nodes.lateral_complete())
        finishable = np.ones(b, dtype=bool)
        found: list[list[int]] = [[] for _ in range(b)]
        margin = np.where(starting, self.strict_margin, self.assumptions.margin)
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
        run = self.driver.fallback(nodes.take(rows), k, policy)
        xs = np.vstack([history[0][:, rows], run.xs])
        lats = np.vstack([history[1][:, rows], run.lats])
        return self._clear(xs, lats, lat0, run, margin[rows]), run.modes

    def _clear(self, xs, lats, lat0, run: Run, margin) -> np.ndarray:
        """Whether plan-plus-fallback trajectories on the grid k = 1.. stay clear, ``(B,)``."""
        worst = self.worst
        entry = worst.entries(np.vstack([np.broadcast_to(lat0, (1, xs.shape[1])), lats]))
        bad = worst.collisions(xs, lats, entry, start=1, margin=margin)
        planned = np.ones((xs.shape[0] - run.active.shape[0], xs.shape[1]), dtype=bool)
        ok = ~(bad & np.vstack([planned, run.active])).any(axis=0)
        at_rest_clear = worst.rest_clear(run.x_rest, run.lane_rest, entry, margin)
        return ok & (~run.at_rest | at_rest_clear)

    # ------------------------------------------------------------------ the shield's question
    def safe_modes(self, obs: np.ndarray) -> tuple[np.ndarray, list[list[int]]]:
        """Which modes f allows now leave a verified fallback after one period, ``(5,)`` bool;
        and per mode that fallback's modes (empty where there is none)."""
        scene = decode(obs)
        self.prepare(scene)
        root = EgoBatch.from_scene(scene, self.p)
        modes = np.flatnonzero(root.allowed(self.p)[0])
        executed = root.take(np.zeros(len(modes), dtype=np.int64))
        starting = (modes == QLC) & (executed.mode != QLC)
        executed.switch(modes, self.p)
        xs, lats = self.driver.period(executed, 0)
        safe, _, found = self.nodes(executed, self.p.substeps, (xs, lats), root.lat(), starting)
        mask = np.zeros(N_MODES, dtype=bool)
        mask[modes[safe]] = True
        fallbacks: list[list[int]] = [[] for _ in range(N_MODES)]
        for i, mode in enumerate(modes.tolist()):
            fallbacks[mode] = found[i]
        return mask, fallbacks
