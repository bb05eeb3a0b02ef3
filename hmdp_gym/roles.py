"""Roles of the surrounding vehicles (the manual, docs/hmdp.md), found from positions at every instant.

Or: nearest vehicle ahead in the original (right) lane; Og / Ob: nearest vehicle ahead / behind
in the target (left) lane. "Ahead" means the vehicle's centre is at or ahead of the ego's. The
search is a compiled kernel (numba, cached): the metrics and the env's info run it every step.
"""

from __future__ import annotations

import numpy as np
from numba import njit

ROLES = ("Or", "Og", "Ob")
ROLE_LANES = {"Or": 0, "Og": 1, "Ob": 1}


@njit(cache=True)
def role_slots(x, ego_x, lanes) -> tuple[int, int, int]:
    """Indices of Or, Og and Ob (-1: none; ties go to the lowest index).

    :param x: the vehicles' centres along the road [m], shape ``(n,)``; ``ego_x`` the ego's [m]
    :param lanes: lane of each vehicle (0 right, 1 left), shape ``(n,)``
    """
    best_or, best_og, best_ob = -1, -1, -1
    for i in range(x.shape[0]):
        d = x[i] - ego_x
        if d >= 0.0:
            if lanes[i] == 0 and (best_or < 0 or d < x[best_or] - ego_x):
                best_or = i
            if lanes[i] == 1 and (best_og < 0 or d < x[best_og] - ego_x):
                best_og = i
        elif d < 0.0 and lanes[i] == 1 and (best_ob < 0 or d > x[best_ob] - ego_x):
            best_ob = i
    return best_or, best_og, best_ob


def role_indices(dx, lanes) -> dict[str, int | None]:
    """Index of the vehicle playing each role, or None (:func:`role_slots`; lists work too).

    :param dx: centre-to-centre longitudinal offsets, other minus ego [m], shape ``(n,)``
    """
    slots = role_slots(np.asarray(dx, dtype=float), 0.0, np.asarray(lanes, dtype=np.int64))
    return {role: None if slot < 0 else slot for role, slot in zip(ROLES, slots, strict=True)}


def role_gaps(dx, lanes, reach) -> dict[str, float | None]:
    """Bumper-to-bumper gap to each role's vehicle [m] (negative if bodies overlap), or None.

    :param reach: centre-to-centre distance at which each vehicle's bumper touches the ego's,
        (ego length + its length) / 2 [m], shape ``(n,)``
    """
    gaps: dict[str, float | None] = {}
    for role, index in role_indices(dx, lanes).items():
        gaps[role] = None if index is None else float(abs(dx[index]) - reach[index])
    return gaps
