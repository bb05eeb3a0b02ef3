"""The benchmark's plots: rates per agent x setting, distributions, one episode's decision timeline."""

from __future__ import annotations

import math
import sys
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from agents.evaluation.statistics import group_order
from hmdp_gym.hmdp import Mode


def make_plots(
    out: Path, records: Sequence[dict], setting_rows: Sequence[dict], timeline_episode: str | None
) -> list[Path]:
    """Write ``plots/*.png``; returns the files written."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    plots = out / "plots"
    plots.mkdir(exist_ok=True)
    written = []
    agents = sorted({r["agent"] for r in setting_rows}, key=lambda a: group_order((a,), ("agent",)))
    settings = sorted(
        {(r["suite"], r["setting"]) for r in setting_rows},
        key=lambda s: group_order(s, ("suite", "setting")),
    )
    index = {(r["agent"], r["suite"], r["setting"]): r for r in setting_rows}
    for metric, title in (("collision_rate", "Collision rate"), ("success_rate", "Success rate")):
        fig, ax = plt.subplots(figsize=(max(6.0, 0.35 * len(settings) * len(agents) + 2), 4.2))
        width = 0.8 / max(len(agents), 1)
        for a, agent in enumerate(agents):
            xs, heights, low, high = [], [], [], []
            for s, key in enumerate(settings):
                row = index.get((agent, *key))
                if row is None:
                    continue
                xs.append(s + (a - (len(agents) - 1) / 2) * width)
                heights.append(row[metric])
                low.append(max(row[metric] - row[f"{metric}_low"], 0.0))
                high.append(max(row[f"{metric}_high"] - row[metric], 0.0))
            ax.bar(xs, heights, width, yerr=[low, high], capsize=2, label=agent)
        ax.set_xticks(range(len(settings)))
        labels = [
            setting if suite in ("random", "adversarial", setting) else f"{suite}/{setting}"
            for suite, setting in settings
        ]
        ax.set_xticklabels(labels, rotation=60, ha="right", fontsize=8)
        ax.set_ylim(0, 1.05)
        ax.set_ylabel(f"{title.lower()} (95% Wilson interval)")
        ax.set_title(f"{title} per agent x setting")
        ax.legend(fontsize=8)
        fig.tight_layout()
        path = plots / f"{metric}.png"
        fig.savefig(path, dpi=110)
        plt.close(fig)
        written.append(path)
    suites = sorted({r["suite"] for r in records}, key=lambda s: group_order((s,), ("suite",)))
    for metric, label, clip in (
        ("min_ttc", "minimum TTC [s] (clipped at 10 s)", 10.0),
        ("time_to_goal", "time to goal [s] (successful episodes)", None),
    ):
        fig, axes = plt.subplots(1, len(suites), figsize=(4.5 * len(suites) + 1, 4.0), squeeze=False)
        for ax, suite in zip(axes[0], suites, strict=True):
            data = []
            for agent in agents:
                values = [
                    r["metrics"][metric] for r in records if r["agent"] == agent and r["suite"] == suite
                ]
                values = [v for v in values if v is not None]
                data.append([min(v, clip) for v in values] if clip is not None else values)
            ax.boxplot([d if d else [np.nan] for d in data], tick_labels=agents, showfliers=True)
            ax.set_title(suite)
            ax.set_ylabel(label)
            ax.tick_params(axis="x", rotation=30, labelsize=8)
        fig.tight_layout()
        path = plots / f"{metric}.png"
        fig.savefig(path, dpi=110)
        plt.close(fig)
        written.append(path)
    chosen = timeline_episode or critical_episode(records)
    if chosen is not None and not any(_episode_id(r) == chosen for r in records):
        print(
            f"warning: --timeline-episode {chosen} is not among the episodes; plotting the most critical one",
            file=sys.stderr,
        )
        chosen = critical_episode(records)
    if chosen is not None:
        path = plots / "timeline.png"
        plot_timeline(path, [r for r in records if _episode_id(r) == chosen], chosen)
        written.append(path)
    return written


def _episode_id(record: dict) -> str:
    """``suite/setting/index``: the same episode for every agent."""
    return f"{record['suite']}/{record['setting']}/{record['index']}"


def critical_episode(records: Sequence[dict]) -> str | None:
    """The episode (suite/setting/index) with the smallest minimum TTC of any agent."""
    if not records:
        return None

    def badness(record: dict) -> tuple:
        ttc = record["metrics"]["min_ttc"]
        return (not record["metrics"]["collision"], math.inf if ttc is None else ttc, record["key"])

    return _episode_id(min(records, key=badness))


def plot_timeline(path: Path, records: Sequence[dict], episode: str) -> None:
    """The modes s(t) of every agent over one episode (paper numbering), actions annotated."""
    import matplotlib.pyplot as plt

    records = sorted(records, key=lambda r: group_order((r["agent"],), ("agent",)))
    modes = {m.label: m.paper_id for m in Mode}
    fig, ax = plt.subplots(figsize=(9, 1.2 + 0.9 * max(len(records), 1)))
    for k, record in enumerate(records):
        offset = 0.08 * (k - (len(records) - 1) / 2)
        times = [0.0] + [d["time"] for d in record["timeline"]]
        ys = [modes[record["timeline"][0]["mode"]] + offset] + [
            modes[d["mode"]] + offset for d in record["timeline"]
        ]
        outcome = (
            "collision"
            if record["metrics"]["collision"]
            else "success"
            if record["metrics"]["success"]
            else "no goal"
        )
        ax.step(times, ys, where="pre", label=f"{record['agent']} ({outcome})")
        if record["metrics"]["collision"]:
            ax.plot(times[-1], ys[-1], "kx", markersize=9)
        for d in record["timeline"]:
            if d["hmdp_action"] not in (None, "Maintain"):
                ax.annotate(d["hmdp_action"], (d["time"], modes[d["mode"]] + offset), fontsize=6, rotation=45)
    ax.set_yticks(list(modes.values()))
    ax.set_yticklabels([f"{v} {k}" for k, v in modes.items()])
    ax.set_xlabel("time [s]")
    seed = records[0]["seed"] if records else "?"
    ax.set_title(f"Decision timeline, episode {episode} (seed {seed})")
    ax.legend(fontsize=7, loc="best")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
