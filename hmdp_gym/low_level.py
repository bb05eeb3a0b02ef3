"""The ego and its low level: the automated car executing its mode for one step of T_l (0.1 s).

:class:`Ego` holds the ego's state and its mode's reference, and executes the mode with the
low level the config names: the MPC path planner, the ideal execution, or in the post-goal window
the IDM car-follower (:mod:`hmdp_gym.after_goal`); every one of them with the emergency braking of
:mod:`hmdp_gym.braking`. The :class:`~hmdp_gym.world.World` steps it, then the traffic.

Scalar arithmetic is done on floats with numpy's rules (:mod:`hmdp_gym.numpy_rules`) and the
elementary functions of :mod:`hmdp_gym.elementary`, so every step is the same on every machine
(``tests/hmdp_gym/test_env_golden.py``).
"""

from __future__ import annotations

import numpy as np

from hmdp_gym import elementary
from hmdp_gym.after_goal import EgoFollower
from hmdp_gym.bicycle import bicycle_step
from hmdp_gym.braking import braking_acceleration, emergency_acceleration
from hmdp_gym.constants import MAX_SPEED, VEHICLE_LENGTH
from hmdp_gym.ego import ModeReference
from hmdp_gym.hmdp import Mode
from hmdp_gym.longitudinal import longitudinal_step
from hmdp_gym.metrics import lanes_overlapped
from hmdp_gym.mpc import MPCController
from hmdp_gym.numpy_rules import maximum, minimum
from hmdp_gym.scenarios.schema import Scenario
from hmdp_gym.surroundings import Surroundings


class Ego:
    """The automated car: its state, its mode and the mode's reference, and the low level.

    :param scenario: where the ego starts (right lane, Cruise)
    :param config: the env's validated config
    :param controller: the MPC low level (reset), or None for the ideal execution

    State, updated by :meth:`step`: ``state`` ``[x [m], lat [m], heading [rad], speed [m/s]]``,
    ``acceleration`` of the last step [m/s²], ``mode``, ``reference`` (the lateral path and the
    mode's acceleration), ``follower`` (the post-goal window's driver, or None).
    """

    def __init__(self, scenario: Scenario, config: dict, controller: MPCController | None) -> None:
        self.config = config
        self.dt = 1.0 / config["simulation_frequency"]  # T_l [s]
        self.reference = ModeReference(config["lane_width"], config["t_qlc"], config["de"], config["ac"])
        self.mode = Mode.CRUISE
        self.state = np.array([scenario.ego_x, 0.0, 0.0, scenario.ego_speed])
        self.acceleration = 0.0
        self.ref_speed = scenario.ego_speed  # the MPC's speed reference at the last step [m/s]
        self.controller = controller
        self.follower: EgoFollower | None = None

    def switch(self, mode: Mode, time: float) -> None:
        """Execute ``mode`` from ``time`` [s] on: its reference starts there, from the speed now."""
        self.reference.start(mode, time)
        self.ref_speed = float(self.state[3])
        self.mode = mode

    def hand_over(self) -> None:
        """The post-goal window begins: the ego follows the IDM in the lane its reference holds,
        towards its speed now, braking at most at the MPC's lower acceleration bound."""
        self.follower = EgoFollower(
            lane=self.reference.lane,
            desired_speed=float(self.state[3]),
            brake_limit=-float(self.config["mpc"]["min_acceleration"]),
            length=VEHICLE_LENGTH,
        )

    def step(self, time: float, t1: float, near: Surroundings) -> None:
        """One low-level step from ``time`` to ``t1`` [s] among the vehicles ``near`` at ``time``."""
        if self.follower is not None:
            self._follower_step(time, t1, near)
        elif self.controller is None:
            self._ideal_step(t1, near)
        else:
            self._mpc_step(time, t1, near)

    def _follower_step(self, time: float, t1: float, near: Surroundings) -> None:
        """A step of the post-goal window: the IDM's acceleration (with the low level's emergency
        brake); the MPC low level goes on keeping the lane centre (a lane change that lags its
        reference still completes)."""
        acc = self.follower.acceleration(
            float(self.state[0]),
            float(self.state[3]),
            near.lane_table[:, 0].tolist(),
            near.lane_table[:, 2].tolist(),
            near.lane.tolist(),
            near.lane_length.tolist(),
        )
        acc = self._commanded_acceleration(near, acc)
        if self.controller is None:
            self.state, self.acceleration = self.follower.step(self.state, acc, self.dt)
        else:
            self._mpc_step(time, t1, near, acc)

    def _commanded_acceleration(self, near: Surroundings, acceleration: float | None = None) -> float:
        """The longitudinal acceleration the low level applies this step [m/s²] (:mod:`hmdp_gym.braking`).

        ``acceleration`` is what the ego's driver asks for (default: the mode's; in the post-goal
        window, the IDM's). With ``emergency_braking`` (default), Braking's is de or harder when the
        vehicle ahead in its lane needs it, and whatever is asked, the low level brakes at the limit
        when the vehicle ahead in a lane the ego's body overlaps leaves no later chance; without
        it, what is asked exactly (the paper's model: de, 0 or ac).
        """
        cfg = self.config
        if acceleration is None:
            acceleration = self.reference.acceleration
        if not cfg["emergency_braking"]:
            return acceleration
        ego_x, ego_lat, _, speed = self.state.tolist()
        limit = cfg["emergency_deceleration"]
        if self.mode == Mode.BRAKING and self.follower is None:
            lane = self.reference.lane
            gap, leader_speed = near.leader(ego_x, lane == 0, lane == 1)
            acceleration = braking_acceleration(speed, gap, leader_speed, cfg["de"], limit)
        right, left = lanes_overlapped(ego_lat, cfg["lane_width"], cfg["vehicle_width"])
        gap, leader_speed = near.leader(ego_x, right, left)
        return emergency_acceleration(acceleration, speed, gap, leader_speed, self.dt, limit)

    def _ideal_step(self, t1: float, near: Surroundings) -> None:
        x, _, _, v = self.state.tolist()
        x1, v1, acc = longitudinal_step(x, v, self._commanded_acceleration(near), self.dt)
        self.acceleration = acc
        lat = self.reference.lat(t1)
        heading = elementary.atan2(float(self.reference.lat_rate(t1)), max(v1, 1e-6))
        self.state = np.array([x1, lat, heading, v1])

    def _mpc_step(self, time: float, t1: float, near: Surroundings, acc: float | None = None) -> None:
        """A step of the MPC low level tracking the reference at ``acc`` [m/s²] (default: the mode's)."""
        horizon, dt = self.controller.horizon, self.dt
        acc = self._commanded_acceleration(near) if acc is None else acc
        step = acc * dt
        ref_speed = np.array(
            [minimum(maximum(self.ref_speed + step * k, 0.0), MAX_SPEED) for k in range(1, horizon + 1)]
        )
        ref_lat, ref_lat_rate = self.reference.profile(t1, dt, horizon)
        steering, acceleration = self.controller.control(
            self.state, ref_lat, ref_lat_rate, ref_speed, self._mpc_obstacles(time, near)
        )
        x, lat, heading, speed = self.state.tolist()
        self.state = np.array(bicycle_step(x, lat, heading, speed, steering, acceleration, dt))
        self.acceleration = (self.state[3] - speed) / dt
        self.ref_speed = float(ref_speed[0])

    def _mpc_obstacles(self, time: float, near: Surroundings) -> np.ndarray:
        """What the MPC keeps clear of: all vehicles but those behind in the lane the ego holds.

        A follower in the ego's own lane is left to its driver (as the planner's C3 and the
        ``collision_at_fault`` rule do); otherwise it would push the ego forward or sideways.
        """
        if self.reference.manoeuvre is not None and not self.reference.lateral_complete(time):
            return near.table
        return near.without_followers(self.reference.lane, float(self.state[0]))
