"""One instant of the world, copied out of it: what a frame draws and the env's road mirrors.

:meth:`hmdp_gym.world.World.snapshot` makes it; the :class:`~hmdp_gym.rendering.Renderer`, the
env's highway-env road (:class:`~hmdp_gym.road.RoadScene`) and the trajectory recorder
(:mod:`hmdp_gym.recording`) read it. Later steps do not change it. Positions are in road
coordinates: ``x`` along the road, ``y`` lateral with lane k's centre at k lane widths (lane 0 the
rightmost), headings positive towards the left [rad].
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hmdp_gym.roles import ROLES, role_slots


@dataclass(frozen=True)
class Snapshot:
    """The world at one instant as a frame shows it: the ego and the vehicles present (arrays of
    shape ``(n,)``: ``x``, ``y`` [m], ``heading`` [rad], ``speed`` [m/s], ``lane`` (the road lane
    of each centre), ``length`` and ``width`` [m]).

    :param ego: ``(x [m], y [m], heading [rad], speed [m/s])`` in road coordinates
    :param crashed: per vehicle, stopped by a collision (the ego's partner included)
    :param gaps: bumper-to-bumper gap to Or, Og, Ob [m] or None, as ``info["gaps"]``
    :param roles: the index of the vehicle playing Or, Og and Ob, or None (as the gaps find them)
    :param after_goal: the ego is in the post-goal window, driven by its IDM (config after_goal="idm")
    :param origin_lane: the ego's original lane; ``target_lane`` the one it changes into
    """

    time: float
    mode: str
    ego: tuple[float, float, float, float]
    ego_crashed: bool
    goal_reached: bool
    after_goal: bool
    names: tuple[str, ...]
    x: np.ndarray
    y: np.ndarray
    heading: np.ndarray
    lane: np.ndarray
    speed: np.ndarray
    length: np.ndarray
    width: np.ndarray
    crashed: np.ndarray
    gaps: dict[str, float | None]
    roles: dict[str, int | None]
    lanes_count: int
    origin_lane: int
    target_lane: int
    lane_width: float
    vehicle_width: float  # the ego's [m]

    @property
    def direction(self) -> int:
        """+1 if the target lane is to the left of the original one, -1 to the right."""
        return 1 if self.target_lane > self.origin_lane else -1

    @property
    def status(self) -> str:
        """What stands out: a collision, the goal, the post-goal window ("" otherwise)."""
        if self.ego_crashed:
            return "post-goal window   COLLISION" if self.after_goal else "COLLISION"
        if self.after_goal:
            return "goal reached: post-goal window (ego on IDM)"
        return "goal" if self.goal_reached else ""

    @property
    def label(self) -> str:
        """The time, the mode and the status, as the frame writes them."""
        text = f"t = {self.time:4.1f} s   mode: {self.mode}"
        return f"{text}   {self.status}" if self.status else text


def role_vehicles(x, lat, half_width, lane_width: float, ego_x: float) -> dict[str, int | None]:
    """The vehicle playing each role, or None: Or, Og and Ob among the lanes of the ego's
    lane-change frame each vehicle's body overlaps, as the world's gaps find them.

    :param x: the vehicles' centres along the road [m]; ``lat`` their lateral positions in the
        ego's lane-change frame [m] (0 the original lane's centre, ``lane_width`` the target's);
        ``half_width`` their half widths [m]
    """
    xs, lanes, owners = [], [], []
    half_lane = 0.5 * lane_width
    for i, (centre_x, centre, half) in enumerate(zip(x, lat, half_width, strict=True)):
        for lane in (0, 1):  # the original and the target lane, the lanes of the roles
            middle = lane * lane_width
            if centre - half < middle + half_lane and centre + half > middle - half_lane:
                xs.append(float(centre_x))
                lanes.append(lane)
                owners.append(i)
    slots = role_slots(np.array(xs, dtype=float), float(ego_x), np.array(lanes, dtype=np.int64))
    return {role: None if slot < 0 else owners[slot] for role, slot in zip(ROLES, slots, strict=True)}
