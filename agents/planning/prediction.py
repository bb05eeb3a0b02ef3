"""The planners' prediction of the surrounding vehicles (paper eq. exasurroundingmodel): double
integrators with their sensed acceleration (``"constant-acceleration"``, the paper's) or with any
acceleration in a stated range for a stated time (``"interval"``: lower and upper position
bounds), tabulated on the low-level grid T_l. Vehicles keep their lanes.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, NamedTuple

import numpy as np
from numba import njit

from hmdp_gym.constants import MAX_SPEED, VEHICLE_LENGTH
from hmdp_gym.observation import Scene

if TYPE_CHECKING:
    from agents.planning.abstract_model import ModelParameters

PREDICTIONS = ("constant-acceleration", "interval")


class PredictionTables(NamedTuple):
    """The prediction of n vehicles as the compiled kernels take it, on the grid k = 0..K (k·T_l
    after the decision)."""

    low: np.ndarray
    """Lowest centre position of vehicle j at grid index k [m], ``low[j, k]`` ``(n, K + 1)``."""
    high: np.ndarray
    """Highest centre position [m] ``(n, K + 1)``."""
    low_speed: np.ndarray
    """Speed on the lowest path [m/s] ``(n, K + 1)``."""
    high_speed: np.ndarray
    """Speed on the highest path [m/s] ``(n, K + 1)``."""
    low_acceleration: np.ndarray
    """The lower acceleration of each vehicle [m/s²] ``(n,)``."""
    high_acceleration: np.ndarray
    """The upper acceleration [m/s²] ``(n,)``."""
    lane: np.ndarray
    """0 right, 1 left ``(n,)`` int."""
    ahead: np.ndarray
    """Ahead of the ego at the decision ``(n,)`` bool."""
    reach: np.ndarray
    """Centre distance at which its bumper touches the ego's [m] ``(n,)``."""


class OthersPrediction:
    """Predicted longitudinal positions of the surrounding vehicles on the T_l grid.

    The vehicles are taken as they occupy the ego's two lanes (:meth:`Scene.in_lanes`): one row per
    vehicle and lane its body overlaps, so one changing lanes is in both and those in other lanes
    are left out. ``low[k, j]`` and ``high[k, j]`` bound row j's centre at time k·T_l [m]; they
    coincide for the constant-acceleration model. ``lane`` (n,) and ``ahead`` (n,) (ahead of the
    ego now) are fixed: vehicles keep the lanes they occupy. Bumpers touch at the centre distance ``reach`` (n,), (ego
    length + vehicle j's length) / 2 [m]. The compiled planners read them through :meth:`tables`.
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
        scene = scene.in_lanes(p.lane_width)
        f8 = np.float64
        self.lane = np.ascontiguousarray(scene.lanes(p.lane_width), dtype=np.int64)
        self.ahead = scene.dx >= 0.0
        self.n = len(scene.dx)
        self.reach = np.ascontiguousarray(0.5 * (VEHICLE_LENGTH + scene.others_length), dtype=f8)
        x0, v0 = np.ascontiguousarray(scene.dx, dtype=f8), np.ascontiguousarray(scene.others_speed, dtype=f8)
        a = np.ascontiguousarray(scene.others_acceleration, dtype=f8)
        dt, limit = float(p.dt), int(steps)
        if prediction == "constant-acceleration":
            self.a_low = self.a_high = a
            low, low_speed = _double_integrator(x0, v0, a, dt, limit, float(hold))
            high, high_speed = low, low_speed
        else:
            self.a_low = np.minimum(a, acceleration_range[0])
            self.a_high = np.maximum(a, acceleration_range[1])
            low, low_speed = _double_integrator(x0, v0, self.a_low, dt, limit, float(interval_duration))
            high, high_speed = _double_integrator(x0, v0, self.a_high, dt, limit, float(interval_duration))
        self._tables = PredictionTables(
            low, high, low_speed, high_speed, self.a_low, self.a_high, self.lane, self.ahead, self.reach
        )
        self.low, self.high, self.v_low, self.v_high = low.T, high.T, low_speed.T, high_speed.T  # (K + 1, n)

    def tables(self) -> PredictionTables:
        """The prediction as the compiled kernels take it (:mod:`agents.planning.search_kernels`)."""
        return self._tables


@njit(cache=True)
def _double_integrator(x0, v0, a, dt, steps, accelerate_for):
    """Position [m] and speed [m/s] ``(n, steps + 1)`` of each vehicle at t = k·dt [s] for
    acceleration ``a`` [m/s²] held ``accelerate_for`` [s], then constant speed, the speed kept in
    [0, MAX_SPEED] (a vehicle that stops stays stopped): x0 + v0·t_m + a·t_m²/2 + v(t_m)·(t - t_m),
    t_m [s] the time it accelerates."""
    n = len(x0)
    x, v = np.empty((n, steps + 1)), np.empty((n, steps + 1))
    for j in range(n):
        if a[j] < 0.0:
            t_limit = v0[j] / -a[j]
        elif a[j] > 0.0:
            t_limit = (MAX_SPEED - v0[j]) / a[j]
        else:
            t_limit = np.inf
        t_limit = np.maximum(t_limit, 0.0)
        for k in range(steps + 1):
            t = dt * k
            t_move = np.minimum(np.minimum(t, accelerate_for), t_limit)
            v_end = v0[j] + a[j] * t_move
            x[j, k] = x0[j] + v0[j] * t_move + 0.5 * a[j] * (t_move * t_move) + v_end * (t - t_move)
            v[j, k] = v_end
    return x, v


# ---------------------------------------------------------------------------- compiled queries
@njit(cache=True)
def nearest(k, x, lane, ahead, others):
    """The nearest vehicle of ``lane`` ahead of x [m] (low bound >= x) or behind it (high bound
    < x) at grid index k of ``others`` (:class:`PredictionTables`): its index (the lane's first
    where there is none, -1 when the lane is empty) and the bumper gap [m] (inf if none)."""
    low, high, lanes, reach = others.low, others.high, others.lane, others.reach
    first, index, key = -1, -1, np.inf
    for j in range(len(lanes)):
        if lanes[j] != lane:
            continue
        if first < 0:
            first = j
        dx = low[j, k] - x if ahead else high[j, k] - x
        d = (dx if dx >= 0.0 else np.inf) if ahead else (-dx if dx < 0.0 else np.inf)
        if d < key:
            index, key = j, d
    if index < 0:
        return first, np.inf
    return index, key - reach[index]


@njit(cache=True)
def within(k, x, lane, distance, others):
    """Some vehicle of ``lane`` is within ``distance`` [m] of x, bumper to bumper (at its bounds)."""
    low, high, lanes, reach = others.low, others.high, others.lane, others.reach
    for j in range(len(lanes)):
        if lanes[j] == lane and max(max(low[j, k] - x, x - high[j, k]), 0.0) - reach[j] <= distance:
            return True
    return False
