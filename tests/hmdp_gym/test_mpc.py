"""The low-level MPC closed around the plant's own bicycle model (bicycle.bicycle_step) at 0.1 s."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hmdp_gym import bicycle
from hmdp_gym.ego import LateralManoeuvre
from hmdp_gym.lateral import manoeuvre_duration
from hmdp_gym.mpc import (
    MPCController,
    condense,
    linearised_rollout,
    predict_obstacles,
    steering_bound,
)
from hmdp_gym.settings import MPC_DEFAULTS

LANE_WIDTH = 3.8  # [m]
T_QLC = 2.4  # [s]
SPEED = 25.0  # [m/s]
DT = MPC_DEFAULTS["dt"]
NO_OBSTACLES = np.zeros((0, 4))


def bicycle_step(state, steering, acceleration, dt) -> np.ndarray:
    """The plant's step on a state vector ``[x, lat, heading, speed]``."""
    return np.array(
        bicycle.bicycle_step(*np.asarray(state, dtype=float).tolist(), steering, acceleration, dt)
    )


def advance_longitudinal(x, v, a, dt):
    """Double integrators that stop at standstill, elementwise: (x, v) after ``dt`` [s]."""
    stops = (a < 0.0) & (v + a * dt < 0.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        t_move = np.where(stops, v / -a, dt)
    return x + v * t_move + 0.5 * a * (t_move * t_move), np.where(stops, 0.0, v + a * dt)


def closed_loop(
    controller: MPCController,
    lateral,
    speed_ref,
    duration: float,
    state=(0.0, 0.0, 0.0, SPEED),
    obstacles=NO_OBSTACLES,
) -> dict[str, np.ndarray]:
    """Run the controller on the plant; ``lateral(t)`` gives the manoeuvre in force at t.

    The obstacles ``[x, lat, speed, acceleration]`` move as double integrators that stop.

    :return: times, states after each step ``(K, 4)``, inputs ``(K, 2)``, reference lat and speed
    """
    state = np.array(state, dtype=float)
    obstacles = np.array(obstacles, dtype=float)
    offsets = DT * np.arange(1, controller.horizon + 1)
    log = {"t": [], "state": [], "input": [], "ref_lat": [], "ref_speed": []}
    for i in range(int(round(duration / DT))):
        t = i * DT
        manoeuvre = lateral(t)
        times = t + offsets
        u = controller.control(
            state, manoeuvre.lat(times), manoeuvre.lat_rate(times), speed_ref(times), obstacles
        )
        state = bicycle_step(state, u[0], u[1], DT)
        x, v = advance_longitudinal(obstacles[:, 0], obstacles[:, 2], obstacles[:, 3], DT)
        obstacles[:, 0], obstacles[:, 2] = x, v
        log["t"].append(t + DT)
        log["state"].append(state)
        log["input"].append(u)
        log["ref_lat"].append(float(manoeuvre.lat(t + DT)))
        log["ref_speed"].append(float(speed_ref(np.array([t + DT]))[0]))
    return {key: np.array(value) for key, value in log.items()}


def constant_speed(times: np.ndarray) -> np.ndarray:
    return np.full_like(times, SPEED)


def braking_speed(times: np.ndarray) -> np.ndarray:
    return np.maximum(SPEED - 4.0 * times, 0.0)


QLC = LateralManoeuvre(0.0, LANE_WIDTH, 0.0, T_QLC)


def qlc(t: float) -> LateralManoeuvre:
    return QLC


def lateral_rms(log) -> float:
    return float(np.sqrt(np.mean((log["state"][:, 1] - log["ref_lat"]) ** 2)))


# -- the prediction model is the plant ---------------------------------------------------------


def test_rollout_reproduces_the_plant_and_its_jacobians():
    state = np.array([3.0, 1.2, 0.08, 22.0])
    inputs = np.array([[0.05, 1.5], [-0.02, -3.0], [0.01, 0.5]])
    states, jac_z, jac_u = linearised_rollout(state, inputs, DT)
    plant = state
    for k, (steering, acceleration) in enumerate(inputs):
        z = plant
        plant = bicycle_step(z, steering, acceleration, DT)
        np.testing.assert_array_equal(states[k], plant)
        eps = 1e-6
        for i in range(4):
            dz = np.zeros(4)
            dz[i] = eps
            fd = (
                bicycle_step(z + dz, steering, acceleration, DT)
                - bicycle_step(z - dz, steering, acceleration, DT)
            ) / (2 * eps)
            np.testing.assert_allclose(jac_z[k][:, i], fd, atol=1e-7)
        fd_steer = (
            bicycle_step(z, steering + eps, acceleration, DT)
            - bicycle_step(z, steering - eps, acceleration, DT)
        ) / (2 * eps)
        fd_accel = (
            bicycle_step(z, steering, acceleration + eps, DT)
            - bicycle_step(z, steering, acceleration - eps, DT)
        ) / (2 * eps)
        np.testing.assert_allclose(jac_u[k][:, 0], fd_steer, atol=1e-7)
        np.testing.assert_allclose(jac_u[k][:, 1], fd_accel, atol=1e-7)


def test_condensed_sensitivities_predict_small_input_changes():
    state = np.array([0.0, 0.5, 0.03, 25.0])
    inputs = np.array([[0.01, 0.0], [0.02, -1.0], [0.0, 1.0]])
    states, jac_z, jac_u = linearised_rollout(state, inputs, DT)
    sens = condense(jac_z, jac_u)
    delta = 1e-5 * np.array([1.0, -2.0, 0.5, 3.0, -1.0, 2.0])
    perturbed, _, _ = linearised_rollout(state, inputs + delta.reshape(3, 2), DT)
    np.testing.assert_allclose(perturbed - states, sens @ delta, atol=1e-9)
    # u_k does not act before step k+1
    assert np.all(sens[0, :, 2:] == 0.0) and np.all(sens[1, :, 4:] == 0.0)


def test_obstacle_prediction_matches_the_double_integrator_with_stop():
    obstacles = np.array(
        [[10.0, 0.0, 20.0, 0.0], [5.0, 3.8, 1.0, -4.0], [0.0, 0.0, 0.0, 2.0], [0.0, 3.8, 0.0, -3.0]]
    )
    times = np.array([0.1, 0.2, 0.3, 2.0])
    predicted = predict_obstacles(obstacles, times)
    for k, t in enumerate(times):
        x, _ = advance_longitudinal(obstacles[:, 0], obstacles[:, 2], obstacles[:, 3], t)
        np.testing.assert_allclose(predicted[:, k], x, atol=1e-12)
    assert predicted[1, -1] == pytest.approx(5.0 + 1.0**2 / 8.0)  # stopped after 0.25 s


# -- tracking ------------------------------------------------------------------------------------


def test_qlc_tracking_at_constant_speed():
    controller = MPCController()
    log = closed_loop(controller, qlc, constant_speed, duration=4.0)
    lat, speed = log["state"][:, 1], log["state"][:, 3]
    assert lateral_rms(log) < 0.15
    assert lat.max() - LANE_WIDTH < 0.2
    assert abs(lat[-1] - LANE_WIDTH) < 0.05
    assert np.max(np.abs(speed - SPEED)) < 0.5
    assert controller.fallback_count == 0 and controller.last_status == "solved"
    assert controller.solve_count == len(lat)
    assert np.all(np.abs(log["input"][:, 0]) <= MPC_DEFAULTS["max_steering"])
    assert np.all(np.abs(log["input"][:, 1]) <= 0.5)  # no speed change asked for


def test_qlc_tracking_while_braking():
    log = closed_loop(MPCController(), qlc, braking_speed, duration=4.0)
    lat, speed = log["state"][:, 1], log["state"][:, 3]
    assert lateral_rms(log) < 0.15
    assert lat.max() - LANE_WIDTH < 0.2
    assert np.max(np.abs(speed - log["ref_speed"])) < 0.5
    assert speed[-1] == pytest.approx(SPEED - 4.0 * 4.0, abs=0.5)
    assert np.all(log["input"][5:, 1] < -3.0)  # the acceleration follows the ramp


def test_return_started_mid_lane_change():
    interrupt = 0.8
    lat_now = float(QLC.lat(interrupt))
    duration = manoeuvre_duration(lat_now, 0.0, LANE_WIDTH, T_QLC)
    back = LateralManoeuvre(lat_now, 0.0, interrupt, duration)

    def lateral(t: float) -> LateralManoeuvre:
        return QLC if t < interrupt - 1e-9 else back

    log = closed_loop(MPCController(), lateral, constant_speed, duration=interrupt + duration + 1.5)
    lat = log["state"][:, 1]
    assert 0.3 < lat.max() < LANE_WIDTH / 2  # it really was mid-lane-change, and turned back
    assert abs(lat[-1]) < 0.2
    assert lat.min() > -0.2


def test_inputs_respect_their_bounds_when_saturated():
    config = MPC_DEFAULTS
    controller = MPCController()
    hold_right = LateralManoeuvre(0.0, 0.0, 0.0, 0.0)
    # far left of the reference at low speed, and far too slow: steering and acceleration saturate
    log = closed_loop(
        controller, lambda t: hold_right, lambda ts: np.full_like(ts, 15.0), 3.0, (0, 3.0, 0.0, 5.0)
    )
    steering, acceleration = log["input"][:, 0], log["input"][:, 1]
    assert np.all(np.abs(steering) <= config["max_steering"])
    assert np.abs(steering).max() == pytest.approx(config["max_steering"])
    assert np.all(acceleration <= config["max_acceleration"])
    assert acceleration.max() == pytest.approx(config["max_acceleration"])
    # far too fast: full braking, never beyond the bound
    controller.reset()
    log = closed_loop(
        controller, lambda t: hold_right, lambda ts: np.full_like(ts, 5.0), 1.0, (0, 0.0, 0.0, 25.0)
    )
    acceleration = log["input"][:, 1]
    assert np.all(acceleration >= config["min_acceleration"])
    assert acceleration.min() == pytest.approx(config["min_acceleration"])


def test_steering_keeps_lateral_acceleration_admissible_at_speed():
    bound = steering_bound(SPEED, MPC_DEFAULTS["max_steering"], 8.0)
    beta = math.atan(0.5 * math.tan(bound))
    assert SPEED**2 * math.sin(beta) / 2.5 == pytest.approx(8.0)
    assert steering_bound(3.0, 0.5, 8.0) == 0.5
    controller = MPCController()
    hold_right = LateralManoeuvre(0.0, 0.0, 0.0, 0.0)
    log = closed_loop(controller, lambda t: hold_right, constant_speed, 1.0, (0, 2.0, 0.0, SPEED))
    states = np.vstack([[0, 2.0, 0.0, SPEED], log["state"][:-1]])
    limits = [steering_bound(v, 0.5, 8.0) for v in states[:, 3]]
    assert np.all(np.abs(log["input"][:, 0]) <= np.array(limits) + 1e-12)
    assert np.any(np.isclose(np.abs(log["input"][:, 0]), limits, rtol=1e-6))  # it does bind


# -- safety ellipses -----------------------------------------------------------------------------


def first_input(obstacles: np.ndarray, state=(0.0, 0.0, 0.0, SPEED)) -> tuple[float, float]:
    controller = MPCController()
    return controller.control(
        np.array(state), np.zeros(3), np.zeros(3), np.full(3, SPEED), obstacles
    ), controller


def test_stopped_obstacle_ahead_makes_the_controller_brake():
    (_, free_accel), _ = first_input(NO_OBSTACLES)
    # 14.3 m ahead (centres): at constant speed the third predicted position, 7.5 m, is inside
    # the ellipse (A = 7 m); x_3 = 7.5 m + 0.03 s² a keeps out of it for a <= -6.7 m/s²
    (_, near_accel), controller = first_input(np.array([[14.3, 0.0, 0.0, 0.0]]))
    (_, far_accel), _ = first_input(np.array([[40.0, 0.0, 0.0, 0.0]]))
    assert abs(free_accel) < 0.05
    assert near_accel < -5.0
    assert far_accel == pytest.approx(free_accel, abs=1e-3)
    # the plan keeps the predicted ego outside the ellipse, up to a small slack
    x = controller.last_prediction[:, 0]
    assert x[-1] == pytest.approx(14.3 - 7.0, abs=0.02)
    assert controller.last_slack < 0.02


def test_stopped_obstacle_ahead_is_not_entered_when_approaching_slowly():
    """At 3 m/s, braking fits in the 0.3 s horizon: the ego stops at the ellipse, not at 15 m."""
    controller = MPCController()
    hold = LateralManoeuvre(0.0, 0.0, 0.0, 0.0)
    obstacle = np.array([[20.0, 0.0, 0.0, 0.0]])
    log = closed_loop(
        controller, lambda t: hold, lambda ts: np.full_like(ts, 3.0), 5.0, (0, 0, 0, 3.0), obstacle
    )
    x = log["state"][:, 0]
    assert 12.5 < x.max() < 20.0 - 7.0 + 0.1
    assert log["state"][-1, 3] < 0.1


def test_vehicle_in_adjacent_lane_does_not_bind():
    steer_free, accel_free = first_input(NO_OBSTACLES)[0]
    alongside = np.array([[0.0, LANE_WIDTH, SPEED, 0.0], [8.0, LANE_WIDTH, 20.0, 0.0]])
    steer, accel = first_input(alongside)[0]
    assert steer == pytest.approx(steer_free, abs=1e-5)
    assert accel == pytest.approx(accel_free, abs=1e-4)


def test_vehicle_alongside_in_target_lane_holds_the_lane_change_back():
    alongside = np.array([[0.0, LANE_WIDTH, SPEED, 0.0]])
    free = closed_loop(MPCController(), qlc, constant_speed, 1.5)
    blocked = closed_loop(MPCController(), qlc, constant_speed, 1.5, obstacles=alongside)
    # lat must stay below 3.8 - B = 0.8 m while the vehicle is alongside (up to the slack)
    assert free["state"][:, 1].max() > 1.5
    assert blocked["state"][:, 1].max() < LANE_WIDTH - MPC_DEFAULTS["ellipse_lateral"] + 0.05


def test_only_the_nearest_obstacles_are_kept():
    controller = MPCController({"max_obstacles": 2, "ellipse_range": 30.0})
    obstacles = np.array(
        [
            [25.0, 0.0, 0, 0],
            [-5.0, 3.8, 0, 0],
            [12.0, 0.0, 0, 0],
            [-40.0, 0.0, 0, 0],
            [3.0, 3.8, 0, 0],
        ]
    )
    kept = controller._select_obstacles(0.0, obstacles)
    np.testing.assert_array_equal(kept[:, 0], [-5.0, 3.0])
    assert len(controller._select_obstacles(0.0, obstacles[[0, 3]])) == 1


# -- robustness, configuration, determinism ------------------------------------------------------


def test_failed_solve_falls_back_to_a_sensible_input():
    controller = MPCController({"solver_max_iter": 1, "solver_accept_residual": 1e-12})
    state = np.array([0.0, 1.0, 0.0, SPEED])
    steering, acceleration = controller.control(
        state, np.zeros(3), np.zeros(3), np.full(3, SPEED - 2.0), NO_OBSTACLES
    )
    assert controller.last_status == "maximum iterations reached"
    assert controller.fallback_count == 1
    assert -MPC_DEFAULTS["max_steering"] <= steering < 0.0  # back towards the reference lat
    assert MPC_DEFAULTS["min_acceleration"] <= acceleration < 0.0  # towards the slower reference
    plan = controller.last_plan.copy()
    second = controller.control(
        bicycle_step(state, steering, acceleration, DT),
        np.zeros(3),
        np.zeros(3),
        np.full(3, SPEED - 2.0),
        NO_OBSTACLES,
    )
    assert controller.fallback_count == 2
    assert second == (plan[1, 0], plan[1, 1])  # the previous plan, shifted


def test_iterate_at_the_iteration_cap_is_applied_if_its_residual_is_small():
    controller = MPCController({"solver_max_iter": 5, "solver_accept_residual": 1.0})
    state = np.array([0.0, 1.0, 0.0, SPEED])
    obstacle = np.array([[14.3, 0.0, 0.0, 0.0]])
    steering, acceleration = controller.control(state, np.zeros(3), np.zeros(3), np.full(3, SPEED), obstacle)
    assert controller.last_status == "maximum iterations reached"
    assert controller.approximate_count == 1 and controller.fallback_count == 0
    assert steering < 0.0 and acceleration < -1.0  # the direction of the converged solution
    assert abs(steering) <= MPC_DEFAULTS["max_steering"]
    assert acceleration >= MPC_DEFAULTS["min_acceleration"]


@pytest.mark.parametrize(
    ("config", "key"),
    [
        ({"horizons": 3}, "mpc.horizons"),
        ({"horizon": -1}, "mpc.horizon"),
        ({"horizon": 0}, "mpc.horizon"),
        ({"horizon": 2.5}, "mpc.horizon"),
        ({"dt": 0.0}, "mpc.dt"),
        ({"dt": -0.1}, "mpc.dt"),
        ({"max_steering": 2.0}, "mpc.max_steering"),
        ({"min_acceleration": 1.0}, "mpc.min_acceleration"),
        ({"weight_lat": -1.0}, "mpc.weight_lat"),
        ({"slack_weight": True}, "mpc.slack_weight"),
        ({"ellipse_lateral": float("nan")}, "mpc.ellipse_lateral"),
    ],
)
def test_bad_config_names_the_key(config, key):
    with pytest.raises(ValueError, match=key.replace(".", r"\.")):
        MPCController(config)


def test_config_merges_into_the_defaults():
    controller = MPCController({"horizon": 5, "dt": 0.05})
    assert controller.config["horizon"] == 5 and controller.config["dt"] == 0.05
    assert controller.config["weight_lat"] == MPC_DEFAULTS["weight_lat"]
    assert isinstance(controller.config["horizon"], int)
    times = 0.05 * np.arange(1, 6)
    u = controller.control(
        np.array([0, 0, 0, SPEED]),
        QLC.lat(times),
        QLC.lat_rate(times),
        np.full(5, SPEED),
        NO_OBSTACLES,
    )
    assert controller.last_plan.shape == (5, 2) and u[0] > 0.0


def run_sequence(controller: MPCController) -> list[tuple[float, float]]:
    obstacles = np.array([[30.0, 0.0, 10.0, 0.0], [-10.0, LANE_WIDTH, 28.0, 1.0]])
    log = closed_loop(controller, qlc, braking_speed, 2.0, obstacles=obstacles)
    return [tuple(u) for u in log["input"]]


def test_same_inputs_give_bit_identical_outputs():
    first = run_sequence(MPCController())
    assert first == run_sequence(MPCController())
    controller = MPCController()
    run_sequence(controller)
    controller.reset()
    assert run_sequence(controller) == first


def test_obstacles_of_the_wrong_shape_are_refused():
    controller = MPCController()
    with pytest.raises(ValueError, match="obstacles"):
        controller.control(
            np.array([0, 0, 0, SPEED]), np.zeros(3), np.zeros(3), np.full(3, SPEED), np.ones((2, 3))
        )
