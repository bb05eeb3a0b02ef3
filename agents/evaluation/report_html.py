"""``report.html``: the benchmark's results as one page to open in a browser.

The page holds the summary per agent x suite, the recorded-traffic table (when the run has
recorded traffic: per situation, each agent beside the recorded driver), the plots (embedded as data URIs), the
worst episodes' videos (beside it in ``videos/``, linked relatively), one table per suite with a
row per agent x setting, a glossary of every column and metric in plain words, and the run's
provenance. It loads nothing from the network: the style is inline, and a short inline script
only marks a video or image that could not be loaded (say, the page was moved without its
``videos/`` folder).
"""

from __future__ import annotations

import base64
import html
import json
from collections.abc import Sequence
from pathlib import Path

from agents.evaluation.columns import (
    CRIME_MEASURES,
    EPISODE_METRICS,
    SETTING_COLUMNS,
    SUMMARY_COLUMNS,
    Column,
    glossary,
    shown,
)
from agents.evaluation.plots import episode_id
from agents.evaluation.recorded import REFERENCE_NOTE, reference_rows
from agents.evaluation.report import by_suite, run_line
from agents.evaluation.videos import Video
from hmdp_gym.hmdp import Mode

REPORT_FILE = "report.html"
PLOT_CAPTIONS = {
    "rates": "Collision and success rate of each agent per suite, with 95% Wilson intervals; the axes "
    "span the data.",
    "collision_rate": "Collision rate of each agent in each setting; the interval is in brackets, the "
    "colour scale spans the rates measured.",
    "success_rate": "Success rate of each agent in each setting; the interval is in brackets, the colour "
    "scale spans the rates measured.",
    "min_ttc": "Distribution of each episode's smallest time to collision (boxes: quartiles; whiskers: "
    "1.5 IQR; dots: outliers), one panel per suite.",
    "time_to_goal": "Distribution of the time to goal over the successful episodes, one panel per suite.",
    "timeline": "The mode (env action 0-4) each agent held over one episode, the most critical one unless "
    "--timeline-episode chose it; markers show each transition; in recorded traffic, the part past the "
    "recording's end (its vehicles then drive as IDM drivers) is hatched.",
}
ROLES_AND_MODES = {
    "ego": "the automated vehicle that changes lanes, from its original lane to the target lane next to it, to "
    "the left or to the right (the paper's road: from the right lane to the left one)",
    "Or": "the nearest vehicle ahead in the ego's original lane: the obstacle that makes it change lanes",
    "Og": "the nearest vehicle ahead in the target lane",
    "Ob": "the nearest vehicle behind in the target lane",
    **{f"{int(m)} {m.label}": text for m, text in zip(Mode, (
        "keep the lane at constant speed (the goal once the lane change is complete)",
        "keep the lane, decelerate at 4 m/s²",
        "quick lane change: a 2.4 s lateral path to the target lane",
        "keep the lane, accelerate at 4 m/s²",
        "abandon the lane change: a lateral path back to the original lane",
    ), strict=True)},
}  # fmt: skip
"""The words the tables and plots use for vehicles and modes (env actions 0-4)."""

STYLE = """
body { font: 15px/1.45 system-ui, -apple-system, "Segoe UI", Roboto, sans-serif; color: #1b1f24;
       max-width: 1280px; margin: 0 auto; padding: 0 16px 48px; background: #fff; }
h1 { margin: 24px 0 4px; } h2 { margin-top: 36px; border-bottom: 1px solid #d0d7de; padding-bottom: 4px; }
nav a { margin-right: 14px; } .lead { color: #57606a; }
.scroll { overflow-x: auto; }
table { border-collapse: collapse; margin: 8px 0 16px; font-size: 13px; }
th, td { padding: 4px 6px; border-bottom: 1px solid #e5e8eb; white-space: nowrap; }
.ci { color: #57606a; font-size: 12px; }
th { background: #f3f5f7; text-align: left; vertical-align: bottom; white-space: normal; min-width: 4em; position: sticky; top: 0; cursor: help; }
td.num { text-align: right; font-variant-numeric: tabular-nums; }
tbody tr:nth-child(even) { background: #fafbfc; }
figure { margin: 16px 0 28px; } figure img { max-width: 100%; border: 1px solid #e5e8eb; }
figcaption { color: #57606a; font-size: 13.5px; margin-top: 4px; }
.videos { display: grid; grid-template-columns: repeat(auto-fill, minmax(460px, 1fr)); gap: 8px 20px; }
video { width: 100%; background: #000; }
dl { display: grid; grid-template-columns: max-content 1fr; gap: 4px 16px; } dt { font-weight: 600; }
pre { background: #f6f8fa; padding: 10px; overflow-x: auto; font-size: 12.5px; }
.missing { outline: 2px solid #d62728; } .note { color: #d62728; font-weight: 600; }
"""
SCRIPT = """
function missing(element) {
  var figure = element.closest("figure");
  figure.classList.add("missing");
  var note = document.createElement("p");
  note.className = "note";
  note.textContent = "could not load " + (element.getAttribute("data-file") || "this file") +
    ": keep report.html next to its plots/ and videos/ folders";
  figure.appendChild(note);
}
"""


def _e(text: object) -> str:
    return html.escape(str(text), quote=True)


def _cell(text: str) -> str:
    """A cell's HTML: a 95% interval ``[low, high]`` after the value goes on a second, smaller line."""
    value, bracket, interval = text.partition(" [")
    return f'{_e(value)}<br><span class="ci">[{_e(interval)}</span>' if bracket else _e(text)


def html_table(rows: Sequence[dict], columns: Sequence[Column], table_id: str) -> str:
    """A table of summary rows; each header carries its meaning as a tooltip."""
    columns = shown(columns, rows)
    head = "".join(f'<th title="{_e(c.meaning)}">{_e(c.header)}</th>' for c in columns)
    text_columns = ("agent", "suite", "setting")
    body = "".join(
        "<tr>"
        + "".join(
            f"<td>{_e(c.cell(r))}</td>"
            if c.header in text_columns
            else f'<td class="num">{_cell(c.cell(r))}</td>'
            for c in columns
        )
        + "</tr>"
        for r in rows
    )
    return f'<div class="scroll"><table id="{_e(table_id)}"><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table></div>'


def _recorded(records: Sequence[dict]) -> str:
    """The recorded-traffic table: per situation, the recorded driver and each agent."""
    header, rows = reference_rows(records)
    head = "".join(f"<th>{_e(h)}</th>" for h in header)
    body = "".join("<tr>" + "".join(f"<td>{_e(cell)}</td>" for cell in row) + "</tr>" for row in rows)
    table = f'<table id="recorded-traffic"><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>'
    return f'<p>{_e(REFERENCE_NOTE)}</p><div class="scroll">{table}</div>'


def _plots(plots: Sequence[Path]) -> str:
    figures = []
    for path in plots:
        data = base64.b64encode(path.read_bytes()).decode("ascii")
        caption = PLOT_CAPTIONS.get(path.stem, path.stem)
        figures.append(
            f'<figure id="plot-{_e(path.stem)}"><img src="data:image/png;base64,{data}" alt="{_e(caption)}" '
            f'data-file="plots/{_e(path.name)}" onerror="missing(this)">'
            f"<figcaption><b>{_e(path.name)}</b>: {_e(caption)}</figcaption></figure>"
        )
    return "".join(figures) or "<p>No plots (--no-plots).</p>"


def _videos(out: Path, videos: Sequence[Video]) -> str:
    if not videos:
        return "<p>No videos: run with <code>--video K</code> for each agent's K worst episodes.</p>"
    figures = []
    for video in videos:
        record, metrics = video.record, video.record["metrics"]
        outcome = "collision" if metrics["collision"] else "success" if metrics["success"] else "no goal"
        ttc = metrics["min_ttc"]
        source = video.path.relative_to(out).as_posix()
        poster = video.path.with_suffix(".png").relative_to(out).as_posix()
        figures.append(
            f'<figure><video controls muted preload="metadata" src="{_e(source)}" poster="{_e(poster)}" '
            f'data-file="{_e(source)}" '
            f'onerror="missing(this)"></video><figcaption><b>{_e(record["agent"])}</b>, episode '
            f"{_e(episode_id(record))} (seed {record['seed']}): {outcome}, min TTC "
            f'{"∞" if ttc is None else f"{ttc:.2f} s"}. <a href="{_e(source)}">{_e(source)}</a></figcaption></figure>'
        )
    return f'<div class="videos">{"".join(figures)}</div>'


def _definitions(entries: dict[str, str], list_id: str) -> str:
    items = "".join(f"<dt>{_e(term)}</dt><dd>{_e(text)}</dd>" for term, text in entries.items())
    return f'<dl id="{_e(list_id)}">{items}</dl>'


def _provenance(run: dict, versions: dict[str, str]) -> str:
    facts = {
        "resume-invariant arguments": json.dumps(run["arguments"]),
        "episode seeds": run["episode_seed_rule"],
        **versions,
    }
    rows = "".join(f"<tr><th>{_e(k)}</th><td>{_e(v)}</td></tr>" for k, v in facts.items())
    keys = ("started", "command", "git_commit", "episodes_planned", "episodes_run", "wall_time_s", "status")
    invocations = "".join(
        "<tr>" + "".join(f"<td>{_e(invocation.get(key, '–'))}</td>" for key in keys) + "</tr>"
        for invocation in run["invocations"]
    )
    head = "".join(f"<th>{_e(key.replace('_', ' '))}</th>" for key in keys)
    return (
        f'<div class="scroll"><table id="provenance">{rows}</table></div>'
        f"<h3>Invocations</h3><p>Every command that wrote to this output; the summary covers every "
        f"episode in episodes.jsonl.</p>"
        f'<div class="scroll"><table id="invocations"><thead><tr>{head}</tr></thead><tbody>{invocations}</tbody></table></div>'
        f"<details><summary>env config (every episode; the scenario per suite and setting)</summary>"
        f"<pre>{_e(json.dumps(run['env_config'], indent=1, sort_keys=True))}</pre></details>"
    )


def write_report(
    out: Path,
    rows: Sequence[dict],
    setting_rows: Sequence[dict],
    records: Sequence[dict],
    run: dict,
    plots: Sequence[Path],
    videos: Sequence[Video],
    versions: dict[str, str],
) -> Path:
    """Write ``out/report.html`` from the summary rows and the episode ``records``; returns its path."""
    settings = "".join(
        f"<h3>{_e(suite)}</h3>{html_table(members, SETTING_COLUMNS, f'settings-{suite}')}"
        for suite, members in by_suite(setting_rows).items()
    )
    recorded = any("reference" in r for r in records)
    sections = [
        ("summary", "Summary per agent and suite", html_table(rows, SUMMARY_COLUMNS, "summary")),
        *([("recorded", "Recorded traffic: the recorded driver and the agents", _recorded(records))] if recorded else []),
        ("plots", "Plots", _plots(plots)),
        ("videos", "The worst episodes", _videos(out, videos)),
        ("settings", "Per setting", settings),
        (
            "glossary",
            "Glossary",
            "<h3>Columns</h3>" + _definitions(glossary(), "glossary-columns")
            + "<h3>Metrics of an episode (episodes.jsonl)</h3>" + _definitions(EPISODE_METRICS, "glossary-metrics")
            + ("<h3>commonroad-crime's measures of an episode (episodes.jsonl, crime; --crime)</h3>"
               + _definitions(CRIME_MEASURES, "glossary-crime") if any("crime" in r for r in records) else "")
            + "<h3>Vehicles and modes</h3>" + _definitions(ROLES_AND_MODES, "glossary-words"),
        ),
        ("provenance", "Provenance", _provenance(run, versions)),
    ]  # fmt: skip
    nav = "".join(f'<a href="#{key}">{_e(title)}</a>' for key, title, _ in sections)
    body = "".join(
        f'<section id="{key}"><h2>{_e(title)}</h2>{content}</section>' for key, title, content in sections
    )
    lead = run_line(run, rows).replace("`", "")
    page = (
        f'<!DOCTYPE html><html lang="en"><head><meta charset="utf-8"><title>hmdp-gym benchmark</title>'
        f'<meta name="viewport" content="width=device-width, initial-scale=1"><style>{STYLE}</style>'
        f"<script>{SCRIPT}</script></head><body><h1>hmdp-gym benchmark</h1>"
        f'<p class="lead">{_e(lead)}</p><nav>{nav}</nav>{body}</body></html>\n'
    )
    path = out / REPORT_FILE
    path.write_text(page)
    return path
