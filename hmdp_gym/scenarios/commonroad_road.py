"""The road of a CommonRoad file: its lanes, their order across the carriageway, and where a
recorded position lies on them (needs commonroad-io, imported only when a file is read).

* A **lane** is lanelets chained by their successors. Two lanes are **neighbours** where a lanelet
  of one has a lanelet of the other as its left or right neighbour, in the same direction.
* A **strip** is lanes chained by unique right and left neighbours, numbered from its rightmost
  lane (0) leftwards; a lane with two different neighbours on one side ends its strip there.
* A position is in the lane whose lanelets hold it (the one with the nearer centre line if two
  do); its **lateral position** ``Y`` [lanes] is its lane's number in its strip plus ``u - 0.5``,
  ``u`` the fraction of the way from the lane's right bound to its left bound (its distance to the
  right bound over the sum of its distances to both bounds), so a lane's centre is a whole number,
  its bounds half ones, and ``Y`` is continuous from a lane into its neighbour.

Projections are written as elementwise products and sums in a fixed order, so that the result is
the same on every machine.
"""

from __future__ import annotations

import gzip
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hmdp_gym import elementary

MAX_LANES = 5
"""The most lanes a situation keeps (the schema's ``lanes_count``)."""


def read_commonroad(path: Path):
    """``(scenario, planning problems)`` of a CommonRoad XML file, plain or gzipped (``.gz``).

    :raises ValueError: naming the file: missing, not a CommonRoad scenario file
    """
    if not path.is_file():
        raise ValueError(f"{path}: no such CommonRoad file")
    from commonroad.common.file_reader import CommonRoadFileReader
    from commonroad.common.util import FileFormat

    try:
        data = gzip.decompress(path.read_bytes()) if path.suffix == ".gz" else path.read_bytes()
        return CommonRoadFileReader(data, FileFormat.XML).open()
    except Exception as error:  # the reader raises whatever its XML parser met
        raise ValueError(
            f"{path}: not a CommonRoad scenario file ({type(error).__name__}: {error})"
        ) from None


def project_points(line: np.ndarray, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(arc length [m], signed offset [m], > 0 to the left) of points ``(n, 2)`` on a polyline
    ``(m, 2)``: on its first nearest segment, the point's foot clamped to the segment (the first
    and the last segment extended beyond the line's ends, so a point before its start has a
    negative arc length)."""
    x0, y0 = line[:-1, 0], line[:-1, 1]
    sx, sy = line[1:, 0] - x0, line[1:, 1] - y0
    length = np.sqrt(sx * sx + sy * sy)
    start = np.empty(len(length))
    travelled = 0.0
    for i, segment in enumerate(length.tolist()):  # arc length at each segment's start, in order
        start[i] = travelled
        travelled += segment
    rx = points[:, :1] - x0  # (n, m)
    ry = points[:, 1:2] - y0
    low, high = np.zeros(len(length)), np.ones(len(length))
    low[0], high[-1] = -np.inf, np.inf
    s = np.clip((rx * sx + ry * sy) / np.maximum(length * length, 1e-12), low, high)
    dx, dy = rx - s * sx, ry - s * sy
    nearest = np.argmin(dx * dx + dy * dy, axis=1)
    rows = np.arange(len(points))
    dx, dy = dx[rows, nearest], dy[rows, nearest]
    side = sx[nearest] * ry[rows, nearest] - sy[nearest] * rx[rows, nearest]
    offset = np.copysign(np.sqrt(dx * dx + dy * dy), side)
    return start[nearest] + s[rows, nearest] * length[nearest], offset


def project_on(centre: np.ndarray, point) -> tuple[float, float]:
    """(arc length [m], signed lateral offset [m], > 0 to the left) of one point on a centre line."""
    arc, offset = project_points(np.asarray(centre, dtype=float), np.asarray([point], dtype=float))
    return float(arc[0]), float(offset[0])


def point_at(line: np.ndarray, s: float) -> tuple[np.ndarray, float]:
    """The point at arc length ``s`` [m] of a polyline (clamped to it) and its direction [rad]."""
    points = line.tolist()
    start = 0.0
    for i in range(len(points) - 1):
        (x0, y0), (x1, y1) = points[i], points[i + 1]
        length = elementary.hypot(x1 - x0, y1 - y0)
        if s <= start + length or i == len(points) - 2:
            u = min(max((s - start) / max(length, 1e-12), 0.0), 1.0)
            return np.array([x0 + u * (x1 - x0), y0 + u * (y1 - y0)]), elementary.atan2(y1 - y0, x1 - x0)
        start += length
    raise ValueError("a polyline needs at least two points")


def _joined(network, chain: list[int], side: str) -> np.ndarray:
    """A lane's polyline (``center``, ``left`` or ``right`` vertices) over its lanelets ``(m, 2)``."""
    parts = [getattr(network.find_lanelet_by_id(i), f"{side}_vertices") for i in chain]
    return np.vstack([parts[0]] + [part[1:] for part in parts[1:]]).astype(float)


@dataclass
class Lanes:
    """The lanes of a road: ``ids[lane]`` its lanelets, ``of[lanelet id]`` its lane, its polylines
    ``(points, 2)`` [m], and each lane's strip and number in it (0 its rightmost lane)."""

    ids: list[list[int]]
    of: dict[int, int]
    centres: list[np.ndarray]
    lefts: list[np.ndarray]
    rights: list[np.ndarray]
    neighbours: set[tuple[int, int]]  # ordered pairs of neighbouring lanes
    strips: list[list[int]]  # each strip's lanes, rightmost first
    place: dict[int, tuple[int, int]]  # lane -> (strip, number in it)

    @classmethod
    def build(cls, network) -> Lanes:
        ids, of = [], {}
        for head in sorted((x for x in network.lanelets if not x.predecessor), key=lambda x: x.lanelet_id):
            chain, lanelet = [], head
            while lanelet is not None and lanelet.lanelet_id not in of:
                of[lanelet.lanelet_id] = len(ids)
                chain.append(lanelet.lanelet_id)
                lanelet = network.find_lanelet_by_id(lanelet.successor[0]) if lanelet.successor else None
            ids.append(chain)
        left: dict[int, set[int]] = {}
        right: dict[int, set[int]] = {}
        for lanelet in network.lanelets:
            for adjacent, same, sides in ((lanelet.adj_left, lanelet.adj_left_same_direction, left),
                                          (lanelet.adj_right, lanelet.adj_right_same_direction, right)):  # fmt: skip
                if adjacent is not None and same and adjacent in of and lanelet.lanelet_id in of:
                    sides.setdefault(of[lanelet.lanelet_id], set()).add(of[adjacent])
        neighbours = {(a, b) for a, bs in (left | right).items() for b in bs}
        neighbours |= {(right_, left_) for left_, right_ in neighbours}
        strips, place = _strips(len(ids), left, right)
        return cls(
            ids, of, *(([_joined(network, chain, side) for chain in ids]) for side in ("center", "left", "right")),
            neighbours, strips, place,
        )  # fmt: skip

    def lateral(self, lane: int, points: np.ndarray) -> np.ndarray:
        """``Y`` [lanes] of points ``(n, 2)`` in ``lane``: its number in its strip plus ``u - 0.5``."""
        _, to_right = project_points(self.rights[lane], points)
        _, to_left = project_points(self.lefts[lane], points)
        across = np.maximum(to_right - to_left, 1e-9)  # the lane's width through the point [m]
        u = np.clip(to_right / across, 0.0, 1.0)
        return self.place[lane][1] + (u - 0.5)

    def window(self, lane: int) -> list[int]:
        """The lanes kept around ``lane``: up to :data:`MAX_LANES` consecutive ones of its strip,
        centred on it as far as the strip's edges allow, rightmost first."""
        strip, number = self.place[lane]
        lanes = self.strips[strip]
        first = min(max(number - MAX_LANES // 2, 0), max(len(lanes) - MAX_LANES, 0))
        return lanes[first : first + MAX_LANES]


def _strips(count: int, left: dict, right: dict) -> tuple[list[list[int]], dict[int, tuple[int, int]]]:
    """Lanes chained by unique neighbours: each strip rightmost first, and each lane's place."""

    def unique(sides: dict, lane: int) -> int | None:
        found = sides.get(lane, set())
        return next(iter(found)) if len(found) == 1 else None

    strips: list[list[int]] = []
    place: dict[int, tuple[int, int]] = {}
    for lane in range(count):
        if lane in place:
            continue
        rightmost, seen = lane, {lane}
        while (step := unique(right, rightmost)) is not None and step not in seen and step not in place:
            rightmost = step
            seen.add(step)
        strip, current = [], rightmost
        while current is not None and current not in place:
            place[current] = (len(strips), len(strip))
            strip.append(current)
            step = unique(left, current)
            current = step if step is not None and unique(right, step) == current else None
        strips.append(strip)
    return strips, place


def lanes_at(network, lanes: Lanes, points: np.ndarray) -> list[int | None]:
    """The lane holding each point ``(n, 2)``, or None (off the road); on a shared bound, the lane
    whose centre line is nearer."""
    found = network.find_lanelet_by_position([p for p in points]) if len(points) else []
    result: list[int | None] = []
    for point, lanelets in zip(points, found, strict=True):
        held = sorted({lanes.of[i] for i in lanelets if i in lanes.of})
        if len(held) > 1:
            held = [min(held, key=lambda lane: abs(project_on(lanes.centres[lane], point)[1]))]
        result.append(held[0] if held else None)
    return result


def lane_end(lanes: Lanes, lane: int, reference: int) -> float:
    """Where ``lane``'s recorded lanelets end, as arc length along lane ``reference`` [m]."""
    return project_on(lanes.centres[reference], lanes.centres[lane][-1])[0]
