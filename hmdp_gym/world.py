"""The simulated world of one episode: the ego and its low level, the traffic, the metrics, the clock.

:class:`World` is what the env owns and steps: :meth:`World.step` advances everything by one
low-level step T_l (0.1 s), as highway-env's ``Road.act()`` then ``Road.step()``; the env calls it
4 times per decision, and the post-goal window (:meth:`World.post_goal_window`) calls it on its
own. After every step the world calls its :attr:`World.observer`, if any. The env reads the world
to build its observation, ``info`` and frames; agents never see it.
"""

from __future__ import annotations

import math
from collections.abc import Callable

from hmdp_gym.after_goal import window_steps
from hmdp_gym.collision import at_fault
from hmdp_gym.constants import VEHICLE_LENGTH
from hmdp_gym.hmdp import Mode
from hmdp_gym.low_level import Ego
from hmdp_gym.metrics import EpisodeMetrics, collision_phase
from hmdp_gym.mpc import MPCController
from hmdp_gym.scenarios.schema import Scenario
from hmdp_gym.snapshot import Snapshot, role_vehicles
from hmdp_gym.surroundings import Surroundings
from hmdp_gym.traffic import EgoPose, Traffic


class World:
    """The ego and the traffic of a scenario, at :attr:`time`, with the episode's metrics.

    :param scenario: the validated scenario
    :param config: the env's validated config
    :param controller: the MPC low level (reset), or None for the ideal execution

    Public state, read-only outside the world: ``time`` [s], ``ego`` (:class:`~hmdp_gym.low_level.Ego`),
    ``traffic`` (:class:`~hmdp_gym.traffic.Traffic`), ``metrics``
    (:class:`~hmdp_gym.metrics.EpisodeMetrics`), ``crashed`` (the ego has collided),
    ``goal_reached``; ``observer`` is called with the world after every step.
    """

    def __init__(self, scenario: Scenario, config: dict, controller: MPCController | None) -> None:
        self.config = config
        self.dt = 1.0 / config["simulation_frequency"]  # T_l [s]
        self.time = 0.0
        self.ego = Ego(scenario, config, controller)
        self.traffic = Traffic(scenario, config["replay"], config["lane_width"], config["vehicle_width"])
        self.origin_lane, self.direction = scenario.ego_lane, scenario.direction
        """The ego's original lane (road number) and the side of its target lane (+1 left, -1 right)."""
        self._origin_y = scenario.ego_lane * config["lane_width"]  # [m]
        self.metrics = EpisodeMetrics(config["lane_width"], VEHICLE_LENGTH, config["vehicle_width"], self.dt)
        self.crashed = False
        self.goal_reached = False
        self.observer: Callable[[World], None] | None = None
        self._surroundings: Surroundings | None = None
        self._last_hit: int | None = None  # traffic index of the ego's collision partner
        self._window_end = scenario.duration if scenario.recorded else math.inf  # [s]

    def step(self) -> None:
        """One low-level step T_l: the ego executes its mode, the traffic moves (both from the state
        at t), then the metrics and the collision test read the state at t + T_l."""
        cfg = self.config
        t1 = self.time + self.dt
        pose = self.ego_pose()
        self.ego.step(self.time, t1, self.surroundings())
        self.traffic.step(self.dt, ego=pose)
        self._surroundings = None
        self.traffic.mark_same_lane_collisions()
        self.time = t1
        self.ego.reference.update(t1)
        near = self.surroundings()
        self.metrics.update_low_level(
            t1, self.ego.state, self.ego.acceleration, near.lane_table, near.lane, near.lane_length
        )
        hit = near.first_hit(self.ego.state, cfg["vehicle_width"])
        if hit is not None:
            self.crashed = True
            self._last_hit = hit
            self.metrics.record_collision(
                self._at_fault(hit), self.time, self.traffic.names[hit], self._phase()
            )
        if self.observer is not None:
            self.observer(self)

    def reach_goal(self) -> None:
        """The ego is at the goal now: the metrics record the time."""
        self.goal_reached = True
        self.metrics.record_goal(self.time)

    def post_goal_window(self) -> None:
        """``after_goal_duration`` more seconds with the ego on its IDM car-follower, ended early by
        a collision or where a recorded scenario's recording ends."""
        self.ego.hand_over()
        self.metrics.start_window()
        duration = min(self.config["after_goal_duration"], self._window_end - self.time)
        for _ in range(window_steps(duration, self.dt)):
            self.step()
            if self.crashed:
                break

    def surroundings(self) -> Surroundings:
        """The vehicles present now in the ego's lane-change frame, built once per step (the MPC,
        metrics, observation, ...)."""
        if self._surroundings is None:
            self._surroundings = Surroundings(self.traffic, self._origin_y, self.direction)
        return self._surroundings

    def road_lateral(self, lat: float) -> float:
        """A lateral position of the ego's lane-change frame in road coordinates [m]."""
        return self._origin_y + self.direction * lat

    def ego_pose(self) -> EgoPose:
        """The ego as the traffic sees it, in road coordinates: a lane change in progress heads for
        the target lane (a QLC) or back to the original one (a Return)."""
        ego = self.ego
        x, lat, _, speed = ego.state.tolist()
        changing = ego.mode in (Mode.QLC, Mode.RETURN) and not ego.reference.lateral_complete(self.time)
        target = -1
        if changing:
            target = self.origin_lane + (self.direction if ego.mode == Mode.QLC else 0)
        return EgoPose(x, self.road_lateral(lat), speed, target)

    def snapshot(self) -> Snapshot:
        """This instant as a frame shows it, in road coordinates (a copy: later steps do not change it)."""
        traffic, active, cfg = self.traffic, self.traffic.active, self.config
        crashed = traffic.crashed.copy()
        if self.crashed and self._last_hit is not None:
            crashed[self._last_hit] = True
        x, lat, heading, speed = (float(v) for v in self.ego.state)
        near = self.surroundings()
        return Snapshot(
            time=self.time,
            mode=self.ego.mode.label,
            ego=(x, self.road_lateral(lat), self.direction * heading, speed),
            ego_crashed=self.crashed,
            goal_reached=self.goal_reached,
            after_goal=self.ego.follower is not None,
            names=tuple(traffic.names[i] for i in active.tolist()),
            x=traffic.x[active],
            y=traffic.y[active],
            heading=traffic.heading[active],
            lane=traffic.lane[active],
            speed=traffic.speed[active],
            length=traffic.length[active],
            width=traffic.width[active],
            crashed=crashed[active],
            gaps=near.gaps(x),
            roles=role_vehicles(near.table[:, 0], near.table[:, 1], 0.5 * near.width, cfg["lane_width"], x),
            lanes_count=traffic.road.lanes,
            origin_lane=self.origin_lane,
            target_lane=self.origin_lane + self.direction,
            lane_width=cfg["lane_width"],
            vehicle_width=cfg["vehicle_width"],
        )

    def record(self) -> dict:
        """This step for plots: time [s], whether the post-goal window runs, the ego's state (``y`` in
        road coordinates, ``lat`` in its lane-change frame) and every present vehicle's x, y [m],
        speed [m/s] and lane (:meth:`~hmdp_gym.surroundings.Surroundings.record`)."""
        x, lat, heading, speed = (float(v) for v in self.ego.state)
        return {
            "time": round(self.time, 10),
            "after_goal": self.ego.follower is not None,
            "ego": {
                "x": x,
                "y": self.road_lateral(lat),
                "lat": lat,
                "heading": heading,
                "speed": speed,
                "acceleration": float(self.ego.acceleration),
            },
            "vehicles": self.surroundings().record(),
        }

    def _phase(self) -> str:
        """The ego's phase now, as :func:`hmdp_gym.metrics.collision_phase` defines it."""
        ego, cfg = self.ego, self.config
        changing = ego.mode in (Mode.QLC, Mode.RETURN) and not ego.reference.lateral_complete(self.time)
        return collision_phase(
            self.goal_reached, changing, float(ego.state[1]), cfg["lane_width"], cfg["vehicle_width"]
        )

    def _at_fault(self, index: int) -> bool:
        """The ego is not at fault when rear-ended while its body lies wholly in the hitter's lane,
        when the hitter entered the road into it in this very step (a recorded vehicle), nor when
        the hitter was changing lanes while the ego was not (nuPlan's rule for a cut-in)."""
        traffic = self.traffic
        entered = traffic.enter[index]
        if entered > 0.0 and entered > self.time - self.dt + 1e-9:
            return False
        ego = self.ego
        ego_changing = ego.mode in (Mode.QLC, Mode.RETURN) and not ego.reference.lateral_complete(self.time)
        if traffic.changing[index] and not ego_changing:
            return False
        lane_y = traffic.lane[index] * self.config["lane_width"]  # the centre of the hitter's lane
        return at_fault(
            float(ego.state[0]),
            float(ego.state[1]),
            float(traffic.x[index]),
            float((lane_y - self._origin_y) * self.direction),
            self.config["lane_width"],
            self.config["vehicle_width"],
        )

    def ego_lane(self) -> int:
        """The road lane the ego's centre is in."""
        y = self.road_lateral(float(self.ego.state[1]))
        lanes = self.traffic.road.lanes
        return int(min(max(round(y / self.config["lane_width"]), 0), lanes - 1))

    def lanes_around(self) -> tuple[int, int]:
        """How many lanes the road has beyond the target lane, and on the original lane's other side."""
        lanes, origin, direction = self.traffic.road.lanes, self.origin_lane, self.direction
        target = origin + direction
        beyond_target = lanes - 1 - target if direction > 0 else target
        beyond_origin = origin if direction > 0 else lanes - 1 - origin
        return beyond_target, beyond_origin
