"""The ego's mode reference: which lane centre it holds and the quintic path of a lane change.

Road coordinates: ``x`` along the road [m], ``lat`` lateral offset from the right (original) lane
centre towards the left (target) lane [m]. The path's shape, duration and timing are
:mod:`hmdp_gym.lateral`'s, the functions the planners' ego model calls too.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hmdp_gym.constants import COMPLETE_TOLERANCE
from hmdp_gym.hmdp import Mode, mode_acceleration
from hmdp_gym.lateral import (
    lateral_position,
    lateral_profile,
    lateral_speed,
    manoeuvre_duration,
    manoeuvre_time,
)


@dataclass
class LateralManoeuvre:
    """A quintic path from ``start_lat`` to ``target_lat`` begun at ``start_time`` [m, m, s]."""

    start_lat: float
    target_lat: float
    start_time: float
    duration: float

    def lat(self, t: float | np.ndarray) -> float | np.ndarray:
        """Reference lateral position at absolute time t [m]."""
        if np.ndim(t) == 0:
            return self.lat_at(float(t))
        return self.profile(np.asarray(t, dtype=float))[0]

    def lat_rate(self, t: float | np.ndarray) -> float | np.ndarray:
        """Reference lateral speed at absolute time t [m/s]."""
        if np.ndim(t) == 0:
            return self.lat_rate_at(float(t))
        return self.profile(np.asarray(t, dtype=float))[1]

    def lat_at(self, t: float) -> float:
        """Reference lateral position at absolute time t [s], a float [m]."""
        elapsed = manoeuvre_time(t, self.start_time)
        return lateral_position(self.start_lat, self.target_lat, elapsed, self.duration)

    def lat_rate_at(self, t: float) -> float:
        """Reference lateral speed at absolute time t [s], a float [m/s]."""
        elapsed = manoeuvre_time(t, self.start_time)
        return lateral_speed(self.start_lat, self.target_lat, elapsed, self.duration)

    def profile(self, times: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Reference lateral position [m] and speed [m/s] at the absolute times ``times`` (1-d) [s]."""
        return lateral_profile(self.start_lat, self.target_lat, self.start_time, self.duration, times)

    def complete(self, t: float) -> bool:
        # A small tolerance absorbs the rounding of t accumulated over low-level steps.
        return manoeuvre_time(t, self.start_time) >= self.duration - COMPLETE_TOLERANCE


class ModeReference:
    """The low level's reference for the current mode: lateral path and longitudinal acceleration.

    Tracks which lane centre the reference holds (``lane``: 0 right, 1 left) and the lateral
    manoeuvre in progress, if any. ``start`` is called when the mode changes.
    """

    def __init__(self, lane_width: float, t_qlc: float, de: float, ac: float) -> None:
        self.lane_width = lane_width
        self.t_qlc = t_qlc
        self.de = de
        self.ac = ac
        self.reset()

    def reset(self) -> None:
        self.mode = Mode.CRUISE
        self.lane = 0
        self.manoeuvre: LateralManoeuvre | None = None

    def start(self, mode: Mode, t: float) -> None:
        """Switch to ``mode`` at time t; QLC and Return start a quintic from the current reference."""
        self._settle(t)
        lat_now = float(self.lat(t))
        if mode == Mode.QLC and mode != self.mode:
            self._begin(lat_now, self.lane_width, t)
        elif mode == Mode.RETURN and mode != self.mode:
            self._begin(lat_now, 0.0, t)
        self.mode = Mode(mode)

    def _begin(self, start_lat: float, target_lat: float, t: float) -> None:
        duration = manoeuvre_duration(start_lat, target_lat, self.lane_width, self.t_qlc)
        self.manoeuvre = LateralManoeuvre(start_lat, target_lat, t, duration)

    def _settle(self, t: float) -> None:
        """Once a manoeuvre is complete, the reference holds its target lane centre."""
        if self.manoeuvre is not None and self.manoeuvre.complete(t):
            self.lane = 1 if self.manoeuvre.target_lat > 0.5 * self.lane_width else 0
            if self.mode not in (Mode.QLC, Mode.RETURN):
                self.manoeuvre = None

    def update(self, t: float) -> None:
        self._settle(t)

    def lat(self, t: float | np.ndarray) -> float | np.ndarray:
        if self.manoeuvre is not None:
            return self.manoeuvre.lat(t)
        if np.ndim(t) == 0:
            return self.lane * self.lane_width
        return np.full_like(np.asarray(t, dtype=float), self.lane * self.lane_width)

    def lat_rate(self, t: float | np.ndarray) -> float | np.ndarray:
        if self.manoeuvre is not None:
            return self.manoeuvre.lat_rate(t)
        if np.ndim(t) == 0:
            return 0.0
        return np.zeros_like(np.asarray(t, dtype=float))

    def profile(self, t: float, dt: float, n: int) -> tuple[np.ndarray, np.ndarray]:
        """Reference lateral position [m] and speed [m/s] at the times t + k·dt, k < n [s]."""
        if self.manoeuvre is not None:
            return self.manoeuvre.profile(np.array([t + dt * k for k in range(n)]))
        return np.full(n, float(self.lane * self.lane_width)), np.zeros(n)

    @property
    def acceleration(self) -> float:
        return mode_acceleration(self.mode, self.de, self.ac)

    def lateral_complete(self, t: float) -> bool:
        """Whether the QLC or Return in progress has reached its end (the Recover guard)."""
        return self.manoeuvre is not None and self.manoeuvre.complete(t)

    def at_target(self, t: float) -> bool:
        """The reference is settled on the target lane centre, no manoeuvre pending."""
        self._settle(t)
        return self.lane == 1 and (self.manoeuvre is None or self.manoeuvre.target_lat > 0)
