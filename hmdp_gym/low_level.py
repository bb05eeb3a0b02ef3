"""The env's low level: one simulation step of T_l (0.1 s) of the ego and the traffic.

:class:`LowLevel` is the part of :class:`~hmdp_gym.lane_change_env.LaneChangeEnv` that moves the
world: the ego executes its mode (the MPC path planner, the ideal execution, or the post-goal
window's IDM), with the emergency braking of :mod:`hmdp_gym.braking`; then the traffic moves, and
the metrics and the collision test look at the result. The env's step calls it 4 times per
decision (and for the post-goal window). It reads and writes the env's state: ``ego_state``
``[x, lat, heading, speed]``, ``ego_acceleration``, ``ref_speed``, ``mode``, ``reference``,
``traffic``, ``controller``, ``follower``, ``metrics``, ``time``, ``crashed``.

Scalar arithmetic is done on floats with numpy's rules (:mod:`hmdp_gym.numpy_rules`) and the
elementary functions of :mod:`hmdp_gym.elementary`, so every step is the same on every machine
(``tests/hmdp_gym/test_env_golden.py``).
"""

from __future__ import annotations

import numpy as np

from hmdp_gym import elementary
from hmdp_gym.after_goal import EgoFollower, window_steps
from hmdp_gym.bicycle import bicycle_step
from hmdp_gym.braking import braking_acceleration, emergency_acceleration
from hmdp_gym.collision import at_fault
from hmdp_gym.constants import MAX_SPEED, VEHICLE_LENGTH
from hmdp_gym.hmdp import Mode
from hmdp_gym.longitudinal import longitudinal_step
from hmdp_gym.metrics import collision_phase, lanes_overlapped
from hmdp_gym.numpy_rules import maximum, minimum
from hmdp_gym.surroundings import Surroundings


class LowLevel:
    """Mixin of the env: the T_l step, the post-goal window and what they share (:meth:`_view`)."""

    def _low_level_step(self) -> None:
        dt, cfg = self.dt, self.config
        t1 = self.time + dt
        # Simultaneous update, as highway-env's Road.act() then Road.step(): the traffic reacts to
        # the ego's state at t (position, speed and the lanes its body overlaps), not to its next one.
        ego_x, ego_lat, _, ego_speed = self.ego_state.tolist()
        overlapped = lanes_overlapped(ego_lat, cfg["lane_width"], cfg["vehicle_width"])
        if self.follower is not None:
            self._follower_step(t1)
        elif self.controller is None:
            self._ideal_step(t1)
        else:
            self._mpc_step(t1)
        self.traffic.step(dt, ego=(ego_x, ego_speed, overlapped))
        self._surroundings = None
        self.traffic.mark_same_lane_collisions()
        self.time = t1
        self.reference.update(t1)
        view = self._view()
        self.metrics.update_low_level(
            t1, self.ego_state, self.ego_acceleration, view.table, view.lane, view.length
        )
        if cfg["record_low_level"]:
            self._trace.append(self._low_level_record())
        hit = view.first_hit(self.ego_state, cfg["vehicle_width"])
        if hit is not None:
            self.crashed = True
            self._last_hit = hit
            self.metrics.record_collision(
                self._at_fault(hit), self.time, self.traffic.names[hit], self._phase()
            )
        if self._low_level_callback is not None:
            self._low_level_callback(self)
        if self.render_mode == "human":  # a frame per T_l, shown in real time
            self.render()

    def _post_goal_window(self) -> None:
        """after_goal="idm": ``after_goal_duration`` more seconds with the ego on IDM in its lane,
        ended early by a collision or where a recorded scenario's recording ends (README, The environment)."""
        cfg = self.config
        self.follower = EgoFollower(
            lane=self.reference.lane,
            desired_speed=float(self.ego_state[3]),
            brake_limit=-float(cfg["mpc"]["min_acceleration"]),
            length=VEHICLE_LENGTH,
        )
        self.metrics.start_window()
        duration = min(cfg["after_goal_duration"], self._window_end - self.time)
        for _ in range(window_steps(duration, self.dt)):
            self._low_level_step()
            if self.crashed:
                break

    def _follower_step(self, t1: float) -> None:
        """A step of the post-goal window: the IDM's acceleration (with the low level's emergency
        brake); the MPC low level goes on keeping the lane centre (a lane change that lags its
        reference still completes)."""
        view = self._view()
        acc = self.follower.acceleration(
            float(self.ego_state[0]),
            float(self.ego_state[3]),
            view.table[:, 0].tolist(),
            view.table[:, 2].tolist(),
            view.lane.tolist(),
            view.length.tolist(),
        )
        acc = self._commanded_acceleration(acc)
        if self.controller is None:
            self.ego_state, self.ego_acceleration = self.follower.step(self.ego_state, acc, self.dt)
        else:
            self._mpc_step(t1, acc)

    def _phase(self) -> str:
        """The ego's phase now, as :func:`hmdp_gym.metrics.collision_phase` defines it."""
        changing = self.mode in (Mode.QLC, Mode.RETURN) and not self.reference.lateral_complete(self.time)
        cfg = self.config
        return collision_phase(
            self.goal_reached, changing, float(self.ego_state[1]), cfg["lane_width"], cfg["vehicle_width"]
        )

    def _commanded_acceleration(self, acceleration: float | None = None) -> float:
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
        ego_x, ego_lat, _, speed = self.ego_state.tolist()
        near, limit = self._view(), cfg["emergency_deceleration"]
        if self.mode == Mode.BRAKING and self.follower is None:
            lane = self.reference.lane
            gap, leader_speed = near.leader(ego_x, lane == 0, lane == 1)
            acceleration = braking_acceleration(speed, gap, leader_speed, cfg["de"], limit)
        right, left = lanes_overlapped(ego_lat, cfg["lane_width"], cfg["vehicle_width"])
        gap, leader_speed = near.leader(ego_x, right, left)
        return emergency_acceleration(acceleration, speed, gap, leader_speed, self.dt, limit)

    def _ideal_step(self, t1: float) -> None:
        x, _, _, v = self.ego_state.tolist()
        x1, v1, acc = longitudinal_step(x, v, self._commanded_acceleration(), self.dt)
        self.ego_acceleration = acc
        lat = self.reference.lat(t1)
        heading = elementary.atan2(float(self.reference.lat_rate(t1)), max(v1, 1e-6))
        self.ego_state = np.array([x1, lat, heading, v1])

    def _mpc_step(self, t1: float, acc: float | None = None) -> None:
        """A step of the MPC low level tracking the reference at ``acc`` [m/s²] (default: the mode's)."""
        horizon, dt = self.controller.horizon, self.dt
        acc = self._commanded_acceleration() if acc is None else acc
        step = acc * dt
        ref_speed = np.array(
            [minimum(maximum(self.ref_speed + step * k, 0.0), MAX_SPEED) for k in range(1, horizon + 1)]
        )
        ref_lat, ref_lat_rate = self.reference.profile(t1, dt, horizon)
        steering, acceleration = self.controller.control(
            self.ego_state, ref_lat, ref_lat_rate, ref_speed, self._mpc_obstacles()
        )
        x, lat, heading, speed = self.ego_state.tolist()
        self.ego_state = np.array(bicycle_step(x, lat, heading, speed, steering, acceleration, dt))
        self.ego_acceleration = (self.ego_state[3] - speed) / dt
        self.ref_speed = float(ref_speed[0])

    def _mpc_obstacles(self) -> np.ndarray:
        """What the MPC keeps clear of: all vehicles but those behind in the lane the ego holds.

        A follower in the ego's own lane is left to its driver (as the planner's C3 and the
        ``collision_at_fault`` rule do); otherwise it would push the ego forward or sideways.
        """
        view = self._view()
        if self.reference.manoeuvre is not None and not self.reference.lateral_complete(self.time):
            return view.table
        return view.without_followers(self.reference.lane, float(self.ego_state[0]))

    def _view(self) -> Surroundings:
        """The vehicles present now, built once per low-level step (MPC, metrics, observation, ...)."""
        if self._surroundings is None:
            self._surroundings = Surroundings(self.traffic, self._lane_lat)
        return self._surroundings

    def _at_fault(self, index: int) -> bool:
        """The ego is not at fault when rear-ended while its body lies wholly in the hitter's lane, nor
        when the hitter entered its lane in this very step (a recorded lane change into the ego)."""
        traffic = self.traffic
        entered = traffic.enter[index]
        if entered > 0.0 and entered > self.time - self.dt + 1e-9:
            return False
        ego_x, ego_lat = float(self.ego_state[0]), float(self.ego_state[1])
        return at_fault(
            ego_x,
            ego_lat,
            float(traffic.x[index]),
            float(self._lane_lat[index]),
            self.config["lane_width"],
            self.config["vehicle_width"],
        )

    def _low_level_record(self) -> dict:
        """One T_l step for plots: time [s], whether the post-goal window runs, ego state and every
        present vehicle's x [m], speed [m/s] and lane."""
        x, lat, heading, speed = (float(v) for v in self.ego_state)
        return {
            "time": round(self.time, 10),
            "after_goal": self.follower is not None,
            "ego": {
                "x": x,
                "y": lat,
                "heading": heading,
                "speed": speed,
                "acceleration": float(self.ego_acceleration),
            },
            "vehicles": self._view().record(),
        }
