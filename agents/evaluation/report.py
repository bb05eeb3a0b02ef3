"""The benchmark's tables: ``summary.md`` (per agent x suite, per setting), ``summary.csv`` files."""

from __future__ import annotations

import csv
import json
import math
from collections.abc import Sequence
from pathlib import Path

from agents.evaluation.statistics import group_order, phase_column
from hmdp_gym.metrics import COLLISION_PHASES


def _fmt(value: float | None, digits: int = 2) -> str:
    if value is None:
        return "–"
    if math.isinf(value):
        return "∞"
    return f"{value:.{digits}f}"


def _pm(mean: float | None, std: float | None, digits: int = 2) -> str:
    """``mean ± std`` (the std left out when undefined)."""
    return _fmt(mean, digits) if std is None else f"{_fmt(mean, digits)} ± {_fmt(std, digits)}"


def _rate(rate: float, low: float, high: float) -> str:
    return f"{100 * rate:.1f}% [{100 * low:.1f}, {100 * high:.1f}]"


MD_HEADER = (
    "| agent | suite | episodes | collisions (at fault) | collisions before / during change / after goal "
    "| collision rate [95% CI] | success [95% CI] "
    "| time to goal [s] | min gap [m] mean / worst | min TTC [s] median / worst | RSS [s] | aborts "
    "| max jerk [m/s³] | cost J | decision [ms] mean / p99 |"
)
MD_NOTE = (
    'Collision rates carry a 95% Wilson interval; "at fault" excludes rear-end hits on an ego lying wholly '
    "in the hitter's lane. Collisions by phase: before the lane change, during it (a QLC or Return in progress "
    "or the ego's body over the target lane), after the goal (the post-goal window). Time to goal: mean ± standard deviation over successful episodes. Min gap: "
    "bumper-to-bumper gap to any of Or, Og, Ob while the ego's body overlaps its lane (negative: overlap). "
    "Min TTC: median over episodes (∞: never closing on anything) and worst. RSS: seconds below the RSS safe "
    "distance. Aborts: Returns per episode. Max jerk, cost J: means (± std). Decision time: wall clock per "
    "decision on this machine. summary.csv has every column, with standard deviations."
)


AFTER_GOAL_TEXT = {
    "idm": "at the goal a {duration:g} s post-goal window follows (the ego on IDM), then the episode ends",
    "terminate": "episodes end at the goal",
    "agent": "the agent decides until the scenario's duration",
}
"""What the benchmark's ``--after-goal`` means, for ``summary.md``."""


def markdown_table(rows: Sequence[dict]) -> str:
    """The per agent x suite table of ``summary.md``."""
    lines = [MD_HEADER, "|" + "---|" * MD_HEADER.count(" | ") + "---|"]
    for r in rows:
        lines.append(
            f"| {r['agent']} | {r['suite']} | {r['episodes']} | {r['collisions']} ({r['collisions_at_fault']}) "
            f"| {' / '.join(str(r[phase_column(p)]) for p in COLLISION_PHASES)} "
            f"| {_rate(r['collision_rate'], r['collision_rate_low'], r['collision_rate_high'])} "
            f"| {_rate(r['success_rate'], r['success_rate_low'], r['success_rate_high'])} "
            f"| {_pm(r['time_to_goal_mean'], r['time_to_goal_std'])} "
            f"| {_fmt(r['min_gap_mean'], 1)} / {_fmt(r['min_gap_worst'], 1)} "
            f"| {_fmt(r['min_ttc_median'])} / {_fmt(r['min_ttc_worst'])} | {_fmt(r['rss_seconds_mean'])} "
            f"| {_fmt(r['aborts_mean'])} | {_fmt(r['max_jerk_mean'], 1)} | {_pm(r['cost_mean'], r['cost_std'], 1)} "
            f"| {_fmt(r['decision_time_mean_ms'])} / {_fmt(r['decision_time_p99_ms'])} |"
        )
    return "\n".join(lines)


def setting_table(rows: Sequence[dict]) -> str:
    """The per agent x setting table of ``summary.md``."""
    lines = [
        "| agent | suite | setting | episodes | collisions (at fault) | collision rate [95% CI] | success [95% CI] | min TTC [s] worst |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['agent']} | {r['suite']} | {r['setting']} | {r['episodes']} | {r['collisions']} ({r['collisions_at_fault']}) "
            f"| {_rate(r['collision_rate'], r['collision_rate_low'], r['collision_rate_high'])} "
            f"| {_rate(r['success_rate'], r['success_rate_low'], r['success_rate_high'])} | {_fmt(r['min_ttc_worst'])} |"
        )
    return "\n".join(lines)


REFERENCE_NOTE = (
    "Each recorded situation's driver against the agents: the recorded lane change starts (its lateral motion "
    "begins), its centre crosses the lane line, it ends (within a quarter lane of the target lane's centre), in "
    "seconds from the situation's start (– outside the recording; a planning problem gives its goal's time "
    "interval instead). An agent's cell is its time to goal [s] (centred in the target lane in Cruise), or how "
    "its episode ended."
)


def _outcome(metrics: dict) -> str:
    """An agent's cell of the reference table."""
    goal = metrics["time_to_goal"]
    if metrics["collision"]:
        crash = f"collision ({metrics['collision_phase']}, {_fmt(metrics['collision_time'], 1)} s)"
        return crash if goal is None else f"{_fmt(goal)}, then {crash}"
    return _fmt(goal) if goal is not None else "no goal"


def _recorded(reference: dict) -> str:
    if "goal_time" in reference:
        return "goal {:.1f}–{:.1f} (planning problem)".format(*reference["goal_time"])
    return " / ".join(_fmt(reference.get(key), 1) for key in ("start", "crossing", "end"))


def reference_table(records: Sequence[dict]) -> str:
    """Recorded traffic: per situation, the recorded driver's lane change next to each agent's time to goal."""
    agents = sorted({r["agent"] for r in records}, key=lambda a: group_order((a,), ("agent",)))
    cells: dict[tuple[str, str], dict] = {}
    for r in records:
        cells.setdefault((r["suite"], r["setting"]), {"reference": r["reference"]})[r["agent"]] = r["metrics"]
    lines = [
        "| situation | recorded lane change [s] start / crossing / end | " + " | ".join(agents) + " |",
        "|---|---|" + "---|" * len(agents),
    ]
    for (suite, setting), row in sorted(cells.items()):
        outcomes = " | ".join(_outcome(row[a]) if a in row else "–" for a in agents)
        lines.append(f"| {suite}: {setting} | {_recorded(row['reference'])} | {outcomes} |")
    return "\n".join(lines)


def write_csv(path: Path, rows: Sequence[dict]) -> None:
    if not rows:
        path.write_text("")
        return
    with open(path, "w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=list(rows[0]))
        writer.writeheader()
        for row in rows:
            writer.writerow({k: ("" if v is None else v) for k, v in row.items()})


def write_markdown(
    path: Path, rows: Sequence[dict], setting_rows: Sequence[dict], meta: dict, records: Sequence[dict] = ()
) -> None:
    """``summary.md``; with recorded-traffic ``records`` (they carry a ``reference``) their table too."""
    suites = ", ".join(
        f"{suite} ({len(settings)} setting{'s' * (len(settings) != 1)})"
        for suite, settings in meta["suites"].items()
    )
    commit = meta["git_commit"] or "unknown"
    dirty = " (uncommitted changes)" if meta.get("git_dirty") else ""
    text = [
        "# hmdp-gym benchmark",
        "",
        f"hmdp-gym {meta['version']}, git commit `{commit}`{dirty}. Low level `{meta['arguments']['low_level']}`; "
        f"{meta['arguments']['episodes']} episode(s) per agent x setting (fixed scenarios: 1); base seed "
        f"{meta['arguments']['seed']}; {AFTER_GOAL_TEXT[meta['arguments']['after_goal']].format(duration=meta['env_config']['after_goal_duration'])}.",
        f"Suites: {suites}.",
        "",
        MD_NOTE,
        "",
        markdown_table(rows),
        "",
        "## Per setting",
        "",
        setting_table(setting_rows),
        "",
        *_reference_section([r for r in records if "reference" in r]),
        "## Reproduce",
        "",
        f"```\n{meta['command']}\n```",
        "",
        f"Episode seeds: `{meta['episode_seed_rule']}`; each line of `episodes.jsonl` carries its seed.",
        "",
        "<details><summary>env config (every episode; the scenario per suite and setting)</summary>",
        "",
        f"```json\n{json.dumps(meta['env_config'], indent=1, sort_keys=True)}\n```",
        "",
        "</details>",
        "",
    ]
    path.write_text("\n".join(text))


def _reference_section(records: Sequence[dict]) -> list[str]:
    if not records:
        return []
    return [
        "## Recorded traffic: the recorded driver and the agents",
        "",
        REFERENCE_NOTE,
        "",
        reference_table(records),
        "",
    ]
