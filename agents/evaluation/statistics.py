"""Statistics over episode records: Wilson intervals and the per-group summary rows.

:func:`wilson_interval` is the one interval of a rate in the package (the benchmark, training's
validation and the reports all use it).
"""

from __future__ import annotations

import math
from collections import defaultdict
from collections.abc import Iterable, Sequence

import numpy as np

from agents import AGENT_NAMES
from agents.evaluation.score import episode_score
from agents.evaluation.tasks import SUITES
from hmdp_gym import scenarios
from hmdp_gym.metrics import COLLISION_PHASES
from hmdp_gym.roles import ROLES

Z_95 = 1.959963984540054  # standard normal quantile of 0.975
SPREAD_METRICS = ("rss_seconds", "aborts", "max_jerk", "max_lateral_acceleration", "mean_speed", "cost")


def wilson_interval(successes: int, trials: int, z: float = Z_95) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion (95 % for the default z); (0, 1) if no trials."""
    if trials <= 0:
        return (0.0, 1.0)
    p = successes / trials
    denominator = 1.0 + z * z / trials
    centre = (p + z * z / (2 * trials)) / denominator
    half = z * math.sqrt(p * (1 - p) / trials + z * z / (4 * trials * trials)) / denominator
    low = 0.0 if successes == 0 else max(0.0, centre - half)
    high = 1.0 if successes == trials else min(1.0, centre + half)
    return (low, high)


def _finite(values: Iterable[float | None]) -> list[float]:
    return [float(v) for v in values if v is not None and math.isfinite(v)]


def _mean(values: Iterable[float | None]) -> float | None:
    values = _finite(values)
    return float(np.mean(values)) if values else None


def _std(values: Iterable[float | None]) -> float | None:
    """Sample standard deviation of the finite values (None for fewer than two)."""
    values = _finite(values)
    return float(np.std(values, ddof=1)) if len(values) > 1 else None


def _min(values: Iterable[float | None]) -> float | None:
    values = _finite(values)
    return min(values) if values else None


def episode_min_gap(metrics: dict) -> float | None:
    """Smallest bumper gap [m] to any role over the episode (None if no role was ever present)."""
    return _min(metrics.get(f"min_gap_{role}") for role in ROLES)


def _median_with_inf(values: Iterable[float | None]) -> float | None:
    """Median where None (never closing on anything) counts as +inf."""
    values = [math.inf if v is None else float(v) for v in values]
    return float(np.median(values)) if values else None


def summarise(records: Sequence[dict], by: Sequence[str] = ("agent", "suite")) -> list[dict]:
    """One row of statistics per group of records (grouped by the fields ``by``), in key order."""
    groups: dict[tuple, list[dict]] = defaultdict(list)
    for record in sorted(records, key=lambda r: r["key"]):
        groups[tuple(record[field] for field in by)].append(record)
    rows = []
    for group, members in sorted(groups.items(), key=lambda item: group_order(item[0], by)):
        metrics = [r["metrics"] for r in members]
        n = len(members)
        collisions = sum(bool(m["collision"]) for m in metrics)
        at_fault = sum(bool(m["collision_at_fault"]) for m in metrics)
        successes = sum(bool(m["success"]) for m in metrics)
        c_low, c_high = wilson_interval(collisions, n)
        s_low, s_high = wilson_interval(successes, n)
        times = [t for r in members for t in r.get("timing", {}).get("decision_time_s", [])]
        row = dict(zip(by, group, strict=True))
        row.update(
            episodes=n,
            collisions=collisions,
            collisions_at_fault=at_fault,
            collision_rate=collisions / n,
            collision_rate_low=c_low,
            collision_rate_high=c_high,
            successes=successes,
            success_rate=successes / n,
            success_rate_low=s_low,
            success_rate_high=s_high,
            time_to_goal_mean=_mean(m["time_to_goal"] for m in metrics if m["success"]),
            min_gap_mean=_mean(episode_min_gap(m) for m in metrics),
            min_gap_worst=_min(episode_min_gap(m) for m in metrics),
            min_gap_rear_during_change_mean=_mean(m["min_gap_rear_during_change"] for m in metrics),
            min_gap_rear_during_change_worst=_min(m["min_gap_rear_during_change"] for m in metrics),
            min_ttc_median=_median_with_inf(m["min_ttc"] for m in metrics),
            min_ttc_mean=_mean(m["min_ttc"] for m in metrics),
            min_ttc_worst=_min(m["min_ttc"] for m in metrics),
            rss_seconds_mean=_mean(m["rss_seconds"] for m in metrics),
            aborts_mean=_mean(m["aborts"] for m in metrics),
            aborts_total=sum(int(m["aborts"]) for m in metrics),
            max_jerk_mean=_mean(m["max_jerk"] for m in metrics),
            max_lateral_acceleration_mean=_mean(m["max_lateral_acceleration"] for m in metrics),
            mean_speed=_mean(m["mean_speed"] for m in metrics),
            cost_mean=_mean(m["cost"] for m in metrics),
            score_mean=_mean(episode_score(m) for m in metrics),
            decision_time_mean_ms=1e3 * float(np.mean(times)) if times else None,
            decision_time_p99_ms=1e3 * float(np.percentile(times, 99)) if times else None,
        )
        for phase in COLLISION_PHASES:
            row[phase_column(phase)] = sum(m.get("collision_phase") == phase for m in metrics)
        for role in ROLES:
            row[f"min_gap_{role}_worst"] = _min(m[f"min_gap_{role}"] for m in metrics)
        spread = {
            "time_to_goal": [m["time_to_goal"] for m in metrics if m["success"]],
            "min_gap": [episode_min_gap(m) for m in metrics],
            "min_ttc": [m["min_ttc"] for m in metrics],
            **{key: [m[key] for m in metrics] for key in SPREAD_METRICS},
        }
        for key, values in spread.items():
            row[f"{key}_std"] = _std(values)
        row.update(_crime_statistics([r["crime"] for r in members if "crime" in r]))
        rows.append(row)
    return rows


def _crime_statistics(measures: Sequence[dict]) -> dict:
    """commonroad-crime's measures over the episodes that have them (``--crime``); none without."""
    if not measures:
        return {}
    column = {key: [m[key] for m in measures] for key in measures[0]}
    return {
        "crime_episodes": len(measures),
        "crime_ttc_min_median": _median_with_inf(column["crime_ttc_min"]),
        "crime_ttc_min_worst": _min(column["crime_ttc_min"]),
        "crime_thw_min_median": _median_with_inf(column["crime_thw_min"]),
        "crime_thw_min_worst": _min(column["crime_thw_min"]),
        "crime_required_deceleration_max_mean": _mean(column["crime_required_deceleration_max"]),
        "crime_required_deceleration_max_worst": max(
            _finite(column["crime_required_deceleration_max"]), default=None
        ),
        "crime_pet_min_worst": _min(column["crime_pet_min"]),
        "crime_tet_mean": _mean(column["crime_tet"]),
        "crime_tit_mean": _mean(column["crime_tit"]),
        "crime_undefined_total": sum(column["crime_undefined"]),
    }


def phase_column(phase: str) -> str:
    """The summary column counting the collisions of a phase, e.g. ``collisions_after_goal``."""
    return "collisions_" + phase.replace("-", "_")


SETTING_ORDER = (*scenarios.traffic_settings(), *scenarios.adversarial_kinds())


def group_order(group: tuple, by: Sequence[str]) -> tuple:
    """Agents in AGENT_NAMES order, suites in SUITES order, settings in their suite's order (sparse
    to dense, the adversarial kinds as listed), the rest alphabetically."""
    order = []
    for field, value in zip(by, group, strict=True):
        if field == "agent":
            order.append((AGENT_NAMES.index(value) if value in AGENT_NAMES else len(AGENT_NAMES), value))
        elif field == "suite":
            order.append(((SUITES + ("file",)).index(value) if value in SUITES + ("file",) else 99, value))
        elif field == "setting" and value in SETTING_ORDER:
            order.append((SETTING_ORDER.index(value), value))
        else:
            order.append((len(SETTING_ORDER), str(value)))
    return tuple(order)
