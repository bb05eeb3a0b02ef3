"""highway-env's kinematic bicycle model (``Vehicle.step``: slip angle at the centre of gravity),
the plant of the MPC low level, and its derivatives for the MPC's linearisation.

Road coordinates: ``x`` along the road [m], ``lat`` lateral offset from the right lane's centre
[m], ``heading`` [rad] (positive towards the left), ``speed`` [m/s]. Compiled (numba, cached;
callable from Python): the env steps the ego with :func:`bicycle_step` and the MPC predicts with
the same function.
"""

from __future__ import annotations

from numba import njit

from hmdp_gym import elementary
from hmdp_gym.constants import MAX_SPEED, MIN_SPEED, VEHICLE_LENGTH

HALF_LENGTH = VEHICLE_LENGTH / 2
"""Distance from the centre of gravity to either axle [m]."""


@njit(cache=True)
def _clipped_speed(speed, acceleration, dt):
    free = speed + acceleration * dt
    return free, min(max(free, MIN_SPEED), MAX_SPEED)


@njit(cache=True)
def bicycle_step(x, lat, heading, speed, steering, acceleration, dt):
    """One Euler step of ``dt`` [s] with ``steering`` (front wheel angle) [rad] and
    ``acceleration`` [m/s²]; the speed stays in [MIN_SPEED, MAX_SPEED].

    :return: the next (x, lat, heading, speed) [m, m, rad, m/s]
    """
    beta = elementary.atan(0.5 * elementary.tan(steering))
    x_next = x + speed * elementary.cos(heading + beta) * dt
    lat_next = lat + speed * elementary.sin(heading + beta) * dt
    heading_next = heading + speed * elementary.sin(beta) / HALF_LENGTH * dt
    return x_next, lat_next, heading_next, _clipped_speed(speed, acceleration, dt)[1]


@njit(cache=True)
def bicycle_jacobians(heading, speed, steering, acceleration, dt, jac_state, jac_input):
    """∂(next state)/∂(x, lat, heading, speed) into ``jac_state`` ``(4, 4)`` and
    ∂(next state)/∂(steering, acceleration) into ``jac_input`` ``(4, 2)`` of :func:`bicycle_step`
    (the speed clip has zero slope while it is active)."""
    jac_state[:] = 0.0
    jac_input[:] = 0.0
    tan_d = elementary.tan(steering)
    beta = elementary.atan(0.5 * tan_d)
    dbeta = 0.5 * (1.0 + tan_d * tan_d) / (1.0 + 0.25 * tan_d * tan_d)  # dβ/dδ
    cos_c, sin_c = elementary.cos(heading + beta), elementary.sin(heading + beta)
    sin_b, cos_b = elementary.sin(beta), elementary.cos(beta)
    vdt = speed * dt
    jac_state[0, 0] = jac_state[1, 1] = jac_state[2, 2] = 1.0
    jac_state[0, 2], jac_state[0, 3] = -vdt * sin_c, dt * cos_c
    jac_state[1, 2], jac_state[1, 3] = vdt * cos_c, dt * sin_c
    jac_state[2, 3] = dt * sin_b / HALF_LENGTH
    jac_input[0, 0] = -vdt * sin_c * dbeta
    jac_input[1, 0] = vdt * cos_c * dbeta
    jac_input[2, 0] = vdt * cos_b * dbeta / HALF_LENGTH
    free, clipped = _clipped_speed(speed, acceleration, dt)
    if clipped == free:
        jac_state[3, 3], jac_input[3, 1] = 1.0, dt
