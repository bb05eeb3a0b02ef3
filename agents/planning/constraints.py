"""The safety constraints the HMDP planners evaluate on predicted states (paper 5.1.3) plus a
collision check, batched over hypotheses (``(K, B)``: K low-level sub-steps, B hypotheses).
"""

from __future__ import annotations

import numpy as np

from agents.planning.abstract_model import ModelParameters
from agents.planning.prediction import OthersPrediction


class Constraints:
    """Safety constraints evaluated on predicted states (paper 5.1.3; README, HMDP-MPC).

    * C1: while the ego's centre is in the original lane, the gap to every vehicle ahead in that
      lane is at least d_safe (bumper to bumper);
    * C2: if a target-lane vehicle is within d_safe (|gap| <= d_safe) at step i, s(i+1) != QLC;
    * C3: in every lane the ego's body overlaps, no vehicle comes closer than the collision margin
      (checked at every low-level sub-step, so vehicles cannot pass through each other unseen).
    """

    def __init__(self, others: OthersPrediction, p: ModelParameters) -> None:
        self.others = others
        self.p = p
        self.right = others.lane == 0
        self.left = others.lane == 1
        self.right_ahead = self.right & others.ahead
        self.left_view = others.lane_view(1)
        # Vehicle-major helpers for C1 and C3.
        self._right_column = self.right[:, None, None]  # (n, 1, 1)
        self._behind = ~others.ahead[:, None]  # (n, 1)
        self._lane_column = others.lane[:, None]
        self._lead = np.flatnonzero(self.right_ahead)
        self._reach = others.reach[:, None, None]  # (n, 1, 1)

    def qlc_blocked(self, k: int, ego_x: np.ndarray) -> np.ndarray:
        """C2 at grid index k: (B,) True where a target-lane vehicle is within d_safe."""
        view = self.left_view
        if view.m == 0:
            return np.zeros(len(ego_x), dtype=bool)
        gap = view.distance(k, ego_x) - view.reach[:, None]
        return np.logical_or.reduce(gap <= self.p.d_safe, axis=0)

    def followers(self, settled_lane: np.ndarray) -> np.ndarray:
        """Vehicles behind the ego in the lane it holds without moving laterally, ``(B, n)``.

        They are left out of C3: being rear-ended while wholly in one's lane is the follower's
        fault (the env's ``collision_at_fault`` uses the same rule), and no action of the ego
        could prevent it under a worst-case prediction of the follower.
        """
        return ~self.others.ahead & (self.others.lane[None, :] == settled_lane[:, None])

    def _gaps(self, k0: int, xs: np.ndarray) -> np.ndarray:
        """Bumper gap lower bound to every vehicle at sub-steps k0+1 .. k0+K, ``(n, K, B)``."""
        steps = slice(k0 + 1, k0 + 1 + len(xs))
        low, high = self.others.low_t[:, steps, None], self.others.high_t[:, steps, None]
        return np.maximum(np.maximum(low - xs, xs - high), 0.0) - self._reach

    def _watched(self, lats: np.ndarray, settled_lane: np.ndarray) -> np.ndarray:
        """The vehicles C3 watches at each sub-step, ``(n, K, B)``: lane overlapped, not a follower.

        :param settled_lane: ``(B,)``, or ``(K, B)`` when it changes between sub-steps
        """
        p = self.p
        half = 0.5 * p.vehicle_width
        in_right = lats - half < 0.5 * p.lane_width  # (K, B)
        in_left = lats + half > 0.5 * p.lane_width
        overlapped = np.where(self._right_column, in_right, in_left)
        settled = settled_lane if settled_lane.ndim == 2 else settled_lane[None, :]
        follower = self._behind[:, :, None] & (self._lane_column[:, :, None] == settled)  # (n, 1|K, B)
        return overlapped & ~follower

    def violations(self, k0: int, xs: np.ndarray, lats: np.ndarray, settled_lane: np.ndarray) -> np.ndarray:
        """C1 or C3 violated at each sub-step k0+1 .. k0+K: ``(K, B)`` bool; xs, lats ``(K, B)``.

        :param settled_lane: per hypothesis, the lane held without lateral motion over the
            period, or -1 while changing lanes, ``(B,)`` (or ``(K, B)``, per sub-step)
        """
        p = self.p
        if self.others.n == 0:
            return np.zeros(xs.shape, dtype=bool)
        close = self._watched(lats, settled_lane) & (self._gaps(k0, xs) < p.collision_margin)
        bad = np.logical_or.reduce(close, axis=0)
        if len(self._lead):
            steps = slice(k0 + 1, k0 + 1 + len(xs))
            low = self.others.low_t[self._lead, steps, None]
            high = self.others.high_t[self._lead, steps, None]
            lead_gap = low - xs - self._reach[self._lead]
            near = (lats < 0.5 * p.lane_width) & (high >= xs) & (lead_gap < p.d_safe)
            bad |= np.logical_or.reduce(near, axis=0)
        return bad

    def violated(self, k0: int, xs: np.ndarray, lats: np.ndarray, settled_lane: np.ndarray) -> np.ndarray:
        """C1 or C3 violated over sub-steps k0+1 .. k0+K: (B,) bool; xs, lats ``(K, B)``.

        :param settled_lane: per hypothesis, the lane held without lateral motion over the
            period, or -1 while changing lanes, ``(B,)``
        """
        return np.logical_or.reduce(self.violations(k0, xs, lats, settled_lane), axis=0)

    def clearance(self, k0: int, xs: np.ndarray, lats: np.ndarray, settled_lane: np.ndarray) -> np.ndarray:
        """Smallest signed bumper gap [m] to a vehicle that C3 watches over the period, ``(B,)``.

        Signed by the side the vehicle was on at the decision: driving into (or through) a
        vehicle ahead makes the gap ever more negative, so deeper collisions rank worse.
        """
        b = xs.shape[1]
        if self.others.n == 0:
            return np.full(b, np.inf)
        steps = slice(k0 + 1, k0 + 1 + len(xs))
        low, high = self.others.low_t[:, steps, None], self.others.high_t[:, steps, None]
        signed = np.where(self._behind[:, :, None], xs - high, low - xs) - self._reach
        gap = np.where(self._watched(lats, settled_lane), signed, np.inf)
        return np.minimum.reduce(gap.reshape(-1, b), axis=0)
