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

    def tables(self) -> PredictionTables:
        """The prediction as the compiled kernels take it (:mod:`agents.planning.search_kernels`)."""
        tables = self.__dict__.get("_tables")
        if tables is None:
            f8 = np.float64
            tables = self._tables = PredictionTables(
                low=np.ascontiguousarray(self.low.T, dtype=f8),
                high=np.ascontiguousarray(self.high.T, dtype=f8),
                low_speed=np.ascontiguousarray(self.v_low.T, dtype=f8),
                high_speed=np.ascontiguousarray(self.v_high.T, dtype=f8),
                low_acceleration=np.ascontiguousarray(self.a_low, dtype=f8),
                high_acceleration=np.ascontiguousarray(self.a_high, dtype=f8),
                lane=np.ascontiguousarray(self.lane, dtype=np.int64),
                ahead=np.ascontiguousarray(self.ahead, dtype=np.bool_),
                reach=np.ascontiguousarray(self.reach, dtype=f8),
            )
        return tables


def _double_integrator(x0, v0, a, times, accelerate_for: float) -> tuple[np.ndarray, np.ndarray]:
    """(x(t), v(t)) for acceleration ``a`` held ``accelerate_for`` seconds, then constant speed;
    speed stays in [0, MAX_SPEED] (a vehicle that stops stays stopped)."""
    t1 = np.minimum(times, accelerate_for)
    with np.errstate(divide="ignore", invalid="ignore"):
        t_limit = np.where(a < 0.0, v0 / -a, np.where(a > 0.0, (MAX_SPEED - v0) / a, np.inf))
    t_limit = np.maximum(t_limit, 0.0)
    t_move = np.minimum(t1, t_limit)
    x = x0 + v0 * t_move + 0.5 * a * (t_move * t_move)
    v_end = v0 + a * t_move
    return x + v_end * (times - t_move), np.broadcast_to(v_end, x.shape).copy()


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
