"""Frames of ``hmdp-lane-change-v0``: highway-env's road view with what explains it around it.

The env hands the renderer a :class:`~hmdp_gym.snapshot.Snapshot` of one instant and its
:class:`~hmdp_gym.road.RoadScene` (highway-env's ``Road`` of the scenario's ``StraightLane`` s and
``Vehicle`` s at their lateral positions and headings), which the :class:`Renderer` syncs to the
snapshot and highway-env's ``EnvViewer`` draws (offscreen, into the road view). The road view
follows the ego along the road; across it, it follows the ego as far as the whole road stays in
view (:class:`RoadViewer`). Around the road view the frame has a header (time, mode, the ego's
speed, the gaps to Or, Og and Ob, the lane change on roads other than the paper's), role labels on
those vehicles, an overview of every lane from 50 m behind the ego to the perception distance
ahead (so the obstacle is on every frame) and a legend (:mod:`hmdp_gym.frame_panels`). Nothing is
written into the world.

``render_mode="human"`` shows the frames in a window in real time (``render_speed`` simulated
seconds per second; 0: as fast as they can be drawn); in the window, ``+`` or the right arrow
doubles the speed, ``-`` or the left arrow halves it.
"""

from __future__ import annotations

import os
import tempfile
import time
from dataclasses import dataclass

import numpy as np
import pygame
from highway_env.envs.common.graphics import EnvViewer
from highway_env.road.road import Road
from highway_env.vehicle.kinematics import Vehicle

from hmdp_gym import frame_panels as panels
from hmdp_gym.road import RoadScene
from hmdp_gym.snapshot import Snapshot

FASTER_KEYS = (pygame.K_PLUS, pygame.K_EQUALS, pygame.K_KP_PLUS, pygame.K_RIGHT)
SLOWER_KEYS = (pygame.K_MINUS, pygame.K_KP_MINUS, pygame.K_LEFT)
MAX_LAG = 0.25  # a frame this late [s] (a slow decision) restarts the clock instead of rushing


def quiet_sdl() -> None:
    """Give SDL a private runtime directory when ``XDG_RUNTIME_DIR`` is unset or invalid, so that
    it does not print "XDG_RUNTIME_DIR is invalid or not set" whenever a frame is drawn."""
    current = os.environ.get("XDG_RUNTIME_DIR")
    if not current or not os.path.isdir(current) or not os.access(current, os.W_OK):
        os.environ["XDG_RUNTIME_DIR"] = tempfile.mkdtemp(prefix="hmdp-gym-sdl-")


class Pacer:
    """Holds each frame until its simulated time is due on the wall clock.

    :param speed: simulated seconds per wall-clock second (1: real time; 0: no waiting)
    """

    def __init__(self, speed: float) -> None:
        self.speed = float(speed)
        self._origin: tuple[float, float] | None = None  # (wall time, simulated time) [s]

    def wait(self, sim_time: float) -> None:
        """Sleep until the frame at ``sim_time`` [s] is due; a new episode restarts the clock."""
        now = time.perf_counter()
        if self.speed <= 0 or self._origin is None or sim_time < self._origin[1]:
            self._origin = (now, sim_time)
            return
        due = self._origin[0] + (sim_time - self._origin[1]) / self.speed
        if due > now:
            time.sleep(due - now)
        elif now - due > MAX_LAG:
            self._origin = (now, sim_time)

    def change(self, factor: float) -> None:
        """Multiply the speed by ``factor`` from now on (between 1/16 and 64 times real time)."""
        self.speed = min(max(self.speed * factor, 1 / 16), 64.0) if self.speed > 0 else self.speed
        self._origin = None

    @property
    def text(self) -> str:
        if self.speed <= 0:
            return "as fast as drawn"
        return f"{'real time' if self.speed == 1 else f'{self.speed:g}x real time'}  (+/- to change)"


class RoadViewer(EnvViewer):
    """highway-env's viewer with its window kept on the road across it: centred on the ego, moved
    sideways as little as keeps the whole road in view, or, on a road wider than the view, as
    keeps the view on the road."""

    def window_position(self) -> np.ndarray:
        """The world position [m] of the window's centering point (highway-env's coordinates)."""
        x, y = self.env.vehicle.position
        scene, surface = self.env.scene, self.sim_surface
        span = surface.get_height() / surface.scaling  # [m] across the road view
        share = surface.centering_position[1]
        edges = (-0.5 * scene.lane_width, (scene.lanes - 0.5) * scene.lane_width)  # [m]
        low, high = edges[1] - (1.0 - share) * span, edges[0] + share * span
        return np.array([x, min(max(y, min(low, high)), max(low, high))])


@dataclass
class _ViewerScene:
    """The part of an env that highway-env's ``EnvViewer`` reads, owned by the renderer."""

    config: dict
    road: Road
    vehicle: Vehicle
    render_mode: str | None
    scene: RoadScene
    action_type: None = None
    observation_type: None = None

    def close(self) -> None:  # EnvViewer calls it when the window is closed
        pass


class Renderer:
    """Draws :class:`Snapshot` s: the road view by highway-env's viewer, the panels around it.

    :param config: the env's config (the highway-env viewer keys, lane and vehicle widths,
        ``perception_distance``, ``render_speed``)
    :param render_mode: ``"rgb_array"`` (frames returned) or ``"human"`` (a window, in real time)
    """

    def __init__(self, config: dict, render_mode: str | None) -> None:
        self.config = config
        self.render_mode = render_mode
        self.viewer: EnvViewer | None = None
        self._scene: _ViewerScene | None = None
        self._fonts: panels.Fonts | None = None
        self._frame: pygame.Surface | None = None
        self._window: pygame.Surface | None = None
        self.pacer = Pacer(config["render_speed"])

    def _viewer_config(self, lanes: int) -> dict:
        """The env's config as the road view of ``lanes`` lanes needs it: drawn offscreen, its height."""
        road = panels.road_height(self.config["screen_height"], lanes)
        return {**self.config, "screen_height": road, "offscreen_rendering": True}

    def _colour(self, scene: RoadScene, roles: dict[int, str]) -> None:
        """The ego's colour and each vehicle's by its role (``roles``: snapshot index -> role)."""
        scene.ego.color = panels.EGO_COLOR
        for i, vehicle in enumerate(scene.others):
            vehicle.color = panels.role_color(roles.get(i))

    def _start(self) -> None:
        """The viewer, fonts, the frame's surface and, in human mode, the window."""
        quiet_sdl()
        self._start_viewer()
        self._fonts = panels.Fonts.load()
        size = (self.config["screen_width"], self.config["screen_height"])
        self._frame = pygame.Surface(size)
        if self.render_mode == "human":
            self._window = pygame.display.set_mode(size)
            pygame.display.set_caption("hmdp-lane-change-v0")

    def _start_viewer(self) -> None:
        """highway-env's viewer of the road view, as high as the scene's lanes leave it."""
        self.viewer = RoadViewer(self._scene)
        # highway-env's viewer draws nothing under SDL_VIDEODRIVER=dummy (its headless recipe), but
        # the road view is drawn offscreen and needs no display: draw it anyway.
        self.viewer.enabled = True
        if self.render_mode == "human":
            pygame.display.set_caption("hmdp-lane-change-v0")

    def draw(self, snapshot: Snapshot, scene: RoadScene) -> np.ndarray | None:
        """Render one instant on ``scene`` (synced to it here); an RGB array ``(H, W, 3)`` in
        ``rgb_array`` mode, else None."""
        scene.sync(snapshot)
        if self._scene is None or self._scene.road is not scene.road:  # a new episode's road
            lanes_before = None if self._scene is None else self._scene.scene.lanes
            self._scene = _ViewerScene(
                config=self._viewer_config(scene.lanes),
                road=scene.road,
                vehicle=scene.ego,
                render_mode=self.render_mode,
                scene=scene,
            )
            if self.viewer is not None and lanes_before != scene.lanes:  # a road view of another height
                self._start_viewer()
            elif self.viewer is not None:
                self.viewer.env = self._scene
        roles = {index: role for role, index in snapshot.roles.items() if index is not None}
        self._colour(scene, roles)
        if self.viewer is None:
            self._start()
        self.viewer.display()
        self._compose(snapshot, scene, roles)
        if self.render_mode != "human":
            return np.moveaxis(pygame.surfarray.array3d(self._frame), 0, 1)
        self._show(snapshot.time)
        return None

    def _compose(self, snapshot: Snapshot, scene: RoadScene, roles: dict[int, str]) -> None:
        """The frame: header, road view with role labels, overview, legend."""
        frame, fonts, road_view = self._frame, self._fonts, self.viewer.sim_surface
        top = panels.HEADER_HEIGHT
        frame.blit(road_view, (0, top))
        pacing = self.pacer.text if self.render_mode == "human" else ""
        lanes = panels.lane_change_text(snapshot.lanes_count, snapshot.origin_lane, snapshot.target_lane)
        lines = panels.header_lines(snapshot.time, snapshot.mode, snapshot.ego[3], snapshot.gaps)
        panels.draw_header(frame, fonts, lines, snapshot.status, snapshot.ego_crashed, (pacing, lanes))
        anchors = {}
        for index, role in roles.items():
            vehicle = scene.others[index]
            x, y = road_view.pos2pix(vehicle.position[0], vehicle.position[1] - vehicle.WIDTH / 2)
            if 0 <= x < road_view.get_width():
                anchors[role] = (x, y + top)
        panels.draw_role_labels(frame, fonts, anchors)
        start = road_view.origin[0]  # the stretch of road the road view shows [m]
        view = (start, start + road_view.get_width() / road_view.scaling)
        rows = zip(snapshot.x.tolist(), snapshot.y.tolist(), snapshot.length.tolist(), strict=True)
        vehicles = [(x, y, length, roles.get(i)) for i, (x, y, length) in enumerate(rows)]
        panels.draw_overview(
            frame,
            fonts,
            top + road_view.get_height(),
            ego=(snapshot.ego[0], snapshot.ego[1], scene.ego.LENGTH),
            vehicles=vehicles,
            ahead=float(self.config["perception_distance"]),
            view=view,
            road=(snapshot.lanes_count, snapshot.lane_width),
        )
        panels.draw_legend(frame, fonts, frame.get_height() - panels.LEGEND_HEIGHT)

    def _show(self, sim_time: float) -> None:
        """Show the frame in the window when it is due; the keys change the speed."""
        for event in pygame.event.get():
            if event.type == pygame.KEYDOWN and event.key in FASTER_KEYS + SLOWER_KEYS:
                self.pacer.change(2.0 if event.key in FASTER_KEYS else 0.5)
        self.pacer.wait(sim_time)
        self._window.blit(self._frame, (0, 0))
        pygame.display.flip()

    def close(self) -> None:
        if self.viewer is not None:
            self.viewer.close()
        self.viewer = None
        self._scene = None
        self._window = None
