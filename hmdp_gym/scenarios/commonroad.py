"""Recorded traffic from CommonRoad scenario files: one scenario of our schema per lane change.

:func:`from_commonroad` reads a file with commonroad-io (the ``commonroad`` extra, imported only
here and only when called), plain or gzipped, and returns a lane-change situation for each planning
problem whose goal lies in a lane next to its initial one and for each lane change of a recorded
vehicle into a neighbouring lane (that vehicle becomes the ego and leaves the traffic). The rules
are the manual's (Scenarios, Real traffic) and the modules':

* :mod:`~hmdp_gym.scenarios.commonroad_road`: lanes, their order across the road, lateral positions;
* :mod:`~hmdp_gym.scenarios.commonroad_tracks`: the recorded vehicles and their lane changes;
* :mod:`~hmdp_gym.scenarios.commonroad_situations`: the kept lanes, the replayed vehicles, the
  horizon and what cannot be extended;
* :mod:`~hmdp_gym.scenarios.commonroad_notes`: what is left out, and why.

What cannot be mapped is left out, with a note, and the rest of the file is kept.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hmdp_gym.constants import LANE_WIDTH
from hmdp_gym.scenarios.commonroad_notes import ImportNote, Notes, summary
from hmdp_gym.scenarios.commonroad_road import point_at, project_on, read_commonroad
from hmdp_gym.scenarios.commonroad_situations import HORIZON, Recording, shipped_stem

__all__ = [
    "DATA_DIR",
    "HORIZON",
    "ImportNote",
    "NoLaneChangeError",
    "RecordedRoad",
    "from_commonroad",
    "project_on",
    "real_situations",
    "recorded_road",
    "shipped_file",
    "shipped_files",
]

DATA_DIR = Path(__file__).resolve().parent / "data" / "commonroad-ngsim-us101"
"""The shipped recordings: NGSIM US-101 as CommonRoad files, with their licences and provenance."""


class NoLaneChangeError(ValueError):
    """A CommonRoad file holds no lane-change situation that can be mapped."""


def shipped_files() -> list[Path]:
    """The shipped CommonRoad files (``*.xml`` and ``*.xml.gz``), by name."""
    return sorted([*DATA_DIR.glob("*.xml"), *DATA_DIR.glob("*.xml.gz")], key=lambda path: path.name)


def shipped_file(stem: str) -> Path:
    """The shipped file whose situations are named ``<stem>/...``.

    :raises ValueError: no shipped file has that stem
    """
    for path in shipped_files():
        if shipped_stem(path) == stem:
            return path
    raise ValueError(f"{DATA_DIR}: no shipped CommonRoad file {stem!r}")


def real_situations(report: list[str] | None = None, horizon: float = HORIZON) -> list[dict]:
    """Every lane-change situation of the shipped files (the benchmark's ``real`` suite); a file
    without one is a note too."""
    situations = []
    for file in shipped_files():
        try:
            situations += from_commonroad(file, report, horizon)
        except NoLaneChangeError as error:
            Notes(file, report).add("no situation", str(error).removeprefix(f"{file}: "))
    return situations


def from_commonroad(
    path: str | Path, report: list[str] | None = None, horizon: float = HORIZON
) -> list[dict]:
    """The lane-change situations of a CommonRoad file (``.xml`` or ``.xml.gz``), as scenario dicts.

    :param report: a list to append a note to (``<file>: <who>: <why>``) for each thing left out;
        without one, each note is an :class:`ImportNote` warning
    :param horizon: the least duration of a situation from the ego's start [s]
    :raises ValueError: naming the file: not a CommonRoad file, a lanelet vertex that is not a
        finite number; :class:`NoLaneChangeError` if no situation can be mapped, and why
    """
    path = Path(path)
    recording = imported(path, report, horizon)
    if not recording.found:
        why = (
            f"no planning problem has its goal in a lane next to its initial one, and none of its "
            f"{len(recording.scenario.dynamic_obstacles)} recorded vehicles moves into a neighbouring lane "
            "with its change begun inside the recording"
        )
        if recording.notes.made:  # what was there could not be mapped
            why = "nothing that can be mapped: " + "; ".join(summary(recording.notes.made, path))
        raise NoLaneChangeError(f"{path}: no lane change in it: {why}")
    return recording.found


def imported(path: Path, report: list[str] | None = None, horizon: float = HORIZON) -> Recording:
    """A file read and its situations made (``found``), its notes into ``report`` (or warned)."""
    if isinstance(horizon, bool) or not isinstance(horizon, (int, float)) or not 0.0 < horizon < math.inf:
        raise ValueError(f"{path}: horizon: expected a duration > 0 [s], got {horizon!r}")
    recording = _recording(path, Notes(path, report), horizon)
    recording.found = recording.situations()
    return recording


def _recording(path: Path, notes: Notes, horizon: float) -> Recording:
    scenario, problems = read_commonroad(path)
    for lanelet in scenario.lanelet_network.lanelets:
        for side in ("left_vertices", "right_vertices", "center_vertices"):
            if not np.isfinite(getattr(lanelet, side)).all():
                raise ValueError(
                    f"{path}: lanelet {lanelet.lanelet_id}: a {side.split('_')[0]} bound vertex is not a finite number"
                )
    return Recording(path, scenario, problems, notes, horizon)


@dataclass
class RecordedRoad:
    """Where a situation of :func:`from_commonroad` lies in its file: the file's scenario and
    planning problems, the centre lines of the ego's lane and of the target lane ``(points, 2)``
    [m], the target lane's lanelets, the recording step at which the situation starts, and the
    kept lanes' bounds (rightmost first) that map the env's lateral positions back."""

    scenario: object
    problems: object
    lane_centre: np.ndarray
    target_centre: np.ndarray
    target_lanelets: list[int]
    start_step: int
    lefts: list[np.ndarray]
    rights: list[np.ndarray]

    def point(self, x: float, lateral: float) -> tuple[np.ndarray, float]:
        """The position ``[x, y]`` [m] of env coordinates (arc length ``x`` along the ego's lane
        [m], ``lateral`` [m], lane k's centre at k lane widths) and the ego's lane's direction there
        [rad]: the importer's rule backwards, the fraction across lane k between its bounds."""
        here, angle = point_at(self.lane_centre, x)
        k = min(max(math.floor(lateral / LANE_WIDTH + 0.5), 0), len(self.lefts) - 1)
        u = lateral / LANE_WIDTH - k + 0.5
        right, _ = point_at(self.rights[k], project_on(self.rights[k], here)[0])
        left, _ = point_at(self.lefts[k], project_on(self.lefts[k], here)[0])
        return right + u * (left - right), angle


def recorded_road(path: str | Path, name: str, horizon: float = HORIZON) -> RecordedRoad:
    """The road of situation ``name`` (``<file stem>/<id>``) of the CommonRoad file ``path``.

    :raises ValueError: the file has no such situation
    """
    path = Path(path)
    recording = imported(path, [], horizon)
    if name not in recording.placed:
        raise ValueError(f"{path}: no situation {name!r}, expected one of {sorted(recording.placed)}")
    placed = recording.placed[name]
    lanes = recording.lanes
    return RecordedRoad(
        recording.scenario,
        recording.problems,
        lanes.centres[placed.lane],
        lanes.centres[placed.target],
        lanes.ids[placed.target],
        placed.start,
        [lanes.lefts[lane] for lane in placed.kept],
        [lanes.rights[lane] for lane in placed.kept],
    )
