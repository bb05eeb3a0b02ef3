"""The columns of the benchmark's tables, in plain words, and the glossary of every metric.

One list per table: :data:`SUMMARY_COLUMNS` (per agent x suite, ``summary.md`` and
``report.html``), :data:`SETTING_COLUMNS` (per agent x setting) and :data:`TERMINAL_COLUMNS`
(the compact table printed at the end of a run). A column reads summary rows of
:func:`agents.evaluation.statistics.summarise`; one whose keys no row has is left out, so a table
shows what the run measured. :data:`EPISODE_METRICS` explains each metric of an episode
(``info["metrics"]``, ``episodes.jsonl``).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

from agents.evaluation.statistics import phase_column
from hmdp_gym.metrics import COLLISION_PHASES


def number(value: float | None, digits: int = 2, unit: str = "") -> str:
    """``value`` with ``digits`` decimals and a unit; "–" if undefined, "∞" if infinite."""
    if value is None:
        return "–"
    if math.isinf(value):
        return "∞"
    return f"{value:.{digits}f}{' ' + unit if unit else ''}"


def mean_std(mean: float | None, std: float | None, digits: int = 2) -> str:
    """``mean ± std`` (the std left out when undefined)."""
    return number(mean, digits) if std is None else f"{number(mean, digits)} ± {number(std, digits)}"


def rate_interval(row: dict, key: str) -> str:
    """A rate with its 95% Wilson interval, in percent: ``1.5% [1.0, 2.2]``."""
    return f"{100 * row[key]:.1f}% [{100 * row[f'{key}_low']:.1f}, {100 * row[f'{key}_high']:.1f}]"


@dataclass(frozen=True)
class Column:
    """One column of a summary table.

    :param header: its name, in plain words with the unit
    :param cell: the text of a row's cell
    :param keys: the summary keys it reads (the column is shown if any row has the first)
    :param meaning: what it means, for the glossary
    """

    header: str
    cell: Callable[[dict], str]
    keys: tuple[str, ...]
    meaning: str


def shown(columns: Sequence[Column], rows: Sequence[dict]) -> list[Column]:
    """The columns whose first key some row has."""
    return [c for c in columns if any(c.keys[0] in row for row in rows)]


AGENT = Column("agent", lambda r: r["agent"], ("agent",), "the decision maker (hmdp-benchmark --list)")
SUITE = Column("suite", lambda r: r["suite"], ("suite",), "the family of scenarios")
SETTING = Column(
    "setting", lambda r: r["setting"], ("setting",), "traffic setting, adversarial kind or scenario"
)
EPISODES = Column("episodes", lambda r: str(r["episodes"]), ("episodes",), "episodes in the row")
COLLISIONS = Column(
    "collisions (at fault)",
    lambda r: f"{r['collisions']} ({r['collisions_at_fault']})",
    ("collisions", "collisions_at_fault"),
    "episodes that ended in a collision; in brackets those where the ego was at fault, i.e. not "
    "rear-ended while lying wholly in the lane of the vehicle that hit it, nor hit by a vehicle "
    "changing lanes while the ego was not",
)
PHASES = Column(
    "collisions before / during / after the change",
    lambda r: " / ".join(str(r[phase_column(p)]) for p in COLLISION_PHASES),
    tuple(phase_column(p) for p in COLLISION_PHASES),
    "the collisions by when they happened: before the lane change began, during it (a lane change or "
    "return in progress, or the ego's body over the lane line), after the goal (in the post-goal window, "
    "the ego driven by a car-following model)",
)
COLLISION_RATE = Column(
    "collision rate [95% CI]",
    lambda r: rate_interval(r, "collision_rate"),
    ("collision_rate",),
    "share of episodes with a collision, with its 95% Wilson confidence interval",
)
SUCCESS = Column(
    "success [95% CI]",
    lambda r: rate_interval(r, "success_rate"),
    ("success_rate",),
    "share of episodes that reached the goal (Cruise in the target lane, lane change complete) "
    "without a collision, with its 95% Wilson confidence interval",
)
TIME_TO_GOAL = Column(
    "time to goal [s]",
    lambda r: mean_std(r["time_to_goal_mean"], r["time_to_goal_std"]),
    ("time_to_goal_mean",),
    "seconds from the start to the goal, mean ± standard deviation over the successful episodes",
)
CLOSEST_GAP = Column(
    "closest gap [m] mean / worst",
    lambda r: f"{number(r['min_gap_mean'], 1)} / {number(r['min_gap_worst'], 1)}",
    ("min_gap_mean", "min_gap_worst"),
    "smallest bumper-to-bumper gap to the obstacle ahead (Or) or the target-lane vehicles ahead "
    "(Og) and behind (Ob) while the ego's body overlaps their lane; the mean over episodes of "
    "each episode's smallest, and the smallest of all (negative: side by side, overlapping)",
)
MIN_TTC = Column(
    "min TTC [s] median / worst",
    lambda r: f"{number(r['min_ttc_median'])} / {number(r['min_ttc_worst'])}",
    ("min_ttc_median", "min_ttc_worst"),
    "smallest time to collision (gap / closing speed) to a vehicle in a lane the ego overlaps; "
    "median over episodes (∞: never closing on anything) and the smallest of all",
)
RSS = Column(
    "below safe distance [s]",
    lambda r: number(r["rss_seconds_mean"]),
    ("rss_seconds_mean",),
    "seconds per episode spent closer to a vehicle than the RSS safe distance (Shalev-Shwartz et "
    "al.: the follower reacts in 0.5 s, brakes at 4 m/s², the leader at up to 8 m/s²), mean",
)
ABORTS = Column(
    "aborts",
    lambda r: number(r["aborts_mean"]),
    ("aborts_mean",),
    "lane changes abandoned (a Return to the original lane) per episode, mean",
)
JERK = Column(
    "max jerk [m/s³]",
    lambda r: number(r["max_jerk_mean"], 1),
    ("max_jerk_mean",),
    "largest change of the ego's longitudinal acceleration per second in an episode, mean",
)
COST = Column(
    "cost J",
    lambda r: mean_std(r["cost_mean"], r["cost_std"], 1),
    ("cost_mean",),
    "the HMDP's cost summed over the decisions (per 0.4 s: Cruise before the goal 1, Braking 3, "
    "lane change 2, Acceleration 10, Return 5, Cruise at the goal 0), mean ± standard deviation",
)
DECISION_TIME = Column(
    "decision time [ms] mean / p99",
    lambda r: f"{number(r['decision_time_mean_ms'])} / {number(r['decision_time_p99_ms'])}",
    ("decision_time_mean_ms", "decision_time_p99_ms"),
    "wall-clock time the agent took per decision on this machine: mean and 99th percentile",
)
SCORE = Column(
    "score (nuPlan-style)",
    lambda r: number(r["score_mean"], 3),
    ("score_mean",),
    "closed-loop score in nuPlan's style, mean over episodes, each in [0, 1]: "
    "(no at-fault collision) x (progress >= 0.2) x (5 progress + 5 TTC-within-bound + 2 comfortable) / 12, "
    "where progress = 2.8 s (the quickest lane change) / time to goal, capped at 1, 0 without the goal; "
    "TTC within bound = the episode's smallest TTC is at least 0.95 s (or never defined); comfortable = "
    "max |longitudinal jerk| <= 4.13 m/s³ and max |lateral acceleration| <= 4.89 m/s² (nuPlan's thresholds; "
    "nuPlan's drivable-area, direction and speed-limit terms do not apply on this road; agents/evaluation/score.py)",
)
CRIME_TTC = Column(
    "TTC, CriMe [s] median / worst",
    lambda r: f"{number(r['crime_ttc_min_median'])} / {number(r['crime_ttc_min_worst'])}",
    ("crime_ttc_min_median", "crime_ttc_min_worst"),
    "commonroad-crime's time-to-collision (constant accelerations, every vehicle, every 0.1 s) on the episode "
    "exported to CommonRoad: each episode's smallest, median over episodes (∞: never closing) and the smallest of all",
)
CRIME_THW = Column(
    "time headway, CriMe [s] median / worst",
    lambda r: f"{number(r['crime_thw_min_median'])} / {number(r['crime_thw_min_worst'])}",
    ("crime_thw_min_median", "crime_thw_min_worst"),
    "commonroad-crime's time headway to the vehicle ahead in the ego's lanelet, at every decision: each episode's "
    "smallest, median over episodes (∞: nothing ahead) and the smallest of all",
)
CRIME_DECELERATION = Column(
    "required deceleration, CriMe [m/s²] mean / worst",
    lambda r: (
        f"{number(r['crime_required_deceleration_max_mean'])} / {number(r['crime_required_deceleration_max_worst'])}"
    ),
    ("crime_required_deceleration_max_mean", "crime_required_deceleration_max_worst"),
    "commonroad-crime's required longitudinal deceleration to avoid a crash (a_long_req), at every decision: each "
    "episode's largest, mean over episodes and the largest of all",
)
CRIME_EXPOSURE = Column(
    "TET [s] / TIT [s²], CriMe, mean",
    lambda r: f"{number(r['crime_tet_mean'])} / {number(r['crime_tit_mean'])}",
    ("crime_tet_mean", "crime_tit_mean"),
    "commonroad-crime's time exposed to a TTC at or below τ = 2 s (TET) and the TTC shortfall below τ integrated "
    "over time (TIT), for the worst vehicle of each episode, mean over episodes",
)
CRIME_PET = Column(
    "PET, CriMe [s] worst",
    lambda r: number(r["crime_pet_min_worst"]),
    ("crime_episodes", "crime_pet_min_worst"),
    "commonroad-crime's post-encroachment time, smallest of all; crime defines it at intersections only, so on "
    "this road it is ∞ (–)",
)
WORST_TTC = Column(
    "min TTC [s] worst",
    lambda r: number(r["min_ttc_worst"]),
    ("min_ttc_worst",),
    "the smallest time to collision of all episodes in the row",
)

SUMMARY_COLUMNS = [
    AGENT,
    SUITE,
    EPISODES,
    COLLISIONS,
    PHASES,
    COLLISION_RATE,
    SUCCESS,
    TIME_TO_GOAL,
    CLOSEST_GAP,
    MIN_TTC,
    RSS,
    ABORTS,
    JERK,
    COST,
    SCORE,
    CRIME_TTC,
    CRIME_THW,
    CRIME_DECELERATION,
    CRIME_EXPOSURE,
    CRIME_PET,
    DECISION_TIME,
]
SETTING_COLUMNS = [
    AGENT,
    SETTING,
    EPISODES,
    COLLISIONS,
    COLLISION_RATE,
    SUCCESS,
    TIME_TO_GOAL,
    WORST_TTC,
    SCORE,
]


def _percent(row: dict, key: str) -> str:
    return f"{100 * row[key]:.1f}%"


TERMINAL_COLUMNS = [
    AGENT,
    SUITE,
    EPISODES,
    Column(
        "collisions",
        lambda r: f"{r['collisions']} ({_percent(r, 'collision_rate')})",
        ("collisions",),
        COLLISIONS.meaning,
    ),
    Column("success", lambda r: _percent(r, "success_rate"), ("success_rate",), SUCCESS.meaning),
    Column(
        "time to goal",
        lambda r: number(r["time_to_goal_mean"], 1, "s"),
        ("time_to_goal_mean",),
        TIME_TO_GOAL.meaning,
    ),
    Column(
        "closest gap", lambda r: number(r["min_gap_worst"], 1, "m"), ("min_gap_worst",), CLOSEST_GAP.meaning
    ),
    Column(
        "decision time",
        lambda r: number(r["decision_time_mean_ms"], 1, "ms"),
        ("decision_time_mean_ms",),
        DECISION_TIME.meaning,
    ),
]
"""The compact table: counts and rates, mean time to goal, the worst gap, the mean decision time."""

EPISODE_METRICS = {
    "collision": "the ego's body touched another vehicle's (the episode ends there)",
    "collision_at_fault": "a collision other than being rear-ended while lying wholly in the hitter's lane, "
    "or being hit by a vehicle changing lanes while the ego was not (nuPlan's rule for a cut-in)",
    "collision_time": "when the collision happened [s]; none without one",
    "collision_with": "the name of the vehicle the ego collided with (Or, Og, Ob or the scenario's name)",
    "collision_phase": "before-change, during-change or after-goal: when in the manoeuvre the collision happened",
    "success": "the goal was reached without a collision",
    "time_to_goal": "seconds from the start to the goal [s]; none without success",
    "aborts": "lane changes abandoned: decisions that Return to the original lane",
    "min_ttc": "smallest time to collision [s] to a closing vehicle in a lane the ego overlaps; none if never closing",
    "rss_seconds": "seconds spent closer to a vehicle than the RSS safe distance [s]",
    "max_jerk": "largest |change of longitudinal acceleration| per second [m/s³]",
    "max_lateral_acceleration": "largest |lateral acceleration| of the ego [m/s²]",
    "mean_speed": "the ego's mean speed [m/s]",
    "cost": "the HMDP cost J summed over the decisions",
    "min_gap_rear_during_change": "smallest bumper gap [m] to the target-lane vehicle behind while the ego is over the lane line",
    "duration": "simulated seconds until the episode ended [s]",
    "after_goal_time": "seconds simulated after the goal (the post-goal window) [s]; none without the goal",
    "after_goal_min_gap": "smallest bumper gap [m] to a vehicle in a lane the ego overlaps, after the goal",
    "after_goal_min_ttc": "smallest time to collision [s] after the goal; none if never closing",
    "min_gap_Or": "smallest bumper gap [m] to Or, the nearest vehicle ahead in the ego's original lane (the obstacle)",
    "min_gap_Og": "smallest bumper gap [m] to Og, the nearest vehicle ahead in the target lane, while the ego overlaps that lane",
    "min_gap_Ob": "smallest bumper gap [m] to Ob, the nearest vehicle behind in the target lane, while the ego overlaps that lane",
}
"""Every metric of an episode (``info["metrics"]``), in plain words with its unit."""

CRIME_MEASURES = {
    "crime_ttc_min": "commonroad-crime's smallest time-to-collision [s] of the episode exported to CommonRoad",
    "crime_thw_min": "commonroad-crime's smallest time headway [s], at the decisions",
    "crime_required_deceleration_max": "commonroad-crime's largest required longitudinal deceleration [m/s²], at the decisions",
    "crime_pet_min": "commonroad-crime's post-encroachment time [s]; none: crime defines it at intersections only",
    "crime_tet": "commonroad-crime's time exposed to a TTC <= 2 s [s], worst vehicle",
    "crime_tit": "commonroad-crime's time-integrated TTC shortfall below 2 s [s²], worst vehicle",
    "crime_undefined": "evaluations commonroad-crime could not make (the ego on no lanelet, say): undefined",
}
"""commonroad-crime's measures of an episode (``record["crime"]`` with ``hmdp-benchmark --crime``:
:mod:`agents.evaluation.criticality`), in plain words with their units."""


def glossary() -> dict[str, str]:
    """Every summary column's header and meaning, in table order, each once."""
    entries: dict[str, str] = {}
    for column in [*SUMMARY_COLUMNS, *SETTING_COLUMNS]:
        entries.setdefault(column.header, column.meaning)
    return entries
