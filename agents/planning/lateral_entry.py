"""Which vehicles may enter the ego's two lanes, and from when: the lateral assumptions of
:class:`agents.planning.safety.SafetyAssumptions` as rows of :class:`~agents.planning.safety.WorstCase`.

A vehicle's body is in a lane when it overlaps it (:meth:`hmdp_gym.observation.Scene.in_lanes`).
A vehicle next to lane L (frame lane 0, the ego's, or 1, the target) but not in it may come in:

* **seen moving**: its sensed lateral speed towards L exceeds ``sensed_lateral_speed``: from now
  on it moves sideways at most at ``lateral_speed``, so its body is not in L before
  ``d / lateral_speed`` (d: the lateral distance of its body to L) — a row in L from then;
* **not seen moving**, in a lane beside the ego's two (frame lane -1 or 2; a vehicle of lanes 0
  and 1 changes lanes only seen moving): it may begin a lane change into L, along the quintic
  path of at least ``shortest_lane_change`` per lane width (the shortest a car drives within its
  lateral acceleration), so its body is not in L before that path has covered d — a row in L
  from then. With a finite ``entrant_reaction`` (off by default) it is a rational entrant: it
  does not begin where it would come too close to the ego lengthwise while the ego's body is in
  L or, after the entrant's reaction time, moving into it — the check follows which rows may
  have begun (:func:`agents.planning.fail_safe_kernels.entrant_starts`).

Either counts only while the ego changes lanes: a vehicle that changes into a lane the ego keeps
is the one cutting in, responsible for the gap it takes while it changes (the env's fault rule,
nuPlan's); once its body is in the lane it is a vehicle of that lane, which the next decision
checks as any other. Rows that enter are not trusted to react to the ego (they are never
followers), and the ego's low level does not brake for them before they are there (they are
left out of its leaders).
"""

from __future__ import annotations

import numpy as np

from hmdp_gym.constants import VEHICLE_WIDTH
from hmdp_gym.lateral import quintic
from hmdp_gym.observation import Scene


def quintic_inverse(fraction: float) -> float:
    """The s in [0, 1] at which the quintic lane-change shape has covered ``fraction`` of its way."""
    low, high = 0.0, 1.0
    for _ in range(40):
        mid = 0.5 * (low + high)
        if quintic(mid) < fraction:
            low = mid
        else:
            high = mid
    return low


def entering_rows(scene: Scene, lane_width: float, assumptions, dt: float) -> tuple[np.ndarray, ...]:
    """The rows of the vehicles of ``scene`` that may enter lanes 0 and 1 (see the module).

    :return: the vehicle's index in ``scene``, the lane entered, the first grid index at which it
        may be there and whether it is an unseen start, each ``(m,)``
    """
    s = assumptions
    n = len(scene.dx)
    widths = np.full(n, VEHICLE_WIDTH) if scene.others_width is None else scene.others_width
    sideways = np.zeros(n) if scene.others_lateral_speed is None else scene.others_lateral_speed
    y = scene.lat + scene.dy  # centres in the frame [m]
    index, lanes, first, unseen = [], [], [], []
    for lane in (0, 1):
        centre, half_lane = lane * lane_width, 0.5 * lane_width
        for i in range(n):
            half = 0.5 * widths[i]
            if y[i] < centre:
                gap, towards = (centre - half_lane) - (y[i] + half), sideways[i]
            else:
                gap, towards = (y[i] - half) - (centre + half_lane), -sideways[i]
            if gap <= 0.0 or gap >= lane_width:  # in the lane already, or not next to it
                continue
            moving = towards > s.sensed_lateral_speed
            if not moving and 0 <= round(y[i] / lane_width) <= 1:
                continue  # a vehicle of the ego's two lanes changes lanes only seen moving
            if moving:
                t_in = gap / s.lateral_speed
            else:  # a quintic from rest to the lane's centre, at the shortest duration per lane width
                way = abs(centre - y[i])
                t_in = s.shortest_lane_change * (way / lane_width) * quintic_inverse(gap / way)
            index.append(i)
            lanes.append(lane)
            first.append(int(np.floor(t_in / dt + 1e-9)))
            unseen.append(not moving)
    return (
        np.array(index, dtype=np.int64),
        np.array(lanes, dtype=np.int64),
        np.array(first, dtype=np.int64),
        np.array(unseen, dtype=np.bool_),
    )
