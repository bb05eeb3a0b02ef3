"""What a frame says besides the road view: the header (time, mode, ego speed, gaps), role labels
on the vehicles, an overview of the whole perceived road ahead (the obstacle is always on it) and
a legend of the colours. Everything is drawn with pygame on the frame's surface, in pixels.

Layout of a frame of ``screen_width`` x ``screen_height`` pixels, top to bottom:
:data:`HEADER_HEIGHT` of text, the road view, :data:`OVERVIEW_HEIGHT` of overview,
:data:`LEGEND_HEIGHT` of legend; the road view gets the rest (at least :data:`MIN_ROAD_HEIGHT`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pygame

from hmdp_gym.roles import ROLES

EGO_COLOR = (50, 200, 0)
ROLE_COLORS = {"Or": (200, 50, 50), "Og": (150, 150, 150), "Ob": (60, 90, 220)}
OTHER_COLOR = (100, 200, 255)
TEXT_COLOR = (10, 10, 10)
ALERT_COLOR = (200, 0, 0)  # a collision
GOOD_COLOR = (0, 120, 0)  # the goal
PANEL_COLOR = (235, 235, 235)
ROAD_COLOR = (100, 100, 100)
LINE_COLOR = (255, 255, 255)
LEGEND = {
    "ego": ("ego", EGO_COLOR),
    "Or": ("Or: obstacle ahead, own lane", ROLE_COLORS["Or"]),
    "Og": ("Og: target lane, ahead", ROLE_COLORS["Og"]),
    "Ob": ("Ob: target lane, behind", ROLE_COLORS["Ob"]),
    "other": ("other vehicles", OTHER_COLOR),
}
HEADER_HEIGHT = 46  # [px]
OVERVIEW_HEIGHT = 52  # [px]
LEGEND_HEIGHT = 24  # [px]
MIN_ROAD_HEIGHT = 60  # [px]
MIN_HEIGHT = HEADER_HEIGHT + MIN_ROAD_HEIGHT + OVERVIEW_HEIGHT + LEGEND_HEIGHT  # of a frame [px]
MIN_WIDTH = 480  # [px]
OVERVIEW_BEHIND = 50.0  # the overview starts this far behind the ego [m]; it ends at the perception distance


def road_height(screen_height: int) -> int:
    """Height of the road view in a frame ``screen_height`` pixels high [px]."""
    return screen_height - HEADER_HEIGHT - OVERVIEW_HEIGHT - LEGEND_HEIGHT


@dataclass
class Fonts:
    """The frame's two fonts (pygame's default face): ``text`` for the header, ``small`` for labels."""

    text: pygame.font.Font
    small: pygame.font.Font

    @classmethod
    def load(cls) -> Fonts:
        return cls(pygame.font.Font(None, 22), pygame.font.Font(None, 17))


def role_color(role: str | None) -> tuple[int, int, int]:
    return ROLE_COLORS.get(role, OTHER_COLOR)


def _gap_text(gap: float | None) -> str:
    return "–" if gap is None else f"{gap:.1f} m"


def draw_header(
    surface: pygame.Surface,
    fonts: Fonts,
    lines: tuple[str, str],
    status: str,
    alert: bool,
    right: tuple[str, str],
) -> None:
    """Two lines of text at the top; ``status`` (the goal, or a collision if ``alert``) in colour
    after the first line, ``right`` right-aligned on each line."""
    pygame.draw.rect(surface, PANEL_COLOR, (0, 0, surface.get_width(), HEADER_HEIGHT))
    for row, (text, aside) in enumerate(zip(lines, right, strict=True)):
        y = 4 + 21 * row
        image = fonts.text.render(text, True, TEXT_COLOR)
        surface.blit(image, (8, y))
        if row == 0 and status:
            color = ALERT_COLOR if alert else GOOD_COLOR
            surface.blit(fonts.text.render(status, True, color), (8 + image.get_width() + 16, y))
        if aside:
            image = fonts.text.render(aside, True, TEXT_COLOR)
            surface.blit(image, (surface.get_width() - image.get_width() - 8, y))


def header_lines(time: float, mode: str, speed: float, gaps: dict[str, float | None]) -> tuple[str, str]:
    """The header's text: time, mode and the ego's speed; the bumper gaps to the roles."""
    first = f"t = {time:4.1f} s   mode: {mode}   speed {speed:4.1f} m/s"
    second = "gaps (bumper to bumper):   " + "   ".join(f"{role} {_gap_text(gaps[role])}" for role in ROLES)
    return first, second


def draw_role_labels(surface: pygame.Surface, fonts: Fonts, anchors: dict[str, tuple[int, int]]) -> None:
    """The role's name above each role vehicle of the road view; ``anchors`` are its top centres [px]."""
    for role, (x, y) in anchors.items():
        image = fonts.small.render(role, True, LINE_COLOR, role_color(role))
        surface.blit(image, (x - image.get_width() // 2, max(HEADER_HEIGHT, y - image.get_height() - 2)))


def draw_overview(
    surface: pygame.Surface,
    fonts: Fonts,
    top: int,
    ego_x: float,
    ego_lat: float,
    ego_length: float,
    vehicles: list[tuple[float, float, int, str | None]],
    ahead: float,
    view: tuple[float, float],
    lane_width: float,
) -> None:
    """A strip of the road from :data:`OVERVIEW_BEHIND` behind the ego to ``ahead`` metres ahead.

    :param vehicles: (x [m], length [m], lane (0 right, 1 left), role or None) of each other vehicle
    :param view: the stretch of road the road view shows, (start, end) [m]
    """
    width = surface.get_width()
    pygame.draw.rect(surface, PANEL_COLOR, (0, top, width, OVERVIEW_HEIGHT))
    left, right = 8, width - 8
    scale = (right - left) / (OVERVIEW_BEHIND + ahead)  # [px/m]
    lane_px, road_top = 11, top + 6

    def px(x: float) -> int:
        return int(round(left + (x - ego_x + OVERVIEW_BEHIND) * scale))

    def lane_y(lat: float) -> int:  # lat 0: the right lane's centre, lane_width: the left lane's
        return int(round(road_top + lane_px * (1.5 - lat / lane_width)))

    pygame.draw.rect(surface, ROAD_COLOR, (left, road_top, right - left, 2 * lane_px))
    for x in range(left, right, 12):
        pygame.draw.line(
            surface, LINE_COLOR, (x, road_top + lane_px), (min(x + 6, right), road_top + lane_px)
        )
    start, end = px(view[0]), px(view[1])
    pygame.draw.rect(
        surface,
        TEXT_COLOR,
        (max(start, left), road_top - 3, min(end, right) - max(start, left), 2 * lane_px + 6),
        1,
    )

    def half(length: float) -> int:  # half a body [px], at least 2
        return max(2, int(round(0.5 * length * scale)))

    for x, length, lane, role in sorted(vehicles, key=lambda v: v[3] is not None):  # roles drawn on top
        centre, y = px(x), lane_y(lane * lane_width)
        if centre < left or centre > right:
            if role is not None:  # a role out of range: an arrow at the edge with its distance
                edge = left if centre < left else right
                sign = -1 if centre < left else 1
                points = [(edge, y), (edge - sign * 8, y - 5), (edge - sign * 8, y + 5)]
                pygame.draw.polygon(surface, role_color(role), points)
                label = fonts.small.render(f"{role} {x - ego_x:+.0f} m", True, TEXT_COLOR)
                surface.blit(label, (edge - sign * 10 - (label.get_width() if sign > 0 else 0), y - 6))
            continue
        pygame.draw.rect(surface, role_color(role), (centre - half(length), y - 4, 2 * half(length), 8))
    ego = px(ego_x)
    pygame.draw.rect(
        surface, EGO_COLOR, (ego - half(ego_length), lane_y(ego_lat) - 4, 2 * half(ego_length), 8)
    )
    for metres in np.arange(-OVERVIEW_BEHIND, ahead + 1e-9, 50.0):
        x = px(ego_x + metres)
        pygame.draw.line(surface, TEXT_COLOR, (x, road_top + 2 * lane_px), (x, road_top + 2 * lane_px + 4))
        label = fonts.small.render("ego" if metres == 0 else f"{metres:+.0f} m", True, TEXT_COLOR)
        surface.blit(
            label,
            (
                min(max(x - label.get_width() // 2, left), right - label.get_width()),
                road_top + 2 * lane_px + 6,
            ),
        )


def draw_legend(surface: pygame.Surface, fonts: Fonts, top: int) -> None:
    """Colour swatches and what they mean, in one row (short names if the frame is narrow)."""
    width = surface.get_width()
    pygame.draw.rect(surface, PANEL_COLOR, (0, top, width, LEGEND_HEIGHT))
    entries = [(text, color) for text, color in LEGEND.values()]
    if sum(fonts.small.size(text)[0] + 34 for text, _ in entries) > width - 8:
        entries = [(key, color) for key, (_, color) in LEGEND.items()]
    x = 8
    for text, color in entries:
        pygame.draw.rect(surface, color, (x, top + 7, 16, 10))
        surface.blit(fonts.small.render(text, True, TEXT_COLOR), (x + 20, top + 6))
        x += fonts.small.size(text)[0] + 34
