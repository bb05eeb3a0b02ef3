"""The benchmark's tables as files: ``summary.md`` (per agent x suite, per setting) and ``summary*.csv``.

The columns and their meanings are those of :mod:`agents.evaluation.columns`; ``report.html``
(:mod:`agents.evaluation.report_html`) shows the same tables.
"""

from __future__ import annotations

import csv
import json
from collections.abc import Sequence
from pathlib import Path

from agents.evaluation.columns import SETTING_COLUMNS, SUMMARY_COLUMNS, Column, glossary, shown
from agents.evaluation.recorded import REFERENCE_NOTE, reference_rows


def markdown_table(rows: Sequence[dict], columns: Sequence[Column] = SUMMARY_COLUMNS) -> str:
    """A markdown table of summary rows (the columns no row has are left out)."""
    columns = shown(columns, rows)
    lines = ["| " + " | ".join(c.header for c in columns) + " |", "|" + "---|" * len(columns)]
    lines += ["| " + " | ".join(c.cell(row) for c in columns) + " |" for row in rows]
    return "\n".join(lines)


def by_suite(rows: Sequence[dict]) -> dict[str, list[dict]]:
    """Rows grouped by suite, in the rows' order."""
    groups: dict[str, list[dict]] = {}
    for row in rows:
        groups.setdefault(row["suite"], []).append(row)
    return groups


def write_csv(path: Path, rows: Sequence[dict]) -> None:
    if not rows:
        path.write_text("")
        return
    with open(path, "w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=list(rows[0]))
        writer.writeheader()
        for row in rows:
            writer.writerow({k: ("" if v is None else v) for k, v in row.items()})


AFTER_GOAL_TEXT = {
    "idm": "at the goal a {duration:g} s post-goal window follows (the ego on IDM), then the episode ends",
    "terminate": "episodes end at the goal",
    "agent": "the agent decides until the scenario's duration",
}
"""What the benchmark's ``--after-goal`` means."""


def run_line(run: dict, rows: Sequence[dict]) -> str:
    """One sentence on what the output holds and how it was run."""
    arguments = run["arguments"]
    commit = run["git_commit"] or "unknown"
    dirty = " (uncommitted changes)" if run.get("git_dirty") else ""
    episodes = sum(r["episodes"] for r in rows)
    agents = len({r["agent"] for r in rows})
    ending = AFTER_GOAL_TEXT[arguments["after_goal"]].format(
        duration=run["env_config"]["after_goal_duration"]
    )
    return (
        f"{episodes} episodes of {agents} agent{'s' * (agents != 1)}; hmdp-gym {run['version']}, git commit "
        f"`{commit}`{dirty}; low level `{arguments['low_level']}`, base seed {arguments['seed']}; {ending}."
    )


def reference_table(records: Sequence[dict]) -> str:
    """Recorded traffic: per situation, the recorded driver's lane change next to each agent's time to goal."""
    header, rows = reference_rows(records)
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    return "\n".join(lines + ["| " + " | ".join(row) + " |" for row in rows])


def write_markdown(
    path: Path, rows: Sequence[dict], setting_rows: Sequence[dict], run: dict, records: Sequence[dict] = ()
) -> None:
    """``summary.md``: the tables (with recorded-traffic ``records``, which carry a ``reference``, the
    recorded driver against the agents), what their columns mean, and how to reproduce them."""
    text = [
        "# hmdp-gym benchmark",
        "",
        run_line(run, rows),
        "",
        markdown_table(rows),
        "",
        "## Per setting",
        "",
    ]
    for suite, members in by_suite(setting_rows).items():
        text += [f"### {suite}", "", markdown_table(members, SETTING_COLUMNS), ""]
    if any("reference" in r for r in records):
        text += ["## Recorded traffic: the recorded driver and the agents", "", REFERENCE_NOTE, ""]
        text += [reference_table(records), ""]
    text += ["## Columns", ""]
    text += [f"* **{header}**: {meaning}" for header, meaning in glossary().items()]
    text += [
        "",
        "`summary.csv` and `summary_by_setting.csv` have every statistic, with standard deviations.",
        "",
    ]
    text += ["## Reproduce", "", "```"]
    text += [invocation["command"] for invocation in run["invocations"]]
    text += [
        "```",
        "",
        f"Episode seeds: `{run['episode_seed_rule']}`; each line of `episodes.jsonl` carries its seed.",
        "",
        "<details><summary>env config (every episode; the scenario per suite and setting)</summary>",
        "",
        f"```json\n{json.dumps(run['env_config'], indent=1, sort_keys=True)}\n```",
        "",
        "</details>",
        "",
    ]
    path.write_text("\n".join(text))
