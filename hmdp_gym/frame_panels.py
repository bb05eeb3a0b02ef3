"""What a frame says besides the road view: the header (time, mode, ego speed, gaps, the lane
change on roads other than the paper's), role labels on the vehicles, an overview of the whole
perceived road ahead (every lane; the obstacle is always on it) and a legend of the colours.
Everything is drawn with pygame on the frame's surface, in pixels.

Layout of a frame of ``screen_width`` x ``screen_height`` pixels, top to bottom:
:data:`HEADER_HEIGHT` of text, the road view, :func:`overview_height` of overview (52 px for two
lanes, 65 px for five), :data:`LEGEND_HEIGHT` of legend; the road view gets the rest (at least
:data:`MIN_ROAD_HEIGHT` on a road of five lanes).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pygame

from hmdp_gym.roles import ROLES
from hmdp_gym.scenarios.schema import LANES_COUNTS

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
LANE_PIXELS = {2: 11, 3: 9, 4: 8, 5: 7}
"""Height of a lane in the overview by the road's lane count [px]."""
LEGEND_HEIGHT = 24  # [px]
MIN_ROAD_HEIGHT = 60  # [px]
MIN_WIDTH = 480  # [px]
OVERVIEW_BEHIND = 50.0  # the overview starts this far behind the ego [m]; it ends at the perception distance


def overview_height(lanes: int = 2) -> int:
    """Height of the overview of a road of ``lanes`` lanes [px]: its lanes, the scale below them."""
    return 30 + lanes * LANE_PIXELS[lanes]


OVERVIEW_HEIGHT = overview_height(2)  # [px], two lanes
MIN_HEIGHT = HEADER_HEIGHT + MIN_ROAD_HEIGHT + overview_height(LANES_COUNTS[1]) + LEGEND_HEIGHT
"""Of a frame [px]: the road view keeps :data:`MIN_ROAD_HEIGHT` on the widest road."""


def road_height(screen_height: int, lanes: int = 2) -> int:
    """Height of the road view in a frame ``screen_height`` pixels high, of ``lanes`` lanes [px]."""
    return screen_height - HEADER_HEIGHT - overview_height(lanes) - LEGEND_HEIGHT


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
    right: tuple[str | tuple[str, ...], str | tuple[str, ...]],
) -> None:
    """Two lines of text at the top; ``status`` (the goal, or a collision if ``alert``) in colour
    after the first line, ``right`` right-aligned on each line: a text, or texts to choose from,
    the first that fits (none if none does)."""
    pygame.draw.rect(surface, PANEL_COLOR, (0, 0, surface.get_width(), HEADER_HEIGHT))
    for row, (text, aside) in enumerate(zip(lines, right, strict=True)):
        y = 4 + 21 * row
        image = fonts.text.render(text, True, TEXT_COLOR)
        surface.blit(image, (8, y))
        end = 8 + image.get_width()
        if row == 0 and status:
            color = ALERT_COLOR if alert else GOOD_COLOR
            status_image = fonts.text.render(status, True, color)
            surface.blit(status_image, (end + 16, y))
            end += 16 + status_image.get_width()
        for choice in (aside,) if isinstance(aside, str) else aside:
            width = fonts.text.size(choice)[0]
            if choice and surface.get_width() - width - 8 >= end + 16:
                surface.blit(
                    fonts.text.render(choice, True, TEXT_COLOR), (surface.get_width() - width - 8, y)
                )
                break


def lane_change_text(lanes: int, origin: int, target: int) -> tuple[str, str]:
    """The lane change the header names, a long and a short text (lanes numbered from 0, the
    rightmost); none on the paper's road (two lanes, from the right one to the left one)."""
    if lanes == 2 and (origin, target) == (0, 1):
        return "", ""
    side = "left" if target > origin else "right"
    return (
        f"{lanes} lanes: lane change from lane {origin} to lane {target} (to the {side})",
        f"lane {origin} to {target} ({side}) of {lanes}",
    )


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
    ego: tuple[float, float, float],
    vehicles: list[tuple[float, float, float, str | None]],
    ahead: float,
    view: tuple[float, float],
    road: tuple[int, float],
) -> None:
    """A strip of every lane of the road from :data:`OVERVIEW_BEHIND` behind the ego to ``ahead``
    metres ahead, the rightmost lane at the bottom; each vehicle at its lateral position.

    :param ego: the ego's x [m], lateral position y [m] (road coordinates) and length [m]
    :param vehicles: (x [m], y [m], length [m], role or None) of each other vehicle
    :param view: the stretch of road the road view shows, (start, end) [m]
    :param road: (lanes, lane width [m])
    """
    lanes, lane_width = road
    ego_x = ego[0]
    width = surface.get_width()
    pygame.draw.rect(surface, PANEL_COLOR, (0, top, width, overview_height(lanes)))
    left, right = 8, width - 8
    scale = (right - left) / (OVERVIEW_BEHIND + ahead)  # [px/m]
    lane_px, road_top = LANE_PIXELS[lanes], top + 6
    road_bottom = road_top + lanes * lane_px
    body = lane_px - 3  # a vehicle's height [px]

    def px(x: float) -> int:
        return int(round(left + (x - ego_x + OVERVIEW_BEHIND) * scale))

    def lane_y(y: float) -> int:  # y 0: the rightmost lane's centre (the strip's bottom lane)
        return int(round(road_top + lane_px * (lanes - 0.5 - y / lane_width)))

    def half(length: float) -> int:  # half a body [px], at least 2
        return max(2, int(round(0.5 * length * scale)))

    pygame.draw.rect(surface, ROAD_COLOR, (left, road_top, right - left, lanes * lane_px))
    for line in range(1, lanes):
        for x in range(left, right, 12):
            y = road_top + line * lane_px
            pygame.draw.line(surface, LINE_COLOR, (x, y), (min(x + 6, right), y))
    start, end = max(px(view[0]), left), min(px(view[1]), right)
    pygame.draw.rect(surface, TEXT_COLOR, (start, road_top - 3, end - start, lanes * lane_px + 6), 1)
    for x, y_road, length, role in sorted(vehicles, key=lambda v: v[3] is not None):  # roles on top
        centre, y = px(x), lane_y(y_road)
        if left <= centre <= right:
            pygame.draw.rect(
                surface, role_color(role), (centre - half(length), y - body // 2, 2 * half(length), body)
            )
        elif role is not None:  # a role out of range: an arrow at the edge with its distance
            edge, sign = (left, -1) if centre < left else (right, 1)
            pygame.draw.polygon(
                surface, role_color(role), [(edge, y), (edge - sign * 8, y - 5), (edge - sign * 8, y + 5)]
            )
            label = fonts.small.render(f"{role} {x - ego_x:+.0f} m", True, TEXT_COLOR)
            surface.blit(label, (edge - sign * 10 - (label.get_width() if sign > 0 else 0), y - 6))
    y = lane_y(ego[1])
    pygame.draw.rect(surface, EGO_COLOR, (px(ego_x) - half(ego[2]), y - body // 2, 2 * half(ego[2]), body))
    for metres in np.arange(-OVERVIEW_BEHIND, ahead + 1e-9, 50.0):
        x = px(ego_x + metres)
        pygame.draw.line(surface, TEXT_COLOR, (x, road_bottom), (x, road_bottom + 4))
        label = fonts.small.render("ego" if metres == 0 else f"{metres:+.0f} m", True, TEXT_COLOR)
        surface.blit(
            label, (min(max(x - label.get_width() // 2, left), right - label.get_width()), road_bottom + 6)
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
