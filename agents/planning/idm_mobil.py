"""``idm-mobil``: highway-env's IDM and MOBIL lane-change decision (``IDMVehicle``) over the five modes.

The field's standard peer for lane changes: the Intelligent Driver Model (Treiber et al. 2000) for
the speed and MOBIL (Kesting et al. 2007) for the lane change, with highway-env's parameters
(read from ``highway_env.vehicle.behavior.IDMVehicle``), decided from the observation alone.
The mapping onto the modes (docs/agents-idm-mobil.md):

* in a lane, the IDM's acceleration picks the mode whose acceleration is nearest: Braking at or
  below de / 2, Acceleration at or above ac / 2, Cruise in between;
* in the original lane, when MOBIL accepts the target lane (safe for the new follower, and a gain
  of at least ``min_acc_gain``) and the ego moves (>= 1 m/s), the lane change: QLC;
* a lane change in progress goes on to its end, then Cruise (``IDMVehicle`` never abandons one
  but when another vehicle changes into the same lane, which the traffic here never does).

Distances are highway-env's centre to centre between 5 m vehicles: a vehicle of another length
counts with its bumper gap plus 5 m, so that its bumpers are respected. The others' desired speeds
are not observed; MOBIL takes each one's current speed (their free-road term is then 0).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import gymnasium as gym
import numpy as np
from highway_env import utils
from highway_env.vehicle.behavior import IDMVehicle

from agents.base import Agent
from agents.rl.observation import mask_from_observation
from hmdp_gym.constants import VEHICLE_LENGTH
from hmdp_gym.hmdp import Mode
from hmdp_gym.observation import Scene, decode
from hmdp_gym.validation import finite_number

MIN_LANE_CHANGE_SPEED = 1.0  # [m/s]: highway-env changes lanes only when moving


@dataclass(frozen=True)
class IDMParameters:
    """IDM and MOBIL parameters, highway-env's ``IDMVehicle`` defaults [m, s, m/s², -]."""

    comfort_acc_max: float = IDMVehicle.COMFORT_ACC_MAX
    comfort_acc_min: float = IDMVehicle.COMFORT_ACC_MIN
    distance_wanted: float = IDMVehicle.DISTANCE_WANTED
    time_wanted: float = IDMVehicle.TIME_WANTED
    delta: float = IDMVehicle.DELTA
    politeness: float = IDMVehicle.POLITENESS
    min_acc_gain: float = IDMVehicle.LANE_CHANGE_MIN_ACC_GAIN
    max_braking_imposed: float = IDMVehicle.LANE_CHANGE_MAX_BRAKING_IMPOSED

    def __post_init__(self) -> None:
        if self.delta != int(self.delta) or self.delta < 1:
            raise ValueError(
                f"delta: expected a whole exponent >= 1 (computed by products), got {self.delta!r}"
            )


@dataclass(frozen=True)
class Car:
    """A vehicle as the IDM sees it: position along the road [m] (centre, the ego at 0) and speed
    [m/s], desired speed [m/s]."""

    x: float
    speed: float
    desired_speed: float


def desired_gap(p: IDMParameters, follower: Car, leader: Car) -> float:
    """highway-env's ``IDMVehicle.desired_gap`` (straight road, projected speeds) [m]."""
    ab = -p.comfort_acc_max * p.comfort_acc_min
    dv = follower.speed - leader.speed
    return p.distance_wanted + follower.speed * p.time_wanted + follower.speed * dv / (2 * math.sqrt(ab))


def whole_power(x: float, exponent: float) -> float:
    """x ** exponent for a whole exponent >= 1, as repeated products (the C library's ``pow``
    rounds differently on different CPUs): x·x·…·x, multiplied left to right."""
    result = x
    for _ in range(int(exponent) - 1):
        result = result * x
    return result


def idm_acceleration(p: IDMParameters, car: Car | None, leader: Car | None = None) -> float:
    """highway-env's ``IDMVehicle.acceleration`` of ``car`` behind ``leader`` (0 without a car) [m/s²]."""
    if car is None:
        return 0.0
    ratio = max(car.speed, 0) / abs(utils.not_zero(car.desired_speed))
    acceleration = p.comfort_acc_max * (1 - whole_power(ratio, p.delta))
    if leader is not None:
        interaction = desired_gap(p, car, leader) / utils.not_zero(leader.x - car.x)
        acceleration -= p.comfort_acc_max * (interaction * interaction)
    return float(acceleration)


@dataclass(frozen=True)
class Neighbours:
    """The vehicles around the ego in one lane: nearest ahead (at or ahead of it) and behind."""

    ahead: Car | None
    behind: Car | None


def mobil(
    p: IDMParameters, ego: Car, own: Neighbours, target: Neighbours
) -> tuple[bool, float | None, float]:
    """highway-env's ``IDMVehicle.mobil`` (no route): whether to change into ``target``, the
    acceleration gain [m/s²] (None when the change is unsafe for the new follower, which MOBIL
    checks first) and the new follower's predicted acceleration [m/s²]."""
    new_following_a = idm_acceleration(p, target.behind, target.ahead)
    new_following_pred_a = idm_acceleration(p, target.behind, ego)
    if new_following_pred_a < -p.max_braking_imposed:
        return False, None, new_following_pred_a
    self_pred_a = idm_acceleration(p, ego, target.ahead)
    self_a = idm_acceleration(p, ego, own.ahead)
    old_following_a = idm_acceleration(p, own.behind, ego)
    old_following_pred_a = idm_acceleration(p, own.behind, own.ahead)
    gain = (
        self_pred_a
        - self_a
        + p.politeness * (new_following_pred_a - new_following_a + old_following_pred_a - old_following_a)
    )
    return bool(gain >= p.min_acc_gain), float(gain), new_following_pred_a


def neighbours(scene: Scene, lane: int, lane_width: float) -> Neighbours:
    """The nearest observed vehicles ahead and behind the ego in ``lane`` (highway-env's
    ``Road.neighbour_vehicles``: ahead at or ahead of the ego, the last of equals; behind strictly).
    A vehicle is in every lane its body overlaps (:meth:`Scene.in_lanes`), one changing lanes in both."""
    scene = scene.in_lanes(lane_width)
    lanes = scene.lanes(lane_width)
    speeds = scene.others_speed
    # centre distances as between 5 m vehicles: bumper gap + VEHICLE_LENGTH (the ego is VEHICLE_LENGTH long)
    reach = 0.5 * (VEHICLE_LENGTH + scene.others_length) - VEHICLE_LENGTH
    x = np.where(scene.dx >= 0, scene.dx - reach, scene.dx + reach)
    ahead = behind = None
    for j in np.flatnonzero(lanes == lane):
        car = Car(float(x[j]), float(speeds[j]), float(speeds[j]))
        if scene.dx[j] >= 0 and (ahead is None or car.x <= ahead.x):
            ahead = car
        if scene.dx[j] < 0 and (behind is None or car.x > behind.x):
            behind = car
    return Neighbours(ahead, behind)


class IDMMobilAgent(Agent):
    """highway-env's IDM + MOBIL driver (``IDMVehicle``) choosing among the five modes.

    :param env: the env (its config: lane width, de, ac; and its spaces)
    :param politeness, min_acc_gain, max_braking_imposed: MOBIL's parameters [-, m/s², m/s²]
        (default highway-env's 0, 0.2, 2)
    :param desired_speed: the ego's IDM desired speed [m/s]; None: its speed at the episode's first
        decision, as highway-env's vehicles keep the speed they are created with
    """

    name = "idm-mobil"

    def __init__(
        self,
        env: gym.Env,
        politeness: float = IDMVehicle.POLITENESS,
        min_acc_gain: float = IDMVehicle.LANE_CHANGE_MIN_ACC_GAIN,
        max_braking_imposed: float = IDMVehicle.LANE_CHANGE_MAX_BRAKING_IMPOSED,
        desired_speed: float | None = None,
    ) -> None:
        super().__init__(env)
        self.params = IDMParameters(
            politeness=finite_number("politeness", politeness, at_least=0.0),
            min_acc_gain=finite_number("min_acc_gain", min_acc_gain),
            max_braking_imposed=finite_number("max_braking_imposed", max_braking_imposed, at_least=0.0),
        )
        self.fixed_speed = (
            None if desired_speed is None else finite_number("desired_speed", desired_speed, above=0.0)
        )
        self.desired_speed: float | None = self.fixed_speed

    def reset(self, seed: int | None = None) -> None:
        super().reset(seed)
        self.desired_speed = self.fixed_speed

    def act(self, obs: np.ndarray, info: dict | None = None) -> int:
        start = time.perf_counter()
        obs = self.checked(obs)
        scene = decode(obs)
        if self.desired_speed is None:
            self.desired_speed = max(scene.speed, MIN_LANE_CHANGE_SPEED)
        mask = info.get("action_mask") if info else None
        mask = mask_from_observation(obs) if mask is None else np.asarray(mask, dtype=bool)
        mode, facts = self._decide(scene, mask)
        self.diagnostics = {**facts, "mode": Mode(mode).label, "decision_time_s": time.perf_counter() - start}
        return mode

    def _decide(self, scene: Scene, mask: np.ndarray) -> tuple[int, dict]:
        """The mode and what decided it: the IDM's acceleration, MOBIL's verdict and gain."""
        lane_width = self.config["lane_width"]
        ego = Car(0.0, scene.speed, self.desired_speed)
        if scene.mode in (Mode.QLC, Mode.RETURN):  # a manoeuvre goes on to its end, then Cruise
            return (int(Mode.CRUISE) if mask[Mode.CRUISE] else int(scene.mode)), {"mobil": None}
        own = neighbours(scene, scene.ref_lane, lane_width)
        acceleration = idm_acceleration(self.params, ego, own.ahead)
        facts = {"idm_acceleration": acceleration, "mobil": None}
        if scene.ref_lane == 0 and mask[Mode.QLC] and scene.speed >= MIN_LANE_CHANGE_SPEED:
            change, gain, imposed = mobil(self.params, ego, own, neighbours(scene, 1, lane_width))
            facts.update(mobil=change, mobil_gain=gain, braking_imposed=-imposed)
            if change:
                return int(Mode.QLC), facts
        mode = self._speed_mode(acceleration)
        return (int(mode) if mask[mode] else int(scene.mode)), facts

    def _speed_mode(self, acceleration: float) -> Mode:
        """The mode whose acceleration (de, 0, ac) is nearest the IDM's."""
        if acceleration <= 0.5 * self.config["de"]:
            return Mode.BRAKING
        if acceleration >= 0.5 * self.config["ac"]:
            return Mode.ACCELERATION
        return Mode.CRUISE
