"""The benchmark's plots, sized to what they show and with axes fitted to the data.

* ``rates.png``: collision and success rate of each agent per suite, with 95% Wilson intervals;
* ``collision_rate.png``, ``success_rate.png``: the rate of each agent in each setting, a table
  of coloured cells with the rate and its interval written in each (readable with many agents);
* ``min_ttc.png``, ``time_to_goal.png``: their distributions per agent, one panel per suite;
* ``timeline.png``: the modes of every agent over one episode (the env's action numbers 0-4); in
  an episode of recorded traffic the part past the recording's end is hatched.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from agents.evaluation.statistics import group_order
from hmdp_gym.hmdp import Action, Mode

DPI = 100
MODE_COLORS = {
    Mode.CRUISE: "#9e9e9e",
    Mode.BRAKING: "#d62728",
    Mode.QLC: "#1f77b4",
    Mode.ACCELERATION: "#ff7f0e",
    Mode.RETURN: "#9467bd",
}
ACTION_MARKERS = {
    Action.INITIATE: "^",
    Action.ABANDON: "v",
    Action.RECOVER: "o",
    Action.WAIT: "s",
    Action.SPEED_UP: "D",
}
"""Markers of the transitions on the timeline (Maintain, no change, has none)."""


def make_plots(
    out: Path,
    records: Sequence[dict],
    rows: Sequence[dict],
    setting_rows: Sequence[dict],
    timeline: str | None,
    pool=None,
) -> list[Path]:
    """Write ``plots/*.png`` from the episode records and summary rows; returns the files written.

    :param timeline: the episode (``suite/setting/index``) of ``timeline.png``; None: the most critical
    :param pool: an :class:`~agents.evaluation.workers.Workers` to draw the plots side by side
    """
    plots = out / "plots"
    plots.mkdir(exist_ok=True)
    jobs = [("rates", plot_rates, (rows,))]
    for metric, title in (("collision_rate", "Collision rate"), ("success_rate", "Success rate")):
        jobs.append((metric, plot_rate_table, (setting_rows, metric, title)))
    for metric, label, clip in (
        ("min_ttc", "minimum time to collision [s] (clipped at 10 s)", 10.0),
        ("time_to_goal", "time to goal [s] (successful episodes)", None),
    ):
        jobs.append((metric, plot_distribution, (_with(records, metric), metric, label, clip)))
    episode = timeline or critical_episode(records)
    if episode is not None:
        jobs.append(("timeline", plot_timeline, ([r for r in records if episode_id(r) == episode], episode)))
    jobs = [(plots / f"{name}.png", draw, arguments) for name, draw, arguments in jobs]
    written = pool.map(draw_plot, jobs) if pool is not None else [draw_plot(job) for job in jobs]
    return [path for path in written if path is not None]


def draw_plot(job: tuple) -> Path | None:
    """Draw one plot, ``(path, function, arguments)``, and save it at ``path``; None if it has no data."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    path, draw, arguments = job
    fig = draw(plt, *arguments)
    if fig is None:
        return None
    fig.savefig(path, dpi=DPI, bbox_inches="tight")
    plt.close(fig)
    return path


def _with(records: Sequence[dict], metric: str) -> list[dict]:
    """What a distribution plot reads of the records: agent, suite and the metric (less to send)."""
    return [
        {"agent": r["agent"], "suite": r["suite"], "metrics": {metric: r["metrics"][metric]}} for r in records
    ]


def _agents(rows: Sequence[dict]) -> list[str]:
    return sorted({r["agent"] for r in rows}, key=lambda a: group_order((a,), ("agent",)))


def _fitted_limits(low: float, high: float) -> tuple[float, float]:
    """Axis limits of a rate around [low, high], padded and kept within [0, 1]."""
    pad = max(0.05 * (high - low), 0.01)
    return max(0.0, low - pad), min(1.0, high + pad) if high < 1.0 else 1.0 + pad


def plot_rates(plt, rows: Sequence[dict]):
    """Collision and success rate per agent x suite, dots with 95% intervals; None without rows."""
    if not rows:
        return None
    rows = sorted(rows, key=lambda r: group_order((r["suite"], r["agent"]), ("suite", "agent")))
    labels = [f"{r['agent']}  ({r['suite']})" for r in rows]
    fig, axes = plt.subplots(1, 2, figsize=(11.0, 1.2 + 0.32 * len(rows)), sharey=True)
    ys = np.arange(len(rows))[::-1]
    for ax, metric, title in zip(
        axes, ("collision_rate", "success_rate"), ("collision rate", "success rate"), strict=True
    ):
        rate = np.array([r[metric] for r in rows])
        low = np.array([r[f"{metric}_low"] for r in rows])
        high = np.array([r[f"{metric}_high"] for r in rows])
        ax.errorbar(rate, ys, xerr=[rate - low, high - rate], fmt="o", color="#1f77b4", capsize=3)
        ax.set_xlim(*_fitted_limits(float(low.min()), float(high.max())))
        ax.xaxis.set_major_formatter(_percent_axis())
        ax.set_title(f"{title} (95% Wilson interval)", fontsize=10)
        ax.grid(axis="x", alpha=0.3)
    axes[0].set_yticks(ys, labels, fontsize=9)
    fig.tight_layout()
    return fig


def _percent_axis():
    from matplotlib.ticker import PercentFormatter

    return PercentFormatter(xmax=1.0, decimals=None)


def _wrap(name: str, width: int = 10) -> str:
    """A name broken after hyphens into lines of about ``width`` characters (a column label)."""
    lines = [""]
    for part in name.replace("-", "- ").split(" "):
        if lines[-1] and len(lines[-1]) + len(part) > width:
            lines.append("")
        lines[-1] += part
    return "\n".join(lines)


def _setting_label(suite: str, setting: str) -> str:
    return setting if suite in ("random", setting) else f"{setting} ({suite})"


def plot_rate_table(plt, setting_rows: Sequence[dict], metric: str, title: str):
    """A rate per agent (columns) x setting (rows), written in cells coloured on a fitted scale."""
    if not setting_rows:
        return None
    agents = _agents(setting_rows)
    settings = sorted(
        {(r["suite"], r["setting"]) for r in setting_rows}, key=lambda s: group_order(s, ("suite", "setting"))
    )
    index = {(r["agent"], r["suite"], r["setting"]): r for r in setting_rows}
    values = np.full((len(settings), len(agents)), np.nan)
    for i, key in enumerate(settings):
        for j, agent in enumerate(agents):
            if (agent, *key) in index:
                values[i, j] = index[(agent, *key)][metric]
    low, high = float(np.nanmin(values)), float(np.nanmax(values))
    if high - low < 0.01:
        low, high = max(0.0, low - 0.05), min(1.0, high + 0.05)
    fig, ax = plt.subplots(figsize=(2.8 + 1.1 * len(agents), 1.4 + 0.42 * len(settings)))
    cmap = plt.get_cmap("Reds" if metric == "collision_rate" else "Greens")
    image = ax.imshow(values, cmap=cmap, vmin=low, vmax=high, aspect="auto")
    for i, key in enumerate(settings):
        for j, agent in enumerate(agents):
            row = index.get((agent, *key))
            if row is None:
                continue
            dark = (values[i, j] - low) / (high - low) > 0.6
            text = f"{100 * row[metric]:.1f}%\n[{100 * row[f'{metric}_low']:.0f}–{100 * row[f'{metric}_high']:.0f}]"
            ax.text(j, i, text, ha="center", va="center", fontsize=8, color="white" if dark else "black")
    ax.set_xticks(range(len(agents)), [_wrap(agent) for agent in agents], fontsize=9)
    ax.xaxis.tick_top()
    ax.set_yticks(range(len(settings)), [_setting_label(*s) for s in settings], fontsize=9)
    bar = fig.colorbar(image, ax=ax, fraction=0.04, pad=0.02, format=_percent_axis())
    bar.set_label(f"{title.lower()} (colour scale fitted to the data)", fontsize=8)
    ax.set_title(f"{title} per agent and setting; 95% Wilson interval in brackets [%]", fontsize=10, pad=12)
    fig.tight_layout()
    return fig


def plot_distribution(plt, records: Sequence[dict], metric: str, label: str, clip: float | None):
    """Box plots of a metric per agent (rows), one panel per suite; None without values."""
    agents = _agents(records)
    suites = sorted({r["suite"] for r in records}, key=lambda s: group_order((s,), ("suite",)))
    if not agents:
        return None
    fig, axes = plt.subplots(
        1,
        len(suites),
        figsize=(1.8 + 3.6 * len(suites), 1.0 + 0.38 * len(agents)),
        squeeze=False,
        sharey=True,
    )
    for ax, suite in zip(axes[0], suites, strict=True):
        data = []
        for agent in agents:
            values = [r["metrics"][metric] for r in records if r["agent"] == agent and r["suite"] == suite]
            values = [v for v in values if v is not None]
            data.append([min(v, clip) for v in values] if clip is not None else values)
        ax.boxplot([d or [np.nan] for d in data], orientation="horizontal", widths=0.6, showfliers=True)
        ax.set_title(suite, fontsize=10)
        ax.set_xlabel(label, fontsize=9)
        ax.grid(axis="x", alpha=0.3)
    axes[0][0].set_yticks(range(1, len(agents) + 1), agents, fontsize=9)
    axes[0][0].invert_yaxis()
    fig.tight_layout()
    return fig


def episode_id(record: dict) -> str:
    """``suite/setting/index``: the same episode for every agent."""
    return f"{record['suite']}/{record['setting']}/{record['index']}"


def critical_episode(records: Sequence[dict]) -> str | None:
    """The episode (suite/setting/index) with a collision or else the smallest minimum TTC of any agent."""
    if not records:
        return None

    def badness(record: dict) -> tuple:
        ttc = record["metrics"]["min_ttc"]
        return (not record["metrics"]["collision"], math.inf if ttc is None else ttc, record["key"])

    return episode_id(min(records, key=badness))


def _outcome(record: dict) -> str:
    metrics = record["metrics"]
    return "collision" if metrics["collision"] else "success" if metrics["success"] else "no goal"


def plot_timeline(plt, records: Sequence[dict], episode: str):
    """The mode of every agent (one row each) over one episode, each transition marked."""
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    records = sorted(records, key=lambda r: group_order((r["agent"],), ("agent",)))
    modes = {m.label: m for m in Mode}
    actions = {a.label: a for a in Action}
    fig, ax = plt.subplots(figsize=(10.0, 1.6 + 0.5 * len(records)))
    for k, record in enumerate(records):
        start = 0.0
        for decision in record["timeline"]:  # the mode held from the decision before to this time
            mode = modes[decision["mode"]]
            ax.barh(
                k,
                decision["time"] - start,
                left=start,
                height=0.55,
                color=MODE_COLORS[mode],
                edgecolor="white",
            )
            action = actions.get(decision["hmdp_action"])
            if action in ACTION_MARKERS:
                ax.plot(start, k, ACTION_MARKERS[action], color="black", markersize=7, mfc="white", zorder=3)
            start = decision["time"]
        if record["metrics"]["collision"]:
            ax.plot(start, k, "X", color="#d62728", markersize=13, markeredgecolor="black", zorder=4)
    ax.set_yticks(range(len(records)), [f"{r['agent']} ({_outcome(r)})" for r in records], fontsize=9)
    ax.invert_yaxis()
    ax.set_xlabel("time [s]")
    ax.set_xlim(left=0.0)
    recorded = _recorded_span(ax, records)
    ax.grid(axis="x", alpha=0.3)
    seed = records[0]["seed"] if records else "?"
    ax.set_title(f"Modes over episode {episode} (seed {seed})", fontsize=10)
    handles = [Patch(color=MODE_COLORS[m], label=f"{int(m)} {m.label}") for m in Mode]
    handles += [
        Line2D([], [], marker=marker, color="black", mfc="white", linestyle="", label=action.label)
        for action, marker in ACTION_MARKERS.items()
    ]
    handles.append(
        Line2D([], [], marker="X", color="#d62728", markeredgecolor="black", linestyle="", label="collision")
    )
    if recorded is not None:
        handles.append(Patch(facecolor="white", edgecolor="#555555", hatch="//", label=recorded))
    ax.legend(handles=handles, loc="upper left", bbox_to_anchor=(1.01, 1.0), ncol=2, fontsize=8, frameon=False,
              title="mode (env action), transition", title_fontsize=8)  # fmt: skip
    fig.tight_layout()
    return fig


def recording_end(records: Sequence[dict]) -> float | None:
    """Where the recording of an episode's recorded traffic ends [s] (its records' ``recording_end``),
    or None: generated traffic, or a recording that lasts the whole episode."""
    ends = {r["recording_end"] for r in records if r.get("recording_end") is not None}
    if not ends:
        return None
    end = min(ends)
    longest = max(r["metrics"]["duration"] for r in records)
    return end if end < longest else None


def _recorded_span(ax, records: Sequence[dict]) -> str | None:
    """Hatch the part of the timeline past the recording's end (its vehicles then drive as IDM
    drivers from their last recorded state); the legend's label, or None if nothing is hatched."""
    end = recording_end(records)
    if end is None:
        return None
    longest = max(r["metrics"]["duration"] for r in records)
    ax.axvspan(end, longest, facecolor="none", edgecolor="#555555", hatch="//", lw=0.0, zorder=0)
    ax.axvline(end, color="#555555", lw=1.0, ls="--", zorder=2)
    return f"past the recording (t > {end:g} s): IDM traffic"
