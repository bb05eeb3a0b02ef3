"""Collisions between the ego's body and the other vehicles': oriented rectangles, separating axes,
each vehicle with its own length and width; and whose fault a collision is."""

from __future__ import annotations

import math


def rectangles_intersect(
    dx: float, dy: float, heading: float, ego_length: float, ego_width: float, length: float, width: float
) -> bool:
    """Separating-axis test: the ego's rectangle at the origin rotated by ``heading`` [rad], the
    other's axis-aligned with its centre at (dx, dy) [m]; sizes [m]. Touching is no intersection."""
    c, s = math.cos(heading), math.sin(heading)
    axes = ((1.0, 0.0), (0.0, 1.0), (c, s), (-s, c))
    half_l, half_w = 0.5 * ego_length, 0.5 * ego_width
    ego_corners = [
        (c * a - s * b, s * a + c * b)
        for a, b in ((half_l, half_w), (half_l, -half_w), (-half_l, half_w), (-half_l, -half_w))
    ]
    half_l, half_w = 0.5 * length, 0.5 * width
    other_corners = [
        (dx + a, dy + b)
        for a, b in ((half_l, half_w), (half_l, -half_w), (-half_l, half_w), (-half_l, -half_w))
    ]
    for ax, ay in axes:
        p1 = [ax * x + ay * y for x, y in ego_corners]
        p2 = [ax * x + ay * y for x, y in other_corners]
        if max(p1) <= min(p2) or max(p2) <= min(p1):
            return False
    return True


def first_hit(ego: tuple[float, float, float, float], ego_size: tuple[float, float], others) -> int | None:
    """The first of ``others`` whose body intersects the ego's, or None.

    :param ego: ``(x, lat, heading, speed)`` [m, m, rad, m/s]
    :param ego_size: ``(length, width)`` [m]
    :param others: rows ``(index, x, lat, length, width)`` [-, m, m, m, m]; the index is returned
    """
    ego_x, ego_lat, heading = ego[0], ego[1], ego[2]
    ego_length, ego_width = ego_size
    for index, x, lat, length, width in others:
        dx, dy = x - ego_x, lat - ego_lat
        reach = 0.5 * (ego_length + ego_width + length + width)  # no intersection beyond it on an axis [m]
        if (
            abs(dx) < reach
            and abs(dy) < reach
            and rectangles_intersect(dx, dy, heading, ego_length, ego_width, length, width)
        ):
            return index
    return None


def at_fault(
    ego_x: float, ego_lat: float, hitter_x: float, hitter_lat: float, lane_width: float, ego_width: float
) -> bool:
    """Whether a collision is the ego's: it is not when rear-ended while its body lies wholly in the
    hitter's lane (centres at ``*_x`` [m]; ``hitter_lat`` the centre of the hitter's lane [m])."""
    behind = hitter_x < ego_x
    inside = abs(ego_lat - hitter_lat) <= 0.5 * (lane_width - ego_width) + 1e-6
    return not (behind and inside)
