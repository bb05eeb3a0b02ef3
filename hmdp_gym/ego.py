"""The ego vehicle: highway-env's kinematic bicycle model and the mode references it tracks.

Road coordinates: ``x`` along the road [m], ``lat`` lateral offset from the right (original) lane
centre towards the left (target) lane [m], ``heading`` [rad] (positive turns towards the left
lane), ``speed`` [m/s]. The state vector is ``[x, lat, heading, speed]``, shape ``(4,)``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from hmdp_gym import elementary
from hmdp_gym.constants import COMPLETE_TOLERANCE, ELAPSED_DECIMALS, MAX_SPEED, MIN_SPEED, VEHICLE_LENGTH
from hmdp_gym.hmdp import Mode, mode_acceleration
from hmdp_gym.numpy_rules import clip, minimum


@njit(cache=True)
def bicycle_step(state: np.ndarray, steering: float, acceleration: float, dt: float) -> np.ndarray:
    """One Euler step of highway-env's ``Vehicle.step`` (slip angle at the centre of gravity).

    :param state: ``[x, lat, heading, speed]``
    :param steering: front wheel angle [rad]
    :param acceleration: [m/s²]
    :param dt: [s]
    :return: the next state, shape ``(4,)``
    """
    x, lat, heading, speed = state[0], state[1], state[2], state[3]
    beta = elementary.atan(0.5 * elementary.tan(steering))
    out = np.empty(4)
    out[0] = x + speed * elementary.cos(heading + beta) * dt
    out[1] = lat + speed * elementary.sin(heading + beta) * dt
    out[2] = heading + speed * elementary.sin(beta) / (VEHICLE_LENGTH / 2) * dt
    out[3] = min(max(speed + acceleration * dt, MIN_SPEED), MAX_SPEED)
    return out


def quintic(s: np.ndarray | float) -> np.ndarray | float:
    """Normalised lane-change shape of paper eq. (yupdate): 10s³ - 15s⁴ + 6s⁵ on s in [0, 1]."""
    s = np.clip(s, 0.0, 1.0)
    return (s * s) * s * (10.0 - 15.0 * s + 6.0 * (s * s))


def quintic_rate(s: np.ndarray | float) -> np.ndarray | float:
    """d quintic / ds: 30s² - 60s³ + 30s⁴ (zero outside [0, 1])."""
    inside = (np.asarray(s) >= 0.0) & (np.asarray(s) <= 1.0)
    return np.where(inside, 30.0 * (s * s) * ((1.0 - s) * (1.0 - s)), 0.0)


def manoeuvre_duration(start_lat: float, target_lat: float, lane_width: float, t_qlc: float) -> float:
    """Duration of a QLC or Return from ``start_lat`` [s]: t_qlc scaled by the distance left."""
    return t_qlc * abs(target_lat - start_lat) / lane_width


def advance_longitudinal(x, v, a, dt):
    """Exact double integrator with a standstill stop: (x, v) after ``dt`` at acceleration ``a``.

    Works elementwise on arrays. Speeds never drop below zero: a braking vehicle stops and stays.
    """
    x = np.asarray(x, dtype=float)
    v = np.asarray(v, dtype=float)
    a = np.broadcast_to(np.asarray(a, dtype=float), np.broadcast(x, v).shape)
    stops = (a < 0.0) & (v + a * dt < 0.0)
    t_move = np.where(stops, np.divide(v, -a, out=np.zeros_like(v), where=a < 0.0), dt)
    x_next = x + v * t_move + 0.5 * a * (t_move * t_move)
    v_next = np.where(stops, 0.0, v + a * dt)
    return x_next, v_next


def longitudinal_step(x, v, acc, dt):
    """One low-level step of the ideal longitudinal execution: (x, v, applied acceleration).

    The mode's acceleration is applied exactly (double integrator), limited so the speed stays
    in [0, MAX_SPEED]. Elementwise on arrays; the planner's abstract ego model and the env's
    ``low_level="ideal"`` both call it, so the two agree to the last bit.
    """
    v = np.asarray(v, dtype=float)
    acc = np.asarray(acc, dtype=float)
    acc = np.where(acc > 0.0, np.minimum(acc, (MAX_SPEED - v) / dt), acc)
    x_next, v_next = advance_longitudinal(x, v, acc, dt)
    return x_next, v_next, (v_next - v) / dt


def longitudinal_step_scalar(x: float, v: float, acc: float, dt: float) -> tuple[float, float, float]:
    """:func:`longitudinal_step` for floats, the same arithmetic in the same order [m, m/s, m/s²]."""
    if acc > 0.0:
        acc = minimum(acc, (MAX_SPEED - v) / dt)
    stops = acc < 0.0 and v + acc * dt < 0.0
    t_move = v / -acc if stops else dt
    x_next = x + v * t_move + 0.5 * acc * (t_move * t_move)
    v_next = 0.0 if stops else v + acc * dt
    return x_next, v_next, (v_next - v) / dt


def manoeuvre_time(t, start):
    """Time into a manoeuvre [s], rounded to ELAPSED_DECIMALS.

    Rounding makes the env (which accumulates its clock step by step) and the planner (which adds
    T_l to an elapsed time it read from the observation) agree to the last bit, so a constraint
    evaluated on a knife edge (e.g. the lane line reached exactly at half the lane change) comes
    out the same on both sides.
    """
    return np.round(np.asarray(t, dtype=float) - start, ELAPSED_DECIMALS)


ELAPSED_SCALE = float(10**ELAPSED_DECIMALS)
"""numpy rounds to d decimals as rint(x · 10^d) / 10^d [1/s]."""


def manoeuvre_time_scalar(t: float, start: float) -> float:
    """:func:`manoeuvre_time` for floats, bit for bit, without numpy's per-call cost [s].

    ``round`` of a float is round-half-even, as ``rint``; ``copysign`` keeps the zero's sign.
    """
    scaled = (t - start) * ELAPSED_SCALE
    return math.copysign(float(round(scaled)), scaled) / ELAPSED_SCALE


@njit(cache=True)
def _phases(times, start_time, duration, scale) -> tuple[np.ndarray, np.ndarray]:
    """Fractions of a manoeuvre done at ``times`` [s]: as they are and clipped to [0, 1].

    The manoeuvre time is :func:`manoeuvre_time`'s, rint(x · 10^d) / 10^d with ``scale`` = 10^d.
    """
    phases, clipped = np.empty(times.shape[0]), np.empty(times.shape[0])
    for k in range(times.shape[0]):
        s = np.rint((times[k] - start_time) * scale) / scale / duration
        phases[k] = s
        clipped[k] = 0.0 if s < 0.0 else 1.0 if s > 1.0 else s
    return phases, clipped


@njit(cache=True)
def _quintic_profile(phases, clipped, start_lat, span, duration) -> tuple[np.ndarray, np.ndarray]:
    """Lateral position [m] and speed [m/s] of a quintic path of ``span`` [m] over ``duration`` [s]:
    :func:`quintic` and :func:`quintic_rate` of an array."""
    lat, rate = np.empty(phases.shape[0]), np.empty(phases.shape[0])
    for k in range(phases.shape[0]):
        c, s = clipped[k], phases[k]
        lat[k] = start_lat + span * ((c * c) * c * (10.0 - 15.0 * c + 6.0 * (c * c)))
        inside = 30.0 * (s * s) * ((1.0 - s) * (1.0 - s)) if 0.0 <= s <= 1.0 else 0.0
        rate[k] = span * inside / duration
    return lat, rate


@dataclass
class LateralManoeuvre:
    """A quintic path from ``start_lat`` to ``target_lat`` begun at ``start_time`` [m, m, s].

    At a float time the path is computed in floats, at an array of times it is :meth:`profile`'s:
    the same arithmetic as :func:`quintic` and :func:`quintic_rate`.
    """

    start_lat: float
    target_lat: float
    start_time: float
    duration: float

    def _phase(self, t: float) -> float:
        """Fraction of the manoeuvre done at absolute time t [s] (unclipped)."""
        return manoeuvre_time_scalar(t, self.start_time) / self.duration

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
        if self.duration <= 0.0:
            return self.target_lat
        c = clip(self._phase(t), 0.0, 1.0)
        return self.start_lat + (self.target_lat - self.start_lat) * (
            (c * c) * c * (10.0 - 15.0 * c + 6.0 * (c * c))
        )

    def lat_rate_at(self, t: float) -> float:
        """Reference lateral speed at absolute time t [s], a float [m/s]."""
        if self.duration <= 0.0:
            return 0.0
        s = self._phase(t)
        rate = 30.0 * (s * s) * ((1.0 - s) * (1.0 - s)) if 0.0 <= s <= 1.0 else 0.0
        return (self.target_lat - self.start_lat) * rate / self.duration

    def profile(self, times: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Reference lateral position [m] and speed [m/s] at the absolute times ``times`` (1-d) [s]."""
        if self.duration <= 0.0:
            return np.full(times.shape, float(self.target_lat)), np.zeros(times.shape)
        phases, clipped = _phases(times, self.start_time, self.duration, ELAPSED_SCALE)
        span = self.target_lat - self.start_lat
        return _quintic_profile(phases, clipped, self.start_lat, span, self.duration)

    def complete(self, t: float) -> bool:
        # A small tolerance absorbs the rounding of t accumulated over low-level steps.
        return manoeuvre_time_scalar(t, self.start_time) >= self.duration - COMPLETE_TOLERANCE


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
