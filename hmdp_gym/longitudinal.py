"""The longitudinal double integrator of the ideal low level and of the planners' ego model.

One compiled function (numba, cached; callable from Python): the env's ideal low level and
post-goal window, and the planners' ego hypotheses all step with it.
"""

from __future__ import annotations

from numba import njit

from hmdp_gym.constants import MAX_SPEED
from hmdp_gym.numpy_rules import np_min


@njit(cache=True)
def longitudinal_step(x, v, acceleration, dt):
    """One step of ``dt`` [s] at ``acceleration`` [m/s²] from (x [m], v [m/s]): exact double
    integrator, the acceleration limited so the speed stays at most MAX_SPEED and a braking
    vehicle stopping within the step (and staying stopped).

    :return: (x, v, the acceleration applied over the step) [m, m/s, m/s²]
    """
    acc = acceleration
    if acc > 0.0:
        acc = np_min(acc, (MAX_SPEED - v) / dt)
    stops = acc < 0.0 and v + acc * dt < 0.0
    t_move = v / -acc if stops else dt
    x_next = x + v * t_move + 0.5 * acc * (t_move * t_move)
    v_next = 0.0 if stops else v + acc * dt
    return x_next, v_next, (v_next - v) / dt
