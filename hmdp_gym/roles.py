"""Roles of the surrounding vehicles (README, The HMDP), found from positions at every instant.

Or: nearest vehicle ahead in the original (right) lane; Og / Ob: nearest vehicle ahead / behind
in the target (left) lane. "Ahead" means the vehicle's centre is at or ahead of the ego's.
"""

from __future__ import annotations

import numpy as np

ROLES = ("Or", "Og", "Ob")
ROLE_LANES = {"Or": 0, "Og": 1, "Ob": 1}


def role_indices(dx: np.ndarray, lanes: np.ndarray) -> dict[str, int | None]:
    """Index of the vehicle playing each role, or None (ties go to the lowest index).

    :param dx: centre-to-centre longitudinal offsets, other minus ego [m], shape ``(n,)``
    :param lanes: lane of each vehicle (0 right, 1 left), shape ``(n,)``
    """
    # A plain loop: with the dozen vehicles of a scenario it is several times faster than numpy.
    dx = dx.tolist() if isinstance(dx, np.ndarray) else list(dx)
    lanes = lanes.tolist() if isinstance(lanes, np.ndarray) else list(lanes)
    ahead_lanes = {role: ROLE_LANES[role] for role in ROLES if role != "Ob"}
    behind_lane = ROLE_LANES["Ob"]
    best: dict[str, int | None] = dict.fromkeys(ROLES)
    for i, (d, lane) in enumerate(zip(dx, lanes, strict=True)):
        if d >= 0.0:
            for role, role_lane in ahead_lanes.items():
                if lane == role_lane and (best[role] is None or d < dx[best[role]]):
                    best[role] = i
        elif d < 0.0 and lane == behind_lane and (best["Ob"] is None or d > dx[best["Ob"]]):
            best["Ob"] = i
    return best


def role_gaps(dx: np.ndarray, lanes: np.ndarray, reach) -> dict[str, float | None]:
    """Bumper-to-bumper gap to each role's vehicle [m] (negative if bodies overlap), or None.

    :param reach: centre-to-centre distance at which each vehicle's bumper touches the ego's,
        (ego length + its length) / 2 [m], shape ``(n,)``
    """
    gaps: dict[str, float | None] = {}
    for role, index in role_indices(dx, lanes).items():
        gaps[role] = None if index is None else float(abs(dx[index]) - reach[index])
    return gaps
