"""The planners' prediction of the surrounding vehicles (paper eq. exasurroundingmodel): double
integrators with their sensed acceleration (``"constant-acceleration"``, the paper's) or with any
acceleration in a stated range for a stated time (``"interval"``: lower and upper position
bounds), tabulated on the low-level grid T_l. Vehicles keep their lanes.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from hmdp_gym.constants import MAX_SPEED, VEHICLE_LENGTH
from hmdp_gym.observation import Scene

if TYPE_CHECKING:
    from agents.planning.abstract_model import ModelParameters

PREDICTIONS = ("constant-acceleration", "interval")


class OthersPrediction:
    """Predicted longitudinal positions of the surrounding vehicles on the T_l grid.

    ``low[k, j]`` and ``high[k, j]`` bound vehicle j's centre at time k·T_l [m]; they coincide for
    the constant-acceleration model. ``lane`` (n,) and ``ahead`` (n,) (ahead of the ego now) are
    fixed: vehicles keep their lanes. Bumpers touch at the centre distance ``reach`` (n,), (ego
    length + vehicle j's length) / 2 [m]. ``low_t`` / ``high_t`` are the same bounds vehicle-major,
    ``(n, steps + 1)``.
    """

    def __init__(
        self,
        scene: Scene,
        p: ModelParameters,
        steps: int,
        prediction: str = "constant-acceleration",
        acceleration_range: tuple[float, float] = (-6.0, 6.0),
        interval_duration: float = 1.6,
        hold: float = np.inf,
    ) -> None:
        """:param hold: constant-acceleration: how long the sensed acceleration is held, then the
        speed [s] (the paper's model: for ever)"""
        self.hold = hold if prediction == "constant-acceleration" else interval_duration
        self.dt = p.dt
        self.lane = scene.lanes(p.lane_width)
        self.ahead = scene.dx >= 0.0
        self.n = len(scene.dx)
        self.reach = 0.5 * (VEHICLE_LENGTH + scene.others_length)
        times = p.dt * np.arange(steps + 1)[:, None]
        x0, v0, a = scene.dx[None, :], scene.others_speed[None, :], scene.others_acceleration[None, :]
        if prediction == "constant-acceleration":
            self.a_low = self.a_high = a[0]
            self.low, self.v_low = _double_integrator(x0, v0, a, times, hold)
            self.high, self.v_high = self.low, self.v_low
        else:
            a_low = np.minimum(a, acceleration_range[0])
            a_high = np.maximum(a, acceleration_range[1])
            self.a_low, self.a_high = a_low[0], a_high[0]
            self.low, self.v_low = _double_integrator(x0, v0, a_low, times, interval_duration)
            self.high, self.v_high = _double_integrator(x0, v0, a_high, times, interval_duration)
        self.low_t = np.ascontiguousarray(self.low.T)
        self.high_t = self.low_t if self.high is self.low else np.ascontiguousarray(self.high.T)

    def lane_view(self, lane: int) -> LaneView:
        """The vehicles of one lane, vehicle-major (cached)."""
        views = self.__dict__.setdefault("_views", {})
        if lane not in views:
            views[lane] = LaneView(self, np.flatnonzero(self.lane == lane))
        return views[lane]


class LaneView:
    """The predictions of the vehicles of one lane, vehicle-major: ``low[j, k]``, ``(m, steps + 1)``."""

    def __init__(self, others: OthersPrediction, index: np.ndarray) -> None:
        self.index = index
        self.m = len(index)
        self.low = others.low_t[index]
        self.high = self.low if others.high_t is others.low_t else others.high_t[index]
        self.v_low = np.ascontiguousarray(others.v_low.T[index])
        self.v_high = (
            self.v_low if others.v_high is others.v_low else np.ascontiguousarray(others.v_high.T[index])
        )
        self.a_low = others.a_low[index]
        self.a_high = others.a_high[index]
        self.ahead = others.ahead[index]
        self.reach = others.reach[index]
        self.hold, self.dt = others.hold, others.dt

    def acceleration_at(self, k) -> np.ndarray:
        """The predicted (lower) acceleration at grid index k [m/s²]: 0 once it is no longer held,
        ``(m,)``, or ``(m, B)`` for k ``(B,)``."""
        held = np.asarray(k) * self.dt < self.hold - 1e-9
        a = self.a_low if np.ndim(k) == 0 else self.a_low[:, None]
        return np.where(held, a, 0.0)

    def distance(self, k: int | np.ndarray, ego_x: np.ndarray) -> np.ndarray:
        """Smallest possible |x_j - x_ego| at grid index k (an int, or one per hypothesis ``(B,)``),
        ``(m, B)`` from ego_x ``(B,)``."""
        ego = ego_x[None, :]
        return np.maximum(np.maximum(at_step(self.low, k) - ego, ego - at_step(self.high, k)), 0.0)


def at_step(table: np.ndarray, k: int | np.ndarray) -> np.ndarray:
    """Column k of a vehicle-major table ``(m, steps + 1)``: ``(m, 1)``, or ``(m, B)`` for k ``(B,)``."""
    return table[:, k, None] if np.ndim(k) == 0 else table[:, k]


def _double_integrator(x0, v0, a, times, accelerate_for: float) -> tuple[np.ndarray, np.ndarray]:
    """(x(t), v(t)) for acceleration ``a`` held ``accelerate_for`` seconds, then constant speed;
    speed stays in [0, MAX_SPEED] (a vehicle that stops stays stopped)."""
    t1 = np.minimum(times, accelerate_for)
    with np.errstate(divide="ignore", invalid="ignore"):
        t_limit = np.where(a < 0.0, v0 / -a, np.where(a > 0.0, (MAX_SPEED - v0) / a, np.inf))
    t_limit = np.maximum(t_limit, 0.0)
    t_move = np.minimum(t1, t_limit)
    x = x0 + v0 * t_move + 0.5 * a * t_move**2
    v_end = v0 + a * t_move
    return x + v_end * (times - t_move), np.broadcast_to(v_end, x.shape).copy()
