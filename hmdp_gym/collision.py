"""Collisions between the ego's body and the other vehicles': oriented rectangles, separating axes,
each vehicle with its own length and width; and whose fault a collision is.

The geometry is compiled (numba, cached): it runs at every low-level step against every vehicle.
"""

from __future__ import annotations

from numba import njit

from hmdp_gym import elementary


@njit(cache=True)
def _projections_apart(ax, ay, ego_corners, other_corners) -> bool:
    """Whether the two corner sets' projections on axis (ax, ay) are disjoint (touching counts)."""
    p1_min = p1_max = ax * ego_corners[0][0] + ay * ego_corners[0][1]
    p2_min = p2_max = ax * other_corners[0][0] + ay * other_corners[0][1]
    for k in range(1, 4):
        p1 = ax * ego_corners[k][0] + ay * ego_corners[k][1]
        p2 = ax * other_corners[k][0] + ay * other_corners[k][1]
        p1_min, p1_max = min(p1_min, p1), max(p1_max, p1)
        p2_min, p2_max = min(p2_min, p2), max(p2_max, p2)
    return p1_max <= p2_min or p2_max <= p1_min


@njit(cache=True)
def _corners(cx, cy, c, s, half_l, half_w):
    """The corners of a rectangle centred at (cx, cy), rotated by the angle of cosine c and sine s."""
    return (
        (cx + (c * half_l - s * half_w), cy + (s * half_l + c * half_w)),
        (cx + (c * half_l - s * -half_w), cy + (s * half_l + c * -half_w)),
        (cx + (c * -half_l - s * half_w), cy + (s * -half_l + c * half_w)),
        (cx + (c * -half_l - s * -half_w), cy + (s * -half_l + c * -half_w)),
    )


@njit(cache=True)
def rectangles_intersect(dx, dy, heading, ego_length, ego_width, length, width, other_heading=0.0) -> bool:
    """Separating-axis test: the ego's rectangle at the origin rotated by ``heading`` [rad], the
    other's centred at (dx, dy) [m] and rotated by ``other_heading`` [rad]; sizes [m]. Touching is
    no intersection."""
    c, s = elementary.cos(heading), elementary.sin(heading)
    half_l, half_w = 0.5 * ego_length, 0.5 * ego_width
    ego_corners = (
        (c * half_l - s * half_w, s * half_l + c * half_w),
        (c * half_l - s * -half_w, s * half_l + c * -half_w),
        (c * -half_l - s * half_w, s * -half_l + c * half_w),
        (c * -half_l - s * -half_w, s * -half_l + c * -half_w),
    )
    half_l, half_w = 0.5 * length, 0.5 * width
    if other_heading == 0.0:  # along the road: its own axes are the road's
        oc, os = 1.0, 0.0
        other_corners = (
            (dx + half_l, dy + half_w),
            (dx + half_l, dy + -half_w),
            (dx + -half_l, dy + half_w),
            (dx + -half_l, dy + -half_w),
        )
    else:
        oc, os = elementary.cos(other_heading), elementary.sin(other_heading)
        other_corners = _corners(dx, dy, oc, os, half_l, half_w)
    for ax, ay in ((oc, os), (-os, oc), (c, s), (-s, c)):
        if _projections_apart(ax, ay, ego_corners, other_corners):
            return False
    return True


@njit(cache=True)
def first_hit(ego, ego_length, ego_width, index, x, lat, heading, length, width) -> int:
    """The first vehicle (its ``index`` entry) whose body intersects the ego's, or -1.

    :param ego: ``[x, lat, heading, speed]`` [m, m, rad, m/s]; ``ego_length``, ``ego_width`` [m]
    :param x, lat, heading, length, width: the vehicles' centres [m], headings [rad] and sizes [m],
        shape ``(n,)``
    """
    for k in range(x.shape[0]):
        dx, dy = x[k] - ego[0], lat[k] - ego[1]
        reach = 0.5 * (ego_length + ego_width + length[k] + width[k])  # no intersection beyond it [m]
        if (
            abs(dx) < reach
            and abs(dy) < reach
            and rectangles_intersect(dx, dy, ego[2], ego_length, ego_width, length[k], width[k], heading[k])
        ):
            return index[k]
    return -1


def at_fault(
    ego_x: float, ego_lat: float, hitter_x: float, hitter_lat: float, lane_width: float, ego_width: float
) -> bool:
    """Whether a collision is the ego's: it is not when rear-ended while its body lies wholly in the
    hitter's lane (centres at ``*_x`` [m]; ``hitter_lat`` the centre of the hitter's lane [m])."""
    behind = hitter_x < ego_x
    inside = abs(ego_lat - hitter_lat) <= 0.5 * (lane_width - ego_width) + 1e-6
    return not (behind and inside)
