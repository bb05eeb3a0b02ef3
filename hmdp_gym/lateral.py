"""The lateral reference of a lane change: the quintic path of paper eq. (yupdate), its duration,
and the time into it.

Compiled functions (numba, cached; callable from Python) that the env's mode reference
(:class:`hmdp_gym.ego.ModeReference`) and the planners' ego model both call.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from hmdp_gym.constants import ELAPSED_DECIMALS

ELAPSED_SCALE = float(10**ELAPSED_DECIMALS)
"""Manoeuvre times are multiples of 1 / ELAPSED_SCALE [1/s]."""


@njit(cache=True)
def manoeuvre_time(t, start):
    """Time into a manoeuvre begun at ``start`` [s], rounded to ELAPSED_DECIMALS (half to even).

    Rounding makes the env (which accumulates its clock step by step) and the planners (which add
    T_l to an elapsed time read from the observation) agree to the bit, so a constraint on a knife
    edge (the lane line reached exactly at half the lane change) comes out the same on both sides.
    """
    return np.rint((t - start) * ELAPSED_SCALE) / ELAPSED_SCALE


@njit(cache=True)
def manoeuvre_duration(start_lat, target_lat, lane_width, t_qlc):
    """Duration of a QLC or Return from ``start_lat`` to ``target_lat`` [s]: t_qlc scaled by the
    distance left [m]."""
    return t_qlc * abs(target_lat - start_lat) / lane_width


@njit(cache=True)
def quintic(s):
    """The normalised lane-change shape 10s³ - 15s⁴ + 6s⁵, s clipped to [0, 1]."""
    c = 0.0 if s < 0.0 else 1.0 if s > 1.0 else s
    return (c * c) * c * (10.0 - 15.0 * c + 6.0 * (c * c))


@njit(cache=True)
def quintic_rate(s):
    """d quintic / ds = 30s²(1 - s)², zero outside [0, 1]."""
    return 30.0 * (s * s) * ((1.0 - s) * (1.0 - s)) if 0.0 <= s <= 1.0 else 0.0


@njit(cache=True)
def lateral_position(start_lat, target_lat, elapsed, duration):
    """The quintic path's lateral position [m] at manoeuvre time ``elapsed`` (rounded) [s]."""
    if duration <= 0.0:
        return target_lat
    return start_lat + (target_lat - start_lat) * quintic(elapsed / duration)


@njit(cache=True)
def lateral_speed(start_lat, target_lat, elapsed, duration):
    """The quintic path's lateral speed [m/s] at manoeuvre time ``elapsed`` (rounded) [s]."""
    if duration <= 0.0:
        return 0.0
    return (target_lat - start_lat) * quintic_rate(elapsed / duration) / duration


@njit(cache=True)
def lateral_profile(start_lat, target_lat, start_time, duration, times):
    """Lateral position [m] and speed [m/s] of the path at the absolute ``times`` ``(n,)`` [s]."""
    lat, rate = np.empty(times.shape[0]), np.empty(times.shape[0])
    for k in range(times.shape[0]):
        elapsed = manoeuvre_time(times[k], start_time)
        lat[k] = lateral_position(start_lat, target_lat, elapsed, duration)
        rate[k] = lateral_speed(start_lat, target_lat, elapsed, duration)
    return lat, rate
