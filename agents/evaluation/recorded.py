"""Recorded traffic against the agents: per situation, the recorded driver's lane change next to
each agent's time to goal (``summary.md`` and ``report.html`` show this table).

A record of recorded traffic (the ``real`` suite, CommonRoad files) carries the situation's
``reference``: when the recorded lane change starts (its lateral motion begins), its centre
crosses the lane line and it ends (within a quarter lane of the target lane's centre), in seconds
from the situation's start, or a planning problem's goal time interval; and its
``recording_end``, where the recording ends [s] (past it, the vehicles drive as IDM drivers).
"""

from __future__ import annotations

from collections.abc import Sequence

from agents.evaluation.columns import number
from agents.evaluation.statistics import group_order

REFERENCE_NOTE = (
    "Each recorded situation's driver against the agents: the recorded lane change starts (its lateral motion "
    "begins), its centre crosses the lane line, it ends (within a quarter lane of the target lane's centre), in "
    "seconds from the situation's start (– outside the recording; a planning problem gives its goal's time "
    "interval instead). An agent's cell is its time to goal [s] (centred in the target lane in Cruise), or how "
    "its episode ended. The recording ends where its column says [s]: past it, its vehicles drive as IDM drivers "
    "from their last recorded state (the timeline plot hatches that part)."
)
RECORDED_HEADER = "recorded lane change [s] start / crossing / end"
RECORDING_END_HEADER = "recording ends [s]"


def _outcome(metrics: dict) -> str:
    """An agent's cell: its time to goal [s], or how its episode ended."""
    goal = metrics["time_to_goal"]
    if metrics["collision"]:
        crash = f"collision ({metrics['collision_phase']}, {number(metrics['collision_time'], 1)} s)"
        return crash if goal is None else f"{number(goal)}, then {crash}"
    return number(goal) if goal is not None else "no goal"


def _recorded(reference: dict) -> str:
    if "goal_time" in reference:
        return "goal {:.1f}–{:.1f} (planning problem)".format(*reference["goal_time"])
    return " / ".join(number(reference.get(key), 1) for key in ("start", "crossing", "end"))


def reference_rows(records: Sequence[dict]) -> tuple[list[str], list[list[str]]]:
    """The table's header and rows (a row per situation) over the records that carry a reference."""
    records = [r for r in records if "reference" in r]
    agents = sorted({r["agent"] for r in records}, key=lambda a: group_order((a,), ("agent",)))
    cells: dict[tuple[str, str], dict] = {}
    for r in records:
        situation = {"reference": r["reference"], "recording_end": r.get("recording_end")}
        cells.setdefault((r["suite"], r["setting"]), situation)[r["agent"]] = r["metrics"]
    rows = [
        [
            f"{suite}: {setting}",
            _recorded(row["reference"]),
            number(row["recording_end"], 1),
            *(_outcome(row[a]) if a in row else "–" for a in agents),
        ]
        for (suite, setting), row in sorted(cells.items())
    ]
    return ["situation", RECORDED_HEADER, RECORDING_END_HEADER, *agents], rows
