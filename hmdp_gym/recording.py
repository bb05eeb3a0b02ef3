"""Every vehicle's trajectory of an episode, at every low-level step: :class:`RecordTrajectories`.

A Gymnasium wrapper, like ``RecordVideo``: it records the ego and every vehicle present at the
reset and after every T_l step (the post-goal window too), as the env's frames show them
(:meth:`~hmdp_gym.lane_change_env.LaneChangeEnv.snapshot`: real lateral positions and headings),
into a :class:`Recording` that
:func:`hmdp_gym.scenarios.commonroad_export.to_commonroad` writes as a CommonRoad scenario.
Recording reads the simulator; it is for the record, never for an agent.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import gymnasium as gym

from hmdp_gym.constants import VEHICLE_LENGTH


@dataclass
class Recording:
    """One episode's trajectories in the env's road coordinates: x along the road [m], lateral
    position y [m] (lane k's centre at k lane widths, lane 0 the rightmost), heading [rad]
    (positive to the left), speed [m/s].

    :param ego: per step ``k`` (time ``k * dt``), ``(x, y, heading, speed)``
    :param vehicles: name -> {step: ``(x, y, heading, speed)``} while it is present
    :param sizes: name -> ``(length, width)`` [m]
    :param scenario: the scenario's ``name`` and ``reference`` (recorded traffic: where it starts in the recording)
    :param lanes_count: the road's lanes; ``origin_lane`` and ``target_lane`` the ego's lane change
    """

    dt: float
    lane_width: float
    ego_width: float
    ego_length: float
    scenario: dict
    lanes_count: int = 2
    origin_lane: int = 0
    target_lane: int = 1
    ego: list[tuple[float, float, float, float]] = field(default_factory=list)
    vehicles: dict[str, dict[int, tuple[float, float, float, float]]] = field(default_factory=dict)
    sizes: dict[str, tuple[float, float]] = field(default_factory=dict)

    @property
    def steps(self) -> int:
        return len(self.ego)


class RecordTrajectories(gym.Wrapper):
    """``env`` recording each episode's trajectories into :attr:`recording` (a new one per reset).

    It takes the env's low-level callback (:meth:`~hmdp_gym.lane_change_env.LaneChangeEnv.set_low_level_callback`).
    """

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        self.recording: Recording | None = None

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        base = self.env.unwrapped
        scenario = base.scenario
        self.recording = Recording(
            dt=base.dt,
            lane_width=base.config["lane_width"],
            ego_width=base.config["vehicle_width"],
            ego_length=VEHICLE_LENGTH,
            scenario={"name": scenario.name, "reference": scenario.reference},
            lanes_count=scenario.lanes_count,
            origin_lane=scenario.ego_lane,
            target_lane=scenario.target_lane,
        )
        base.set_low_level_callback(self._record)
        self._record(base)
        return obs, info

    def _record(self, base) -> None:
        snapshot, recording = base.snapshot(), self.recording
        k = len(recording.ego)
        recording.ego.append(snapshot.ego)
        rows = zip(
            snapshot.names, snapshot.x.tolist(), snapshot.y.tolist(), snapshot.heading.tolist(),
            snapshot.speed.tolist(), snapshot.length.tolist(), snapshot.width.tolist(), strict=True,
        )  # fmt: skip
        for name, x, y, heading, speed, length, width in rows:
            recording.vehicles.setdefault(name, {}).setdefault(k, (x, y, heading, speed))
            recording.sizes.setdefault(name, (length, width))
