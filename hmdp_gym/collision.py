"""Collision test between the ego's body and another vehicle's: oriented rectangles, separating axes."""

from __future__ import annotations

import math


def rectangles_intersect(dx: float, dy: float, heading: float, length: float, width: float) -> bool:
    """Separating-axis test: ego rectangle at the origin rotated by ``heading``, other axis-aligned."""
    c, s = math.cos(heading), math.sin(heading)
    axes = ((1.0, 0.0), (0.0, 1.0), (c, s), (-s, c))
    half_l, half_w = 0.5 * length, 0.5 * width
    ego_corners = [
        (c * a - s * b, s * a + c * b)
        for a, b in ((half_l, half_w), (half_l, -half_w), (-half_l, half_w), (-half_l, -half_w))
    ]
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
