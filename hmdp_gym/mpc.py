"""The low-level path planner: linear time-varying MPC on the kinematic bicycle model (OSQP).

The paper's low level is an MPC with a quadratic reference-tracking cost and elliptic safety
constraints with respect to the surrounding vehicles, on the kinematic bicycle model, with a
horizon of N_l = 3 steps of T_l = 0.1 s.

Each call of :meth:`MPCController.control` is one real-time iteration:

1. the nominal inputs ū are the previous plan shifted by one step; the nominal states z̄ are
   :func:`hmdp_gym.bicycle.bicycle_step` (the plant's own Euler model) rolled out from the
   measured state;
2. the model is linearised along (z̄, ū) and the states are condensed out,
   ``z = z̄ + S (u - ū)``, so the prediction equals the plant's at u = ū;
3. one QP over ``w = [δ_0, a_0, ..., δ_{N-1}, a_{N-1}, s_1, ..., s_{N·M}]`` is solved::

       min  Σ_k w_lat (lat_k - lat*_k)² + w_ψ (ψ_k - ψ*_k)² + w_v (v_k - v*_k)²
            + Σ_k w_δ δ_k² + w_a (a_k - a*_k)² + w_δ̇ (δ_k - δ_{k-1})² + w_ȧ (a_k - a_{k-1})²
            + ρ Σ s²
       s.t. |δ_k| <= δ_max(v),  a_min <= a_k <= a_max,
            n_kj · (p_k - p_j,k) + s_kj >= h_kj,  s_kj >= 0     (linearised ellipses)

   where ψ* = atan2(d lat*/dt, v*), a* is the acceleration of the speed reference,
   (δ_{-1}, a_{-1}) is the input applied last and δ_max(v) also keeps the lateral acceleration
   v² sin β / (L/2) within ``max_lateral_acceleration``. The ellipse
   ((x - x_j)/A)² + ((lat - lat_j)/B)² >= 1 around obstacle j is replaced by its tangent
   half-plane at the radial projection of the nominal point onto the ellipse.

The sparsity pattern is fixed (``max_obstacles`` constraint slots, unused ones are free rows), so
OSQP is set up once per episode and every later step is one in-place update of q, l, u and of the
values of P and A, and a warm-started solve. The per-step linearisation, condensing, cost and
half-plane construction are compiled kernels (``hmdp_gym/mpc_kernels.py``, numba) that write every
product out in a fixed order, so the QP is the same on every machine. OSQP's extension object is
driven directly, with the data and settings its Python wrapper would pass.
"""

from __future__ import annotations

import numpy as np
import osqp
import scipy.sparse as sp

from hmdp_gym import elementary
from hmdp_gym import mpc_kernels as kernels
from hmdp_gym.settings import validate_mpc

SAME_LANE_OFFSET = 1.0  # lateral offset below which an obstacle is treated as in line [m]
OSQP_INFINITY = osqp.constant("OSQP_INFTY")  # OSQP's bound for "unbounded" [m, rad, m/s²]

ACCEPTED_STATUS = ("solved", "solved inaccurate")
"""OSQP statuses whose solution is applied as it is."""
APPROXIMATE_STATUS = ("maximum iterations reached", "run time limit reached")
"""OSQP statuses whose last iterate is applied if its primal residual is small enough; its first
input, clipped to the bounds, is then within a few mrad and cm/s² of the optimum."""


def input_hessian(input_weights: np.ndarray, rate_weights: np.ndarray) -> np.ndarray:
    """The input and input-rate part of P, ``2 (diag(w_u) + Dᵀ diag(w_rate) D)`` ``(2N, 2N)``.

    D's rows are u_k - u_{k-1} (u_{-1} enters q), so each entry sums at most two products, in
    row order. :param input_weights, rate_weights: per input ``(2N,)``
    """
    nu = len(input_weights)
    hessian = np.zeros((nu, nu))
    for a in range(nu):
        for b in range(nu):
            total = input_weights[a] if a == b else 0.0
            for row in range(nu):  # D[row, a] is 1 at row == a, -1 at row == a + 2
                d_a = (row == a) - (row == a + 2)
                d_b = (row == b) - (row == b + 2)
                if d_a and d_b:
                    total = total + rate_weights[row] * float(d_a * d_b)
            hessian[a, b] = 2.0 * total
    return hessian


def linearised_rollout(
    state: np.ndarray, inputs: np.ndarray, dt: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Roll :func:`hmdp_gym.bicycle.bicycle_step` out along ``inputs`` and linearise it at every step.

    :param state: ``[x, lat, heading, speed]``
    :param inputs: nominal ``[steering, acceleration]`` per step, shape ``(N, 2)``
    :param dt: [s]
    :return: nominal states z̄_1..z̄_N ``(N, 4)``, Jacobians ∂z_{k+1}/∂z_k ``(N, 4, 4)`` and
        ∂z_{k+1}/∂u_k ``(N, 4, 2)``
    """
    inputs = np.asarray(inputs, dtype=float)
    n = len(inputs)
    states, jac_z, jac_u = np.empty((n, 4)), np.empty((n, 4, 4)), np.empty((n, 4, 2))
    state = np.asarray(state, dtype=float)
    kernels.linearised_rollout(state, inputs, dt, states, jac_z, jac_u)
    return states, jac_z, jac_u


def condense(jac_z: np.ndarray, jac_u: np.ndarray) -> np.ndarray:
    """Sensitivities of z_1..z_N to u_0..u_{N-1}, ``δz_{k+1} = S[k] @ δu``, shape ``(N, 4, 2N)``."""
    sens = np.empty((len(jac_z), 4, 2 * len(jac_z)))
    kernels.condense(jac_z, jac_u, sens)
    return sens


def predict_obstacles(obstacles: np.ndarray, times: np.ndarray) -> np.ndarray:
    """Positions of the obstacles at ``times``: double integrators that stop at standstill.

    :param obstacles: ``[x, lat, speed, acceleration]`` now, shape ``(M, 4)``
    :param times: [s], shape ``(N,)``
    :return: ``x`` along the road [m], shape ``(M, N)`` (lat is held constant)
    """
    obstacles, times = np.asarray(obstacles, dtype=float), np.asarray(times, dtype=float)
    out = np.empty((len(obstacles), len(times)))
    kernels.predict_obstacles(obstacles, times, out)
    return out


def steering_bound(speed: float, max_steering: float, max_lateral_acceleration: float) -> float:
    """Largest steering angle whose lateral acceleration v² sin β / (L/2) is admissible [rad]."""
    return kernels.steering_bound(float(speed), float(max_steering), float(max_lateral_acceleration))


class MPCController:
    """Linear time-varying MPC on the bicycle model, one OSQP QP per low-level step.

    :param config: entries overriding :data:`~hmdp_gym.settings.MPC_DEFAULTS`

    Diagnostics after each :meth:`control`: ``last_status`` (OSQP status, or ``"unsolved"``),
    ``last_iterations``, ``last_slack`` (largest ellipse slack of the solution [m]),
    ``last_plan`` (planned inputs ``(N, 2)``), ``last_prediction`` (states ``(N, 4)`` the
    linearised model predicts for the plan), ``solve_count``, ``fallback_count`` (calls that
    applied the fallback input) and ``approximate_count`` (calls that applied an iterate OSQP
    stopped at the iteration cap, see :data:`APPROXIMATE_STATUS`).
    """

    def __init__(self, config: dict | None = None) -> None:
        self.config = validate_mpc(config)
        self.horizon = self.config["horizon"]
        self.dt = self.config["dt"]
        self.n_inputs = 2 * self.horizon
        self.n_slacks = self.horizon * self.config["max_obstacles"]
        self.times = self.dt * np.arange(1, self.horizon + 1)
        self._build_qp_data()
        self._build_workspace()
        self._build_solver_settings()
        self.reset()

    def reset(self) -> None:
        """Forget the previous plan, the last applied input and the solver's warm start."""
        self._solver = None  # OSQP's extension solver, set up at the next call
        self.last_plan: np.ndarray | None = None
        self.last_input = np.zeros(2)
        self._prediction: tuple | None = None
        self.last_status = "unsolved"
        self.last_iterations = 0
        self.last_slack = 0.0
        self.solve_count = 0
        self.fallback_count = 0
        self.approximate_count = 0

    @property
    def last_prediction(self) -> np.ndarray | None:
        """States ``(N, 4)`` the linearised model predicts for the last plan (None before a call)."""
        if self._prediction is None:
            return None
        offset, sens, plan = self._prediction
        states = np.empty_like(offset)
        kernels.condensed_states(offset, sens, plan, 1.0, states)
        return states

    # -- QP data -----------------------------------------------------------------------------

    def _build_qp_data(self) -> None:
        """Constant cost terms, the fixed CSC patterns of P and A, and the buffers of q, l, u."""
        c, n, nu, ns = self.config, self.horizon, self.n_inputs, self.n_slacks
        # Weights are stored doubled: OSQP minimises ½wᵀPw + qᵀw.
        tracking = [c["weight_lat"], c["weight_heading"], c["weight_speed"]]
        self._tracking_weights_2 = 2.0 * np.tile(tracking, n)
        input_weights = np.tile([c["weight_steering"], c["weight_acceleration"]], n)
        rate_weights = np.tile([c["weight_steering_rate"], c["weight_acceleration_rate"]], n)
        self._acceleration_weight_2 = 2.0 * c["weight_acceleration"]
        self._first_rate_weights_2 = 2.0 * rate_weights[:2]
        self._input_hessian = input_hessian(input_weights, rate_weights)
        self._reference = np.empty((n, 3))  # lat*, ψ*, v* per step

        # P (upper triangle, CSC): dense over the inputs, diagonal over the slacks.
        rows, cols = np.triu_indices(nu)
        order = np.lexsort((rows, cols))  # CSC order: by column, then row
        self._triu = (rows[order], cols[order])
        n_triu = len(order)
        p_indices = np.concatenate([self._triu[0], nu + np.arange(ns)])
        p_indptr = np.concatenate(
            [[0], [k * (k + 1) // 2 for k in range(1, nu + 1)], n_triu + np.arange(1, ns + 1)]
        )
        self._p_pattern = (p_indices.astype(np.int64), p_indptr.astype(np.int64))
        self._px = np.empty(n_triu + ns)
        self._px_inputs = self._px[:n_triu]
        self._px[n_triu:] = 2.0 * c["slack_weight"]

        # A rows: input bounds [0, nu), ellipses [nu, nu + ns), slack bounds [nu + ns, nu + 2ns).
        # An input column holds its bound row and every ellipse row, a slack column two ones.
        per_input = 1 + ns
        a_indices = np.concatenate(
            [np.concatenate([[j], nu + np.arange(ns)]) for j in range(nu)]
            + [np.array([nu + s, nu + ns + s]) for s in range(ns)]
        )
        a_indptr = np.concatenate([per_input * np.arange(nu + 1), per_input * nu + 2 * np.arange(1, ns + 1)])
        self._a_pattern = (a_indices.astype(np.int64), a_indptr.astype(np.int64))
        self._ax = np.ones(len(a_indices))
        self._ax_inputs = self._ax[: per_input * nu].reshape(nu, per_input)  # a view
        self._ax_inputs[:, 1:] = 0.0

        self._q = np.zeros(nu + ns)  # slacks: purely quadratic, a linear term spoils the tolerance
        self._q_inputs = self._q[:nu]
        # Unbounded is OSQP's ±infinity, as its wrapper would clip ±inf to.
        self._lower = np.concatenate([np.zeros(nu), np.full(ns, -OSQP_INFINITY), np.zeros(ns)])
        self._upper = np.concatenate([np.zeros(nu), np.full(ns, OSQP_INFINITY), np.full(ns, OSQP_INFINITY)])
        self._lower_inputs = self._lower[:nu].reshape(n, 2)  # views, refreshed every call
        self._upper_inputs = self._upper[:nu].reshape(n, 2)
        self._lower_inputs[:, 1] = c["min_acceleration"]
        self._upper_inputs[:, 1] = c["max_acceleration"]
        self._lower_ellipse = self._lower[nu : nu + ns]
        self._ellipse_rows_used = 0
        self._ellipse_shape = kernels.ellipse_shape(
            c["ellipse_longitudinal"], c["ellipse_lateral"], SAME_LANE_OFFSET, -OSQP_INFINITY
        )

    def _build_workspace(self) -> None:
        """Buffers the kernels fill at every call, and their scalar parameters."""
        c, n, nu = self.config, self.horizon, self.n_inputs
        self._limits = kernels.StepLimits(self.dt, c["max_steering"], c["max_lateral_acceleration"])
        self._ref_accel = np.zeros(n)  # a*_k [m/s²]
        self._nominal_u = np.empty((n, 2))
        self._nominal_z = np.empty((n, 4))
        self._jac_z = np.empty((n, 4, 4))
        self._jac_u = np.empty((n, 4, 2))
        self._sens = np.empty((n, 4, nu))
        self._error = np.empty(3 * n)
        self._weighted = np.empty((3 * n, nu))
        self._obstacles = np.empty((c["max_obstacles"], 4))  # the obstacles kept, refreshed every call

    def _build_solver_settings(self) -> None:
        """OSQP's extension module (the default algebra) and the settings every set-up uses."""
        self._osqp = osqp.OSQP().ext
        self._settings = self._osqp.OSQPSettings()
        self._osqp.osqp_set_default_settings(self._settings)
        settings = dict(
            eps_abs=self.config["solver_eps"],
            eps_rel=self.config["solver_eps"],
            max_iter=self.config["solver_max_iter"],
            polishing=False,
            adaptive_rho=True,
            adaptive_rho_interval=25,  # iteration based (0 would be time based, not reproducible)
            check_termination=5,
            check_dualgap=False,  # the duality gap turns NaN on warm re-solves and stalls
            warm_starting=True,
            verbose=False,
        )
        for key, value in settings.items():
            setattr(self._settings, key, value)

    def _setup_solver(self) -> None:
        """A fresh OSQP solver on the current data: the wrapper's ``setup`` without its checks."""
        nu, ns = self.n_inputs, self.n_slacks
        size, rows = nu + ns, nu + 2 * ns
        p = sp.csc_matrix((self._px.copy(), *self._p_pattern), shape=(size, size))
        a = sp.csc_matrix((self._ax.copy(), *self._a_pattern), shape=(rows, size))
        ext = self._osqp
        self._solver = osqp.OSQP.raises_error(
            ext.OSQPSolver,
            ext.CSC(p),
            self._q,
            ext.CSC(a),
            self._lower,
            self._upper,
            rows,
            size,
            self._settings,
        )

    def _select_obstacles(self, x: float, obstacles: np.ndarray) -> np.ndarray:
        """The nearest ``max_obstacles`` obstacles within ``ellipse_range`` of ``x`` along the road."""
        obstacles = np.asarray(obstacles, dtype=float)
        if not obstacles.size:
            return obstacles.reshape(0, 4)
        if obstacles.ndim != 2 or obstacles.shape[1] != 4:
            raise ValueError(f"obstacles: expected shape (M, 4), got {obstacles.shape}")
        c = self.config
        count = kernels.select_obstacles(
            x, obstacles, c["ellipse_range"], c["max_obstacles"], self._obstacles
        )
        return self._obstacles[:count]

    # -- control -----------------------------------------------------------------------------

    def control(
        self,
        state: np.ndarray,
        ref_lat: np.ndarray,
        ref_lat_rate: np.ndarray,
        ref_speed: np.ndarray,
        obstacles: np.ndarray,
    ) -> tuple[float, float]:
        """Solve the MPC problem and return the first input.

        :param state: ego ``[x, lat, heading, speed]`` now
        :param ref_lat: reference lat at t+dt ... t+N·dt [m], shape ``(N,)``
        :param ref_lat_rate: reference d lat/dt at the same times [m/s], shape ``(N,)``
        :param ref_speed: reference speed at the same times [m/s], shape ``(N,)``
        :param obstacles: surrounding vehicles now, one ``[x, lat, speed, acceleration]`` per
            row, shape ``(M, 4)`` (M may be 0)
        :return: (steering [rad], acceleration [m/s²]) to apply over the next dt
        """
        state = np.asarray(state, dtype=float)
        obstacles = self._select_obstacles(state[0], obstacles)
        reference = self._reference
        reference[:, 0] = ref_lat
        reference[:, 2] = ref_speed
        for k in range(self.horizon):
            reference[k, 1] = elementary.atan2(float(ref_lat_rate[k]), float(reference[k, 2]))
        has_plan = self.last_plan is not None
        nominal_u, nominal_z, sens = self._nominal_u, self._nominal_z, self._sens
        kernels.linearise_step(
            state,
            reference,
            self.last_plan if has_plan else nominal_u,
            has_plan,
            self._limits,
            self._lower_inputs,
            self._upper_inputs,
            self._ref_accel,
            nominal_u,
            nominal_z,
            self._jac_z,
            self._jac_u,
            sens,
        )
        offset = np.empty_like(nominal_z)  # z_k = offset_k + S_k u
        kernels.condensed_states(nominal_z, sens, nominal_u, -1.0, offset)
        self._set_cost(sens, offset)
        self._ellipse_rows_used = kernels.ellipse_rows(
            sens,
            offset,
            nominal_z,
            obstacles,
            self.times,
            self._ellipse_shape,
            self._ellipse_rows_used,
            self._ax_inputs,
            self._lower_ellipse,
        )

        plan = self._solve()
        if plan is None:
            self.fallback_count += 1
            plan = nominal_u.copy() if has_plan else self._feedback(state)
        self.last_plan = plan
        self._prediction = (offset, sens.copy(), plan)  # last_prediction, computed when asked for
        self.last_input = plan[0].copy()
        return float(plan[0, 0]), float(plan[0, 1])

    def _set_cost(self, sens: np.ndarray, offset: np.ndarray) -> None:
        """Fill the input block of P and q from the tracking, input and input-rate costs."""
        error, weighted, gradient = self._error, self._weighted, self._q_inputs
        kernels.tracking_cost(
            sens,
            offset,
            self._reference,
            self._tracking_weights_2,
            self._input_hessian,
            *self._triu,
            error,
            weighted,
            self._px_inputs,
            gradient,
        )
        kernels.finish_gradient(
            gradient,
            self._ref_accel,
            self.last_input,
            self._acceleration_weight_2,
            self._first_rate_weights_2,
        )

    def _solve(self) -> np.ndarray | None:
        """Update and solve the QP; the planned inputs ``(N, 2)``, or None if OSQP failed."""
        if self._solver is None:
            self._setup_solver()
        else:
            self._solver.update_data_vec(q=self._q, l=self._lower, u=self._upper)
            self._solver.update_data_mat(P_x=self._px, P_i=None, A_x=self._ax, A_i=None)
        self._solver.solve()
        info = self._solver.info
        self.solve_count += 1
        self.last_status = info.status
        self.last_iterations = info.iter
        solution = self._solver.solution.x
        if not np.isfinite(solution).all():
            self._solver = None  # set up afresh at the next call: no warm start from NaNs
            return None
        if self.last_status not in ACCEPTED_STATUS:
            if self.last_status not in APPROXIMATE_STATUS:
                return None
            if info.prim_res > self.config["solver_accept_residual"]:
                return None
            self.approximate_count += 1
        self.last_slack = float(np.maximum.reduce(solution[self.n_inputs :])) if self.n_slacks else 0.0
        plan = np.empty((self.horizon, 2))
        kernels.clip_plan(solution, self._lower_inputs, self._upper_inputs, plan)
        return plan

    def _feedback(self, state: np.ndarray) -> np.ndarray:
        """Fallback without a previous plan: proportional lateral and speed feedback, held [N, 2]."""
        lat_ref, heading_ref, speed_ref = self._reference[0]
        speed = max(state[3], 1.0)
        steering = -2.0 * (state[1] - lat_ref) / speed - (state[2] - heading_ref)
        acceleration = (speed_ref - state[3]) / (3.0 * self.dt)
        plan = np.tile([steering, acceleration], (self.horizon, 1))
        return np.clip(plan, self._lower_inputs, self._upper_inputs)
