"""Frames of ``hmdp-lane-change-v0`` through highway-env's viewer, the mode written on them.

The simulation runs on arrays (:mod:`hmdp_gym.traffic`); for a frame they are copied into a
highway-env ``Road`` of two ``StraightLane`` s and ``Vehicle`` s, which highway-env's ``EnvViewer``
draws. highway-env's world y axis points to the right of the driving direction, so the right
(original) lane sits at y = lane width and the left (target) lane at y = 0.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from highway_env.envs.common.graphics import EnvViewer
from highway_env.road.lane import LineType, StraightLane
from highway_env.road.road import Road, RoadNetwork
from highway_env.vehicle.kinematics import Vehicle

if TYPE_CHECKING:
    from hmdp_gym.lane_change_env import LaneChangeEnv

ROAD_LENGTH = 10000.0  # [m]
ROAD_START = -1000.0  # [m]
EGO_COLOR = (50, 200, 0)
ROLE_COLORS = {"Or": (200, 50, 50), "Og": (150, 150, 150), "Ob": (60, 90, 220)}
TEXT_COLOR = (10, 10, 10)


def _build_road(env: LaneChangeEnv) -> None:
    width = env.config["lane_width"]
    network = RoadNetwork()
    lines = ((LineType.CONTINUOUS_LINE, LineType.STRIPED), (LineType.NONE, LineType.CONTINUOUS_LINE))
    for lane_id, y in enumerate((0.0, width)):  # highway-env lane 0 = our left lane
        network.add_lane(
            "a",
            "b",
            StraightLane(
                [ROAD_START, y], [ROAD_START + ROAD_LENGTH, y], width=width, line_types=lines[lane_id]
            ),
        )
    env.road = Road(network=network, np_random=env.np_random, record_history=env.config["show_trajectories"])
    ego = Vehicle(env.road, [0.0, 0.0])
    ego.color = EGO_COLOR
    env.road.vehicles.append(ego)
    env.controlled_vehicles = [ego]
    env._render_others = []
    for name in env.traffic.names:
        vehicle = Vehicle(env.road, [0.0, 0.0])
        vehicle.name = name
        env.road.vehicles.append(vehicle)
        env._render_others.append(vehicle)
    for vehicle in env.road.vehicles:
        vehicle.WIDTH = env.config["vehicle_width"]
    env._render_road_ready = True


def _sync(env: LaneChangeEnv) -> None:
    width = env.config["lane_width"]
    x, lat, heading, speed = env.ego_state
    ego = env.controlled_vehicles[0]
    ego.position = np.array([x, width - lat])
    ego.heading, ego.speed, ego.crashed = -heading, speed, env.crashed
    roles = _roles(env)
    for i, vehicle in enumerate(env._render_others):
        lane = env.traffic.lane[i]
        vehicle.position = np.array([env.traffic.x[i], width - lane * width])
        vehicle.heading, vehicle.speed = 0.0, env.traffic.speed[i]
        vehicle.crashed = bool(env.traffic.crashed[i]) or (env.crashed and i == env._last_hit)
        vehicle.color = ROLE_COLORS.get(roles.get(i), (100, 200, 255))


def _roles(env: LaneChangeEnv) -> dict[int, str]:
    from hmdp_gym.roles import role_indices

    found = role_indices(env.traffic.x - env.ego_state[0], env.traffic.lane)
    return {index: role for role, index in found.items() if index is not None}


def _font(viewer: EnvViewer):
    """The label font (pygame's default at 22 px), loaded once per viewer: ``close()`` quits pygame."""
    import pygame

    font = getattr(viewer, "_hmdp_font", None)
    if font is None:
        font = viewer._hmdp_font = pygame.font.Font(None, 22)
    return font


def draw_frame(env: LaneChangeEnv) -> np.ndarray | None:
    """Render the current state; an RGB array ``(H, W, 3)`` in ``rgb_array`` mode."""
    import pygame

    if not env._render_road_ready:
        _build_road(env)
        if env.viewer is not None:
            env.viewer.env = env
    _sync(env)
    if env.viewer is None:
        env.viewer = EnvViewer(env)
        if env.viewer.offscreen:
            # highway-env's viewer draws nothing under SDL_VIDEODRIVER=dummy (its headless recipe),
            # but an offscreen frame needs no display: draw it anyway, or rgb_array frames are black.
            env.viewer.enabled = True
    env.enable_auto_render = True
    env.viewer.display()
    label = f"t = {env.time:4.1f} s   mode: {env.mode.label}"
    if env.crashed:
        label += "   COLLISION"
    elif env.goal_reached:
        label += "   goal"
    font = _font(env.viewer)
    surface = env.viewer.sim_surface if env.viewer.offscreen else env.viewer.screen
    surface.blit(font.render(label, True, TEXT_COLOR), (8, 6))
    if not env.viewer.offscreen:
        pygame.display.flip()
        env.viewer.handle_events()
    if env.render_mode == "rgb_array":
        return env.viewer.get_image()
    return None
