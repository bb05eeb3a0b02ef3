"""One instant of the world, copied out of it: what a frame draws and the env's road mirrors.

:meth:`hmdp_gym.world.World.snapshot` makes it; the :class:`~hmdp_gym.rendering.Renderer` and
the env's highway-env road (:class:`~hmdp_gym.road.RoadScene`) read it. Later steps do not
change it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Snapshot:
    """The world at one instant as a frame shows it: the ego and the vehicles present (arrays of
    shape ``(n,)``), each with its ``length`` and ``width`` [m].

    :param ego: ``(x [m], lat [m], heading [rad], speed [m/s])``
    :param crashed: per vehicle, stopped by a collision (the ego's partner included)
    :param gaps: bumper-to-bumper gap to Or, Og, Ob [m] or None, as ``info["gaps"]``
    :param after_goal: the ego is in the post-goal window, driven by its IDM (config after_goal="idm")
    """

    time: float
    mode: str
    ego: tuple[float, float, float, float]
    ego_crashed: bool
    goal_reached: bool
    after_goal: bool
    names: tuple[str, ...]
    x: np.ndarray
    lane: np.ndarray
    speed: np.ndarray
    length: np.ndarray
    width: np.ndarray
    crashed: np.ndarray
    gaps: dict[str, float | None]
    lane_width: float
    vehicle_width: float  # the ego's [m]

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
