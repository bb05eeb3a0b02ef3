"""What a person sees of a benchmark: report.html in a real browser, the terminal summary, the plots."""

from __future__ import annotations

import base64
import csv
import io
import os
import shutil
import subprocess
from html.parser import HTMLParser
from pathlib import Path

import numpy as np
import pytest

from agents.evaluation.columns import EPISODE_METRICS, glossary
from agents.evaluation.report_html import write_report
from agents.evaluation.statistics import summarise
from agents.evaluation.terminal import MAX_WIDTH, print_summary

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
CHROMIUM_FLAGS = (
    "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
    "--disable-background-networking", "--disable-component-update", "--disable-sync",
    "--virtual-time-budget=10000",  # [ms] of page time: media loads and error handlers run first
)  # fmt: skip


def _need_chromium() -> None:
    """Skip without chromium, except in CI (``CI`` set), where .ci/run installs it: fail there."""
    if CHROMIUM is None:
        message = "chromium is not installed (apt-get install chromium; .ci/run installs it)"
        if os.environ.get("CI"):
            pytest.fail(message)
        pytest.skip(message)


def _chromium(page: Path, profile: Path, *args: str) -> str:
    """Run headless Chromium on ``page``; its stdout (the DOM with ``--dump-dom``)."""
    command = [CHROMIUM, *CHROMIUM_FLAGS, f"--user-data-dir={profile}", *args, page.as_uri()]
    return subprocess.run(command, capture_output=True, text=True, timeout=120, check=True).stdout


class _Page(HTMLParser):
    """The parts of a dumped DOM the test reads: tables (body rows), images, videos, terms, notes."""

    def __init__(self, text: str) -> None:
        super().__init__()
        self.tables: dict[str, int] = {}
        self.images: list[dict] = []
        self.videos: list[dict] = []
        self.terms: list[str] = []
        self.notes: list[str] = []
        self.links: list[str] = []
        self._table: str | None = None
        self._body = False
        self._text: list[str] | None = None
        self.feed(text)

    def handle_starttag(self, tag: str, attrs: list) -> None:
        attrs = dict(attrs)
        self.links += [v for k, v in attrs.items() if k in ("src", "href") and v]
        if tag == "table":
            self._table = attrs.get("id", "")
            self.tables[self._table] = 0
        elif tag == "tbody":
            self._body = True
        elif tag == "tr" and self._table is not None and self._body:
            self.tables[self._table] += 1
        elif tag == "img":
            self.images.append(attrs)
        elif tag == "video":
            self.videos.append(attrs)
        elif tag == "dt" or (tag == "p" and attrs.get("class") == "note"):
            self._text = []
        if "missing" in (attrs.get("class") or "").split():
            self.notes.append(f"<{tag}> marked missing")

    def handle_endtag(self, tag: str) -> None:
        if tag == "table":
            self._table, self._body = None, False
        elif tag == "dt" and self._text is not None:
            self.terms.append("".join(self._text))
            self._text = None
        elif tag == "p" and self._text is not None:
            self.notes.append("".join(self._text))
            self._text = None

    def handle_data(self, data: str) -> None:
        if self._text is not None:
            self._text.append(data)


def _csv(path: Path) -> list[dict]:
    with open(path) as handle:
        return list(csv.DictReader(handle))


@pytest.mark.slow
def test_the_report_renders_in_a_browser_with_every_table_image_and_video(reference, tmp_path):
    _need_chromium()
    page = _Page(_chromium(reference / "report.html", tmp_path / "profile", "--dump-dom"))
    rows, setting_rows = _csv(reference / "summary.csv"), _csv(reference / "summary_by_setting.csv")
    expected = {"summary": len(rows), "invocations": 1}
    for suite in {r["suite"] for r in setting_rows}:
        expected[f"settings-{suite}"] = sum(r["suite"] == suite for r in setting_rows)
    assert {k: page.tables.get(k) for k in expected} == expected and "provenance" in page.tables
    plots = sorted((reference / "plots").glob("*.png"))
    assert len(plots) == 6 and len(page.images) == len(plots)
    for image, plot in zip(sorted(page.images, key=lambda i: i["data-file"]), plots, strict=True):
        assert image["src"] == "data:image/png;base64," + base64.b64encode(plot.read_bytes()).decode()
    videos = sorted(p.relative_to(reference).as_posix() for p in (reference / "videos").glob("*.mp4"))
    assert len(videos) == 2 and sorted(v["src"] for v in page.videos) == videos
    assert all((reference / v["poster"]).is_file() for v in page.videos)  # a still before it plays
    assert page.notes == []  # the page marks a video or image it could not load: none here
    assert set(glossary()) | set(EPISODE_METRICS) <= set(page.terms)
    assert all(link.startswith(("#", "data:", "videos/")) for link in page.links)  # nothing from the network

    moved = tmp_path / "moved" / "report.html"  # without its videos/ folder
    moved.parent.mkdir()
    shutil.copy(reference / "report.html", moved)
    page = _Page(_chromium(moved, tmp_path / "profile", "--dump-dom"))
    assert sum("could not load videos/" in note for note in page.notes) == len(videos)

    imageio = pytest.importorskip("imageio.v3")
    screenshot = tmp_path / "report.png"
    _chromium(
        reference / "report.html",
        tmp_path / "profile",
        f"--screenshot={screenshot}",
        "--window-size=1280,2000",
    )
    pixels = imageio.imread(screenshot)[..., :3].reshape(-1, 3)
    assert len(np.unique(pixels, axis=0)) > 200  # text, tables and plots, not an empty page
    assert (pixels < 200).any(axis=1).mean() > 0.03  # a few percent of dark (ink) pixels


@pytest.mark.slow
def test_the_terminal_summary_fits_120_columns_and_names_the_outputs(reference):
    printed = (reference / "stdout.txt").read_text().splitlines()
    assert max(len(line.replace(str(reference), "OUT")) for line in printed) <= MAX_WIDTH  # paths aside
    header = printed[0].split()
    assert header[:3] == ["agent", "suite", "episodes"] and "collisions" in header and "success" in header
    for words in ("time to goal", "closest gap", "decision time"):
        assert words in printed[0]
    for row in _csv(reference / "summary.csv"):
        assert any(line.split()[:3] == [row["agent"], row["suite"], row["episodes"]] for line in printed)
    named = {
        line.split()[0]: line.split()[1].rstrip(",")
        for line in printed
        if line.startswith(("report", "summary", "plots", "videos"))
    }
    assert set(named) == {"report", "summary", "plots", "videos"}
    assert all(Path(path).exists() for path in named.values()), named
    assert named["report"].endswith("report.html")


def test_the_glossary_explains_every_metric_of_an_episode(env):
    env.reset(seed=0)
    done = False
    while not done:
        _, _, terminated, truncated, info = env.step(1)  # Braking until the end
        done = terminated or truncated
    assert set(info["metrics"]) == set(EPISODE_METRICS)


def _record(agent: str, setting: str, index: int, collision: bool) -> dict:
    metrics = {
        "collision": collision, "collision_at_fault": collision, "success": not collision,
        "time_to_goal": None if collision else 4.0 + index, "aborts": 0, "min_ttc": 1.5, "rss_seconds": 0.5,
        "max_jerk": 10.0, "max_lateral_acceleration": 1.0, "mean_speed": 20.0, "cost": 30.0,
        "min_gap_rear_during_change": None, "duration": 5.0, "min_gap_Or": 40.0, "min_gap_Og": -1.25, "min_gap_Ob": None,
    }  # fmt: skip
    timeline = [
        {"time": 0.4 * (k + 1), "mode": mode, "hmdp_action": action}
        for k, (mode, action) in enumerate(
            [("QLC", "Initiate"), ("Return", "Abandon"), ("Cruise", "Recover"), ("QLC", "Initiate")]
        )
    ]
    return {"key": f"{agent}|random|{setting}|{index}", "agent": agent, "suite": "random", "setting": setting,
            "index": index, "seed": index, "metrics": metrics, "timeline": timeline,
            "timing": {"decision_time_s": [0.0123] * 5}}  # fmt: skip


EIGHT_AGENTS = [
    "hmdp-mpc",
    "hmdp-mpc-interval",
    "rule-based",
    "dqn",
    "ppo",
    "maskable-ppo",
    "my-planner-v2",
    "x" * 17,
]
SETTINGS = ["sparse-calm-stopped", "medium-moderate-slow", "dense-sudden-stopped"]


def _records() -> list[dict]:
    return [
        _record(agent, setting, i, collision=(i + a) % 7 == 0)  # collision rates of at most 0.35
        for a, agent in enumerate(EIGHT_AGENTS)
        for setting in SETTINGS
        for i in range(1000 // len(SETTINGS))
    ]


def test_the_terminal_table_of_eight_agents_fits_120_columns(tmp_path):
    output = io.StringIO()
    print_summary(summarise(_records()), tmp_path, [tmp_path / "plots" / "rates.png"], [], file=output)
    lines = output.getvalue().splitlines()
    assert max(len(line) for line in lines) <= MAX_WIDTH
    assert sum(line.startswith(tuple(EIGHT_AGENTS)) for line in lines) == len(EIGHT_AGENTS)


def _drawn_tick_labels(ax) -> list:
    """The tick labels an axes draws: with text, visible and within its limits."""
    (x0, x1), (y0, y1) = sorted(ax.get_xlim()), sorted(ax.get_ylim())
    x = [t for t in ax.get_xticklabels() if x0 <= t.get_position()[0] <= x1]
    y = [t for t in ax.get_yticklabels() if y0 <= t.get_position()[1] <= y1]
    return [t for t in x + y if t.get_text() and t.get_visible()]


def test_plots_of_eight_agents_fit_their_content_and_fit_the_axes_to_the_data(tmp_path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from agents.evaluation import plots

    records = _records()
    rows, setting_rows = summarise(records), summarise(records, by=("agent", "suite", "setting"))
    assert max(r["collision_rate_high"] for r in rows) < 0.35
    rates = plots.plot_rates(plt, rows)
    assert rates.axes[0].get_xlim()[1] < 0.4  # low rates are not drawn on a 0-1 axis
    for name, fig in {
        "rates": rates,
        "collision_rate": plots.plot_rate_table(plt, setting_rows, "collision_rate", "Collision rate"),
        "timeline": plots.plot_timeline(
            plt, [r for r in records if r["index"] == 0 and r["setting"] == SETTINGS[0]], "x"
        ),
    }.items():
        fig.canvas.draw()
        renderer = fig.canvas.get_renderer()
        labels = [label for ax in fig.axes for label in _drawn_tick_labels(ax)]
        boxes = [t.get_window_extent(renderer) for t in labels]
        for i, a in enumerate(boxes):  # no two tick labels drawn over each other
            assert not any(a.overlaps(b) for b in boxes[i + 1 :]), (name, labels[i].get_text())
        width, height = fig.get_size_inches() * plots.DPI
        assert width <= 1300 and height <= 1000, name
    timeline = fig.axes[0]
    legend = [t.get_text() for t in timeline.get_legend().get_texts()]
    assert legend[:5] == ["0 Cruise", "1 Braking", "2 QLC", "3 Acceleration", "4 Return"]
    assert {"Initiate", "Abandon", "Recover"} <= set(legend)
    legend_box = timeline.get_legend().get_window_extent(renderer)
    assert not legend_box.overlaps(timeline.get_window_extent(renderer))  # beside the data, not over it
    plt.close("all")


def test_recorded_traffic_puts_the_recorded_driver_beside_each_agent(tmp_path):
    records = [
        _record(agent, setting, 0, collision=agent == "dqn")
        for agent in ("rule-based", "dqn")
        for setting in SETTINGS
    ]
    for record in records:  # every situation recorded: when the recorded driver changed lanes
        record.update(suite="real", reference={"start": 1.0, "crossing": 2.25, "end": 3.5}, recording_end=4.5)
        record["metrics"].update(collision_phase="during-change" if record["metrics"]["collision"] else None,
                                 collision_time=2.0 if record["metrics"]["collision"] else None)  # fmt: skip
    rows, setting_rows = summarise(records), summarise(records, by=("agent", "suite", "setting"))
    run = {
        "version": "0", "git_commit": None, "arguments": {"seed": 0, "low_level": "mpc", "after_goal": "idm", "model": None},
        "env_config": {"after_goal_duration": 5.0}, "episode_seed_rule": "rule", "invocations": [{"command": "c"}],
    }  # fmt: skip
    text = write_report(tmp_path, rows, setting_rows, records, run, [], [], {}).read_text()
    assert _Page(text).tables["recorded-traffic"] == len(SETTINGS)  # a row per situation
    row = f"<tr><td>real: {SETTINGS[0]}</td><td>1.0 / 2.2 / 3.5</td><td>4.5</td><td>4.00</td><td>collision (during-change, 2.0 s)</td></tr>"
    assert (
        row in text
    )  # the recorded driver's start / crossing / end, the recording's end, each agent's time to goal or fate
    for record in records:
        del record["reference"]
    text = write_report(tmp_path, rows, setting_rows, records, run, [], [], {}).read_text()
    assert "recorded-traffic" not in _Page(text).tables  # without recorded traffic, no such table


def test_the_timeline_of_recorded_traffic_hatches_what_lies_past_the_recording():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from agents.evaluation import plots

    records = [_record(agent, SETTINGS[0], 0, collision=False) for agent in ("rule-based", "dqn")]
    assert plots.recording_end(records) is None  # generated traffic: nothing hatched
    plain = plots.plot_timeline(plt, records, "x")
    for record in records:
        record.update(suite="real", recording_end=3.0)  # episodes of 5 s
    fig = plots.plot_timeline(plt, records, "x")
    ax = fig.axes[0]
    hatched = [p for p in ax.patches if p.get_hatch() == "//"]
    assert len(hatched) == 1
    span = hatched[0].get_bbox()  # in data coordinates along x
    assert (span.x0, span.x1) == pytest.approx((3.0, 5.0))
    legend = [t.get_text() for t in ax.get_legend().get_texts()]
    assert legend[-1] == "past the recording (t > 3 s): IDM traffic"
    assert len(legend) == len(plain.axes[0].get_legend().get_texts()) + 1
    for record in records:
        record["recording_end"] = 5.0  # a recording that lasts the episode
    assert plots.recording_end(records) is None
    plt.close("all")
