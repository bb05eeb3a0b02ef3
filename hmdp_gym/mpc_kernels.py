"""Compiled kernels of the low-level MPC's QP construction (numba, cached on disk).

``hmdp_gym/mpc.py`` calls these once per low-level step instead of a few dozen small numpy
operations. Every product and sum is written out in a fixed order (no BLAS, whose kernels the CPU
picks at run time and which sum in a kernel-specific order), and the elementary functions are
:mod:`hmdp_gym.elementary`'s, so the controller's outputs are the same on every machine
(``tests/hmdp_gym/test_mpc_golden.py``). :func:`np_max` and :func:`np_min` keep numpy's
``maximum`` / ``minimum`` rules (a NaN wins, and so does the second operand of a tie).

The first call in a fresh checkout compiles (a few seconds); later processes load the compiled
code from ``__pycache__``.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit

from hmdp_gym import elementary
from hmdp_gym.bicycle import HALF_LENGTH, bicycle_jacobians, bicycle_step
from hmdp_gym.numpy_rules import np_max, np_min


class StepLimits(NamedTuple):
    """The constants of one MPC step."""

    dt: float
    """T_l [s]."""
    max_steering: float
    """Front wheel angle bound [rad]."""
    max_lateral_acceleration: float
    """Lateral acceleration bound that tightens the steering bound at speed [m/s²]."""


class EllipseShape(NamedTuple):
    """The ellipse an obstacle keeps the ego out of, and what a free constraint row holds."""

    inverse_longitudinal_squared: float
    """1/A², A the semi-axis along the road [1/m²]."""
    inverse_lateral_squared: float
    """1/B², B the semi-axis across it [1/m²]."""
    longitudinal: float
    """A [m]."""
    same_lane_offset: float
    """Lateral offset under which an obstacle counts as in line with the ego [m]."""
    free_lower_bound: float
    """The lower bound of a row left free: OSQP's -infinity."""


def ellipse_shape(longitudinal: float, lateral: float, same_lane_offset: float, free: float) -> EllipseShape:
    """The :class:`EllipseShape` of semi-axes A = ``longitudinal`` and B = ``lateral`` [m]."""
    return EllipseShape(
        inverse_longitudinal_squared=1.0 / (longitudinal * longitudinal),
        inverse_lateral_squared=1.0 / (lateral * lateral),
        longitudinal=float(longitudinal),
        same_lane_offset=float(same_lane_offset),
        free_lower_bound=float(free),
    )


@njit(cache=True)
def steering_bound(speed, max_steering, max_lateral_acceleration):
    """Largest steering angle whose lateral acceleration v² sin β / (L/2) is admissible [rad]."""
    speed_squared = speed * speed
    sin_beta = max_lateral_acceleration * HALF_LENGTH / (1e-9 if 1e-9 > speed_squared else speed_squared)
    if sin_beta >= 1.0:
        return max_steering
    bound = elementary.atan(2.0 * elementary.tan(elementary.asin(sin_beta)))
    return bound if bound < max_steering else max_steering


@njit(cache=True)
def linearised_rollout(state, inputs, dt, states, jac_z, jac_u):
    """Roll :func:`hmdp_gym.bicycle.bicycle_step` out along ``inputs`` and linearise it at every step.

    :param state: ``[x, lat, heading, speed]``
    :param inputs: nominal ``[steering, acceleration]`` per step, shape ``(N, 2)``
    :param dt: [s]
    :param states: out, z̄_1..z̄_N ``(N, 4)``; ``jac_z`` out, ∂z_{k+1}/∂z_k ``(N, 4, 4)``;
        ``jac_u`` out, ∂z_{k+1}/∂u_k ``(N, 4, 2)``
    """
    x, lat, heading, speed = state[0], state[1], state[2], state[3]
    for k in range(inputs.shape[0]):
        steering, acceleration = inputs[k, 0], inputs[k, 1]
        bicycle_jacobians(heading, speed, steering, acceleration, dt, jac_z[k], jac_u[k])
        x, lat, heading, speed = bicycle_step(x, lat, heading, speed, steering, acceleration, dt)
        states[k, 0], states[k, 1], states[k, 2], states[k, 3] = x, lat, heading, speed


@njit(cache=True)
def condense(jac_z, jac_u, sens):
    """Sensitivities of z_1..z_N to u_0..u_{N-1}, ``δz_{k+1} = sens[k] @ δu``, out ``(N, 4, 2N)``."""
    sens[:] = 0.0
    for k in range(jac_z.shape[0]):
        if k:
            for i in range(4):
                for j in range(sens.shape[2]):
                    acc = 0.0
                    for m in range(4):
                        acc = acc + jac_z[k, i, m] * sens[k - 1, m, j]
                    sens[k, i, j] = acc
        for i in range(4):
            sens[k, i, 2 * k] = jac_u[k, i, 0]
            sens[k, i, 2 * k + 1] = jac_u[k, i, 1]


@njit(cache=True)
def reference_and_nominal(reference, last_plan, has_plan, dt, lower, upper, ref_accel, nominal):
    """a*_k of the speed reference and the nominal inputs ū of one step.

    :param reference: ``[lat*, ψ*, v*]`` per step ``(N, 3)``
    :param last_plan: the previous plan ``(N, 2)``, read only if ``has_plan``
    :param lower, upper: bounds of ``[steering, acceleration]`` per step, ``(N, 2)`` each
    :param ref_accel: out, a*_k [m/s²] ``(N,)``; the first step repeats the second (left as it
        is, zero, if N = 1)
    :param nominal: out, the previous plan shifted by one step (or zero steering and a* at
        first), clipped to the bounds ``(N, 2)``
    """
    n = reference.shape[0]
    for k in range(1, n):
        ref_accel[k] = (reference[k, 2] - reference[k - 1, 2]) / dt
    if n > 1:
        ref_accel[0] = ref_accel[1]
    for k in range(n):
        if has_plan:
            source = k + 1 if k + 1 < n else n - 1
            nominal[k, 0], nominal[k, 1] = last_plan[source, 0], last_plan[source, 1]
        else:
            nominal[k, 0], nominal[k, 1] = 0.0, ref_accel[k]
        for i in range(2):
            nominal[k, i] = np_min(np_max(nominal[k, i], lower[k, i]), upper[k, i])


@njit(cache=True)
def linearise_step(
    state,
    reference,
    last_plan,
    has_plan,
    limits,
    lower,
    upper,
    ref_accel,
    nominal,
    states,
    jac_z,
    jac_u,
    sens,
):
    """One step's steering bound, nominal inputs, linearised rollout and condensed sensitivities.

    :param limits: the step's :class:`StepLimits`
    :param lower, upper: input bounds ``(N, 2)``; their steering column is set here
    The other arguments are those of :func:`reference_and_nominal`, :func:`linearised_rollout`
    (``states``) and :func:`condense`.
    """
    bound = steering_bound(state[3], limits.max_steering, limits.max_lateral_acceleration)
    for k in range(lower.shape[0]):
        lower[k, 0] = -bound
        upper[k, 0] = bound
    reference_and_nominal(reference, last_plan, has_plan, limits.dt, lower, upper, ref_accel, nominal)
    linearised_rollout(state, nominal, limits.dt, states, jac_z, jac_u)
    condense(jac_z, jac_u, sens)


@njit(cache=True)
def condensed_states(base, sens, inputs, sign, out):
    """``out = base + sign · (sens @ inputs.ravel())``, each product summed over the inputs in order.

    :param base: ``(N, 4)``; ``sens``: ``(N, 4, 2N)``; ``inputs``: ``(N, 2)``; ``sign``: ±1.0
    :param out: ``(N, 4)`` (may be ``base``)
    """
    for k in range(sens.shape[0]):
        for i in range(4):
            acc = 0.0
            for c in range(sens.shape[2]):
                acc = acc + sens[k, i, c] * inputs[c // 2, c % 2]
            out[k, i] = base[k, i] + sign * acc


@njit(cache=True)
def tracking_cost(
    sens, offset, reference, weights_2, input_hessian, triu_rows, triu_cols, error, weighted, px, gradient
):
    """The input block of P and the parts of q of the tracking, input and input-rate costs.

    :param sens: ``(N, 4, 2N)``; ``offset``: z_k = offset_k + sens_k u, ``(N, 4)``
    :param reference: ``(N, 3)``; ``weights_2``: doubled tracking weights per row ``(3N,)``
    :param input_hessian: the constant input and input-rate part of P ``(2N, 2N)``
    :param triu_rows, triu_cols: P's upper triangle in CSC order
    :param error: out, (lat, ψ, v) at steps 1..N minus the reference at u = 0 ``(3N,)``
    :param weighted: out, ``weights_2 * gain`` ``(3N, 2N)``
    :param px: out, P's upper triangle over the inputs, ``gainᵀ weighted + input_hessian``
    :param gradient: out, q over the inputs before :func:`finish_gradient`, ``error @ weighted``
        summed over the rows in order ``(2N,)``
    """
    n, nu = sens.shape[0], sens.shape[2]
    for k in range(n):
        for i in range(3):
            row = 3 * k + i
            error[row] = offset[k, i + 1] - reference[k, i]
            for c in range(nu):
                weighted[row, c] = weights_2[row] * sens[k, i + 1, c]
    for c in range(nu):
        acc = 0.0
        for row in range(3 * n):
            acc = acc + error[row] * weighted[row, c]
        gradient[c] = acc
    for t in range(triu_rows.shape[0]):
        a, b = triu_rows[t], triu_cols[t]
        acc = 0.0
        for k in range(n):
            for i in range(3):
                acc = acc + sens[k, i + 1, a] * weighted[3 * k + i, b]
        px[t] = acc + input_hessian[a, b]


@njit(cache=True)
def finish_gradient(gradient, ref_accel, last_input, acceleration_weight_2, first_rate_weights_2):
    """q over the inputs: subtract the acceleration reference's and the last input's terms."""
    for k in range(ref_accel.shape[0]):
        gradient[2 * k + 1] -= acceleration_weight_2 * ref_accel[k]
    for i in range(2):
        gradient[i] -= first_rate_weights_2[i] * last_input[i]


@njit(cache=True)
def predict_obstacles(obstacles, times, out):
    """Positions of the obstacles at ``times``: double integrators that stop at standstill.

    :param obstacles: ``[x, lat, speed, acceleration]`` now, shape ``(M, 4)``
    :param times: [s], shape ``(N,)``
    :param out: ``x`` along the road [m], shape ``(M, N)`` (lat is held constant)
    """
    for j in range(obstacles.shape[0]):
        speed = np_max(obstacles[j, 2], 0.0)
        accel = obstacles[j, 3]
        # Time to standstill: finite only for braking vehicles.
        stop = (speed if accel < 0.0 else np.inf) / np_max(-accel, 1e-12)
        for k in range(times.shape[0]):
            t = np_min(times[k], stop)
            out[j, k] = obstacles[j, 0] + t * (speed + 0.5 * accel * t)


@njit(cache=True)
def nearest_in_range(x, obstacles, ellipse_range, max_obstacles):
    """Indices (ascending) of the nearest ``max_obstacles`` obstacles within ``ellipse_range`` of x.

    Ties in distance go to the lower index, as a stable sort would order them.
    """
    m = obstacles.shape[0]
    distance = np.empty(m)
    keep = np.empty(m, dtype=np.bool_)
    kept = 0
    for i in range(m):
        distance[i] = abs(obstacles[i, 0] - x)
        keep[i] = distance[i] <= ellipse_range
        kept += keep[i]
    indices = np.empty(min(kept, max_obstacles), dtype=np.int64)
    count = 0
    for i in range(m):
        if keep[i] and kept > max_obstacles:  # too many in range: only the nearest are kept
            closer = 0
            for j in range(m):
                closer += keep[j] and (distance[j] < distance[i] or (distance[j] == distance[i] and j < i))
            if closer >= max_obstacles:
                continue
        if keep[i]:
            indices[count] = i
            count += 1
    return indices


@njit(cache=True)
def select_obstacles(x, obstacles, ellipse_range, max_obstacles, out):
    """The rows of :func:`nearest_in_range`'s obstacles, in its order, into ``out``; returns how many."""
    indices = nearest_in_range(x, obstacles, ellipse_range, max_obstacles)
    for k in range(indices.shape[0]):
        out[k, :] = obstacles[indices[k], :]
    return indices.shape[0]


@njit(cache=True)
def ellipse_rows(sens, offset, nominal, obstacles, times, shape, rows_used, ax_inputs, lower_ellipse):
    """Fill the ellipse rows ``n·S u + s >= h - n·(offset - p_j)`` of A and l; return the rows used.

    Row ``j·N + k`` holds obstacle j at step k+1; rows used at the previous step and not now are
    emptied and left free (lower bound ``shape.free_lower_bound``).

    :param sens: ``(N, 4, 2N)``; ``offset``: z_k = offset_k + sens_k u ``(N, 4)``
    :param nominal: z̄_1..z̄_N ``(N, 4)``, where the ellipses are linearised
    :param obstacles: the obstacles kept, ``[x, lat, speed, acceleration]`` ``(M, 4)``
    :param shape: :class:`EllipseShape`
    :param ax_inputs: A's values over the input columns ``(2N, 1 + rows)``: each column's bound
        row, then its ellipse rows
    :param lower_ellipse: l over the ellipse rows
    """
    n, nu = sens.shape[0], sens.shape[2]
    rows = obstacles.shape[0] * n
    for row in range(rows, rows_used):
        ax_inputs[:, 1 + row] = 0.0
        lower_ellipse[row] = shape.free_lower_bound
    obs_x = np.empty((obstacles.shape[0], n))
    predict_obstacles(obstacles, times, obs_x)
    for j in range(obstacles.shape[0]):
        obs_lat = obstacles[j, 1]
        for k in range(n):
            dx = nominal[k, 0] - obs_x[j, k]
            dy = nominal[k, 1] - obs_lat
            gx = dx * shape.inverse_longitudinal_squared  # half the gradient of the ellipse function
            gy = dy * shape.inverse_lateral_squared
            norm = elementary.hypot(gx, gy)
            if norm == 0.0:  # exactly on the obstacle's centre: push backwards
                dx = -1e-6
                gx = dx * shape.inverse_longitudinal_squared
                norm = elementary.hypot(gx, gy)
            # Tangent half-plane at the radial projection p_j + d / r: n·(p - p_j) >= r / |∇|.
            nx, ny = gx / norm, gy / norm
            lower = math.sqrt(dx * gx + dy * gy) / norm
            # An obstacle (nearly) in line with the ego is kept clear of by braking, not by
            # swerving into the other lane: its half-plane is the vertex tangent, |x - x_j| >= A.
            if abs(dy) < shape.same_lane_offset:
                nx, ny, lower = (1.0 if dx >= 0.0 else -1.0), 0.0, shape.longitudinal
            lower -= nx * (offset[k, 0] - obs_x[j, k])
            lower -= ny * (offset[k, 1] - obs_lat)
            row = j * n + k
            for c in range(nu):
                ax_inputs[c, 1 + row] = nx * sens[k, 0, c] + ny * sens[k, 1, c]
            lower_ellipse[row] = lower
    return rows


@njit(cache=True)
def clip_plan(solution, lower, upper, plan):
    """The first 2N entries of OSQP's ``solution`` as inputs ``(N, 2)``, clipped to the bounds."""
    for k in range(plan.shape[0]):
        for i in range(2):
            plan[k, i] = np_min(np_max(solution[2 * k + i], lower[k, i]), upper[k, i])
