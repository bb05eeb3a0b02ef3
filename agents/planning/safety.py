"""The worst-case safety check of ``hmdp-mpc-safe`` (and of any agent that wants a shield).

Under the :class:`SafetyAssumptions`, every observed vehicle's position is bounded on the T_l
grid: :class:`WorstCase` holds, per vehicle, the lowest and highest position it can reach, and
for a vehicle behind the ego the highest position given that it reacts to the ego once the ego's
body is in its lane. :meth:`WorstCase.collisions` tells which ego trajectories keep their distance
to every vehicle in every lane they overlap, whatever the vehicles do within those bounds.

The assumptions (the README's safety section states and discusses them):

* others keep their lanes; their speeds stay in [0, 45] m/s and their accelerations in
  [-``max_deceleration``, ``max_acceleration``];
* bounded surprise: a vehicle's acceleration stays within ``surprise`` of the acceleration the
  ego senses now (measured over the last T_l);
* a follower reacts: a vehicle behind the ego in a lane the ego's body overlaps brakes for it at
  ``response_deceleration`` at the latest ``reaction_time`` after the ego's body entered its lane
  — unless it is seen surging (accelerating harder than ``surge_acceleration``): then it may
  keep accelerating for ever.

Positions are relative to the ego's position at the decision (x = 0), as in
:mod:`agents.planning.abstract_model`.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

from agents.planning.abstract_model import ModelParameters
from hmdp_gym.constants import MAX_SPEED, VEHICLE_LENGTH
from hmdp_gym.observation import Scene

NEVER = np.iinfo(np.int32).max // 2
"""Entry index of a lane the ego never enters."""


@dataclass(frozen=True)
class SafetyAssumptions:
    """What ``hmdp-mpc-safe`` assumes of the others; it is collision-free while they hold.

    :param surprise: largest change of a vehicle's acceleration from the sensed one [m/s²]
        (highway-env's IDM drivers brake comfortably at 5 m/s²; a harder change is an emergency)
    :param max_acceleration: hardest acceleration of any vehicle [m/s²]
    :param max_deceleration: hardest braking of any vehicle [m/s²] (the scenario schema's bound)
    :param reaction_time: a follower brakes for the ego this long after the ego's body entered
        its lane [s] (one simulation step to see it, one to act)
    :param response_deceleration: ... at least this hard [m/s²] (as hard as the ego can brake)
    :param surge_acceleration: a follower sensed accelerating harder than this is surging and is
        not trusted to react [m/s²] (highway-env's IDM drivers accelerate at up to 3 m/s²)
    :param margin: bumper gap kept to every vehicle in the worst case [m]
    :param lateral_margin: added to the ego's half width when deciding which vehicles it could touch
        [m] (its heading turns its corners outwards during a lane change)
    """

    surprise: float = 5.0
    max_acceleration: float = 10.0
    max_deceleration: float = 10.0
    reaction_time: float = 0.2
    response_deceleration: float = 8.0
    surge_acceleration: float = 3.0
    margin: float = 0.5
    lateral_margin: float = 0.3

    @classmethod
    def from_kwargs(cls, values: dict) -> SafetyAssumptions:
        """Build from overrides; an unknown key or a bad value raises ValueError naming it."""
        names = {f.name for f in fields(cls)}
        for key, value in values.items():
            if key not in names:
                raise ValueError(f"assumptions.{key}: unknown assumption, expected one of {sorted(names)}")
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not np.isfinite(value):
                raise ValueError(f"assumptions.{key}: expected a finite number, got {value!r}")
            if value < 0:
                raise ValueError(f"assumptions.{key}: must be >= 0, got {value!r}")
        return cls(**{k: float(v) for k, v in values.items()})


def _integrate(x0, v0, a, times):
    """Positions and speeds at ``times`` under constant acceleration ``a``, speed kept in [0, MAX_SPEED].

    :param x0: ``(n, 1)`` [m]; ``v0``, ``a``: ``(n, 1)``; ``times``: ``(1, K)`` [s]
    """
    with np.errstate(divide="ignore", invalid="ignore"):
        limit = np.where(a < 0.0, v0 / -a, np.where(a > 0.0, (MAX_SPEED - v0) / a, np.inf))
    t_move = np.minimum(times, np.maximum(limit, 0.0))
    v_end = v0 + a * t_move
    x = x0 + v0 * t_move + 0.5 * a * t_move**2 + v_end * (times - t_move)
    return x, np.broadcast_to(v_end, x.shape).copy()


class WorstCase:
    """Position bounds of the observed vehicles on the grid k = 0..steps (k·T_l after the decision).

    ``low[j, k]`` / ``high[j, k]``: lowest / highest centre position of vehicle j [m];
    ``low_speed[j, k]``: its speed on the lowest path [m/s]. For a vehicle behind the ego,
    ``reactive_high[f, e, k]`` is its highest position if the ego's body entered its lane at grid
    index e (it reacts ``reaction_time`` later); ``e = steps + 1`` stands for "never".

    :param scene: the decoded observation
    :param p: model parameters (lane width, T_l, ...)
    :param steps: grid length K
    :param assumptions: the bounds
    """

    def __init__(self, scene: Scene, p: ModelParameters, steps: int, assumptions: SafetyAssumptions) -> None:
        s = assumptions
        self.p, self.assumptions, self.steps = p, s, steps
        self.n = len(scene.dx)
        self.lane = scene.lanes(p.lane_width)
        self.half_length = 0.5 * (
            VEHICLE_LENGTH + scene.others_length
        )  # centre distance of touching bodies [m]
        x0, v0 = scene.dx[:, None], scene.others_speed[:, None]
        sensed = scene.others_acceleration[:, None]
        a_low = np.clip(sensed - s.surprise, -s.max_deceleration, s.max_acceleration)
        a_high = np.clip(sensed + s.surprise, -s.max_deceleration, s.max_acceleration)
        times = p.dt * np.arange(steps + 1)[None, :]
        self.low, self.low_speed = _integrate(x0, v0, a_low, times)
        self.high, _ = _integrate(x0, v0, a_high, times)
        self.behind = scene.dx < 0.0
        surging = scene.others_acceleration > s.surge_acceleration
        self.followers = np.flatnonzero(self.behind & ~surging)  # those trusted to react
        self.reactive_high = self._reactive(x0, v0, a_high, times)

    def _reactive(self, x0, v0, a_high, times) -> np.ndarray:
        """``(F, steps + 2, steps + 1)``: the highest path of each follower per entry index."""
        s, f = self.assumptions, self.followers
        k = self.steps
        table = np.empty((len(f), k + 2, k + 1))
        self.follower_rest = np.empty((len(f), k + 1))
        if not len(f):
            return table
        reaction = np.arange(k + 1) * self.p.dt + s.reaction_time  # (E,) reaction instant per entry
        t_r = np.minimum(reaction, times[0, -1])[None, :, None]  # (1, E, 1)
        a1 = a_high[f][:, None, :]  # (F, 1, 1)
        x1, v1 = _integrate(x0[f][:, None, :], v0[f][:, None, :], a1, t_r)  # at the reaction, (F, E, 1)
        a2 = np.minimum(a1, -s.response_deceleration)
        later = np.maximum(times[None, :, :] - t_r, 0.0)  # (1, E, K)
        x2, _ = _integrate(x1, v1, a2, later)
        before = times[None, :, :] <= t_r
        table[:, : k + 1] = np.where(before, self.high[f][:, None, :], x2)
        table[:, k + 1] = self.high[f]  # never entered: never reacts
        self.follower_rest = x1[:, :, 0] + v1[:, :, 0] ** 2 / (2.0 * max(s.response_deceleration, 1e-9))
        return table

    # ------------------------------------------------------------------ lanes
    def overlapped(self, lats: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Whether the ego's body overlaps the right / left lane, per entry (a follower there sees
        it from then on: the traffic's rule, no margin)."""
        half, line = 0.5 * self.p.vehicle_width, 0.5 * self.p.lane_width
        return lats - half < line, lats + half > line

    def beside(self, lats: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Whether the ego's body, widened by the lateral margin, overlaps the body of a vehicle
        centred in the right / left lane (of the ego's width), per entry."""
        reach = self.p.vehicle_width + self.assumptions.lateral_margin
        return np.abs(lats) < reach, np.abs(lats - self.p.lane_width) < reach

    def entries(self, lats: np.ndarray) -> np.ndarray:
        """First grid index at which each trajectory's body overlaps each lane, ``(B, 2)``.

        :param lats: lateral positions on the grid from k = 0, ``(K, B)``
        """
        right, left = self.overlapped(lats)
        result = np.full((lats.shape[1], 2), self.steps + 1, dtype=np.int64)
        for lane, inside in enumerate((right, left)):
            hit = inside.any(axis=0)
            result[hit, lane] = np.argmax(inside[:, hit], axis=0)
        return result

    # ------------------------------------------------------------------ checks
    def collisions(
        self, xs: np.ndarray, lats: np.ndarray, entry: np.ndarray, start: int, margin
    ) -> np.ndarray:
        """Grid steps at which some vehicle could come within ``margin`` of the ego's body (its
        width widened by the lateral margin), ``(K, B)`` bool.

        :param xs: ego positions on the grid from index ``start`` on, ``(K, B)``
        :param lats: its lateral positions, ``(K, B)``
        :param entry: :meth:`entries` of the whole trajectories, ``(B, 2)``
        :param margin: bumper gap to keep [m], a number or per trajectory ``(B,)``
        """
        k = slice(start, start + xs.shape[0])
        right, left = self.beside(lats)
        bad = np.zeros(xs.shape, dtype=bool)
        rank = np.full(self.n, -1)
        rank[self.followers] = np.arange(len(self.followers))
        for j in range(self.n):
            inside = left if self.lane[j] == 1 else right
            if not inside.any():
                continue
            low = self.low[j, k, None]
            if rank[j] >= 0:
                high = self.reactive_high[rank[j], entry[:, self.lane[j]], k].T  # (K, B)
            else:
                high = self.high[j, k, None]
            apart = np.maximum(low - xs, xs - high)
            bad |= inside & (apart < self.half_length[j] + margin)
        return bad

    def rest_clear(self, x_rest: np.ndarray, lane_rest: np.ndarray, entry: np.ndarray, margin) -> np.ndarray:
        """Whether followers, stopping as they react, stay clear of an ego at rest, ``(B,)``.

        :param x_rest: where the ego stopped [m], ``(B,)``; ``lane_rest``: its lane, ``(B,)``
        """
        ok = np.ones(len(x_rest), dtype=bool)
        for r, j in enumerate(self.followers):
            mine = lane_rest == self.lane[j]
            e = np.minimum(entry[:, self.lane[j]], self.steps)
            rest = self.follower_rest[r, e]
            ok &= ~mine | (x_rest - rest >= self.half_length[j] + margin)
        return ok

    def leader(self, k: int, xs: np.ndarray, in_right: np.ndarray, in_left: np.ndarray):
        """Bumper gap [m] and speed [m/s] of the nearest vehicle ahead of each ego, at its lowest,
        among the lanes marked for it, at grid index k (inf gap where there is none).

        :param xs: ego positions ``(B,)``; ``in_right``, ``in_left``: lanes to look in, ``(B,)``
        """
        gap = np.full(len(xs), np.inf)
        speed = np.zeros(len(xs))
        for j in range(self.n):
            looked = in_left if self.lane[j] == 1 else in_right
            g = self.low[j, k] - xs - self.half_length[j]
            closer = looked & (self.low[j, k] >= xs) & (g < gap)
            gap = np.where(closer, g, gap)
            speed = np.where(closer, self.low_speed[j, k], speed)
        return gap, speed
