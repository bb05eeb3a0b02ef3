"""Frames of ``hmdp-lane-change-v0`` through highway-env's viewer, the mode written on them.

The simulation runs on arrays (:mod:`hmdp_gym.traffic`); the env hands the renderer a
:class:`Snapshot` of one instant, and the :class:`Renderer` copies it into a highway-env ``Road``
of two ``StraightLane`` s and ``Vehicle`` s of its own, which highway-env's ``EnvViewer`` draws.
Nothing is written into the env. highway-env's world y axis points to the right of the driving
direction, so the right (original) lane sits at y = lane width and the left (target) lane at y = 0.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from highway_env.envs.common.graphics import EnvViewer
from highway_env.road.lane import LineType, StraightLane
from highway_env.road.road import Road, RoadNetwork
from highway_env.vehicle.kinematics import Vehicle

from hmdp_gym.roles import role_indices

ROAD_LENGTH = 10000.0  # [m]
ROAD_START = -1000.0  # [m]
EGO_COLOR = (50, 200, 0)
ROLE_COLORS = {"Or": (200, 50, 50), "Og": (150, 150, 150), "Ob": (60, 90, 220)}
OTHER_COLOR = (100, 200, 255)
TEXT_COLOR = (10, 10, 10)
FONT_SIZE = 22  # [px]


@dataclass(frozen=True)
class Snapshot:
    """What one frame shows, copied out of the env; vehicle arrays have shape ``(n,)``.

    :param ego: ``(x [m], lat [m], heading [rad], speed [m/s])``
    :param crashed: per vehicle, stopped by a collision (the ego's partner included)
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
    crashed: np.ndarray
    lane_width: float
    vehicle_width: float

    @property
    def label(self) -> str:
        """The text written on the frame."""
        text = f"t = {self.time:4.1f} s   mode: {self.mode}"
        if self.ego_crashed:
            return text + ("   post-goal window   COLLISION" if self.after_goal else "   COLLISION")
        if self.after_goal:
            return text + "   goal reached: post-goal window (ego on IDM)"
        return text + "   goal" if self.goal_reached else text


@dataclass
class _ViewerScene:
    """The part of an env that highway-env's ``EnvViewer`` reads, owned by the renderer."""

    config: dict
    road: Road
    vehicle: Vehicle
    render_mode: str | None
    action_type: None = None
    observation_type: None = None

    def close(self) -> None:  # EnvViewer calls it when the window is closed
        pass


class Renderer:
    """Draws :class:`Snapshot` s with highway-env's viewer.

    :param config: the env's config (the highway-env viewer keys, lane and vehicle widths)
    :param render_mode: ``"rgb_array"`` (frames returned) or ``"human"`` (a window)
    """

    def __init__(self, config: dict, render_mode: str | None) -> None:
        self.config = config
        self.render_mode = render_mode
        self.viewer: EnvViewer | None = None
        self._scene: _ViewerScene | None = None
        self._others: list[Vehicle] = []
        self._font = None

    def _build(self, snapshot: Snapshot) -> _ViewerScene:
        width = snapshot.lane_width
        network = RoadNetwork()
        lines = ((LineType.CONTINUOUS_LINE, LineType.STRIPED), (LineType.NONE, LineType.CONTINUOUS_LINE))
        for lane_id, y in enumerate((0.0, width)):  # highway-env lane 0 = our left lane
            lane = StraightLane(
                [ROAD_START, y], [ROAD_START + ROAD_LENGTH, y], width=width, line_types=lines[lane_id]
            )
            network.add_lane("a", "b", lane)
        road = Road(network=network, record_history=self.config["show_trajectories"])
        ego = Vehicle(road, [0.0, 0.0])
        ego.color = EGO_COLOR
        road.vehicles.append(ego)
        self._others = []
        for name in snapshot.names:
            vehicle = Vehicle(road, [0.0, 0.0])
            vehicle.name = name
            road.vehicles.append(vehicle)
            self._others.append(vehicle)
        for vehicle in road.vehicles:
            vehicle.WIDTH = snapshot.vehicle_width
        return _ViewerScene(config=self.config, road=road, vehicle=ego, render_mode=self.render_mode)

    def _sync(self, snapshot: Snapshot) -> None:
        width = snapshot.lane_width
        x, lat, heading, speed = snapshot.ego
        ego = self._scene.vehicle
        ego.position = np.array([x, width - lat])
        ego.heading, ego.speed, ego.crashed = -heading, speed, snapshot.ego_crashed
        found = role_indices(snapshot.x - x, snapshot.lane)
        roles = {index: role for role, index in found.items() if index is not None}
        for i, vehicle in enumerate(self._others):
            vehicle.position = np.array([snapshot.x[i], width - snapshot.lane[i] * width])
            vehicle.heading, vehicle.speed = 0.0, snapshot.speed[i]
            vehicle.crashed = bool(snapshot.crashed[i])
            vehicle.color = ROLE_COLORS.get(roles.get(i), OTHER_COLOR)

    def draw(self, snapshot: Snapshot) -> np.ndarray | None:
        """Render one instant; an RGB array ``(H, W, 3)`` in ``rgb_array`` mode, else None."""
        import pygame

        if self._scene is None or len(self._others) != len(snapshot.names):
            self._scene = self._build(snapshot)
            if self.viewer is not None:
                self.viewer.env = self._scene
        self._sync(snapshot)
        if self.viewer is None:
            self.viewer = EnvViewer(self._scene)
            if self.viewer.offscreen:
                # highway-env's viewer draws nothing under SDL_VIDEODRIVER=dummy (its headless
                # recipe), but an offscreen frame needs no display: draw it anyway.
                self.viewer.enabled = True
            self._font = pygame.font.Font(None, FONT_SIZE)
        self.viewer.display()
        surface = self.viewer.sim_surface if self.viewer.offscreen else self.viewer.screen
        surface.blit(self._font.render(snapshot.label, True, TEXT_COLOR), (8, 6))
        if not self.viewer.offscreen:
            pygame.display.flip()
            self.viewer.handle_events()
        return self.viewer.get_image() if self.render_mode == "rgb_array" else None

    def reset(self) -> None:
        """A new episode: the vehicles are rebuilt at the next frame."""
        self._scene = None

    def close(self) -> None:
        if self.viewer is not None:
            self.viewer.close()
        self.viewer = None
        self._scene = None
