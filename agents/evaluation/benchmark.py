"""The benchmark: every agent on every scenario suite, with tables, plots and videos.

``hmdp-benchmark`` (or ``python scripts/benchmark.py``) runs ``--episodes`` episodes of every
agent on every setting of every suite and writes, in ``--out``:

* ``episodes.jsonl``  one line per finished episode, appended and flushed as it finishes: its key
  (agent, suite, setting, index), seed, every metric of :mod:`hmdp_gym.metrics` and the decision
  timeline (time, mode, hmdp_action per decision); wall-clock numbers (decision times, episode wall
  time) live apart, under ``"timing"``, so two runs can be compared without them;
* ``summary.csv`` / ``summary.md``  per agent x suite: episodes, collisions (all and at fault) with a
  95 % Wilson interval on the collision rate, success rate, time to goal, minimum gap, minimum TTC,
  RSS seconds, aborts, jerk, HMDP cost, decision time mean / p99; ``summary_by_setting.csv`` the
  rates per agent x setting; ``run.json`` the package version, git commit, arguments, env config
  and seeds;
* ``plots/*.png``  collision and success rates per agent x setting with their intervals, the
  distributions of minimum TTC and time to goal, the decision timeline of one episode;
* ``videos/*.mp4`` (``--video K``)  the K worst episodes of each agent (by minimum TTC), re-run with
  ``render_mode="rgb_array"`` (same seed, same episode).

Seeds: episode ``i`` of ``setting`` in ``suite`` has the seed ``episode_seed(--seed, suite, setting,
i)``, independent of the agent (every agent meets the same episodes) and of the number of workers.
The ``paper`` suite and scenario files are fixed scenarios; the env and the agents are
deterministic, so they run one episode per agent whatever ``--episodes`` says (copies would be
identical and would narrow the intervals falsely).

Resumable: ``--resume`` keeps the episodes already in ``episodes.jsonl`` (a truncated last line,
left by a kill mid-write, is cut off) and runs only the missing ones. Parallel: ``--workers N``
processes (default: all cores), or ``--backend ray`` on a Ray cluster (``--address`` to join one;
``pip install 'hmdp-gym[distributed]'``; every node needs hmdp-gym installed).
"""

from __future__ import annotations

import argparse
import csv
import hashlib
import importlib.util
import itertools
import json
import math
import os
import subprocess
import sys
import tempfile
import threading
import time
import traceback
import warnings
from collections import defaultdict
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

import hmdp_gym
from agents import AGENT_NAMES, make_agent
from hmdp_gym import scenarios
from hmdp_gym.hmdp import Mode
from hmdp_gym.roles import ROLES
from hmdp_gym.scenarios import adversarial
from hmdp_gym.scenarios.schema import load_scenario_file

SUITES = ("paper", "random", "nominal", "adversarial")
FIXED_SUITES = ("paper", "file")  # deterministic single scenarios: one episode per agent
LOW_LEVELS = ("mpc", "ideal")
BACKENDS = ("process", "ray")
DEFAULT_AGENTS = AGENT_NAMES
DEFAULT_SUITES = ("random",)
DEFAULT_EPISODES = 3  # per agent x setting: the default command finishes in a few minutes
DEFAULT_OUT = "runs/benchmark"
EPISODES_FILE = "episodes.jsonl"
RUN_FILE = "run.json"
RL_AGENTS = ("dqn", "ppo", "maskable-ppo")  # expensive to load: one instance per process
Z_95 = 1.959963984540054  # standard normal quantile of 0.975
RESUME_KEYS = ("seed", "low_level", "full_duration", "model")  # arguments a resumed run must share
RANDOM_SUITE_SETTINGS = tuple(scenarios.traffic_settings())


# --------------------------------------------------------------------------- episodes
@dataclass(frozen=True)
class EpisodeTask:
    """One episode to run: an agent on one setting of one suite, with its seed.

    :param suite: ``"paper"``, ``"random"``, ``"nominal"``, ``"adversarial"`` or ``"file"``
    :param setting: the traffic setting, adversarial kind, ``"paper"``, ``"nominal"`` or file stem
    :param index: episode number within agent x setting
    :param seed: the env's (and agent's) seed, from :func:`episode_seed`
    :param scenario_file: the JSON file of a ``"file"`` suite setting
    :param full_duration: run to the scenario's duration instead of ending at the goal
    :param model_path: an RL agent's model file (None: the shipped one)
    """

    agent: str
    suite: str
    setting: str
    index: int
    seed: int
    low_level: str = "mpc"
    scenario_file: str | None = None
    full_duration: bool = False
    model_path: str | None = None

    @property
    def key(self) -> str:
        """The episode's identity in ``episodes.jsonl``: agent|suite|setting|index."""
        return episode_key(self.agent, self.suite, self.setting, self.index)


def episode_key(agent: str, suite: str, setting: str, index: int) -> str:
    return f"{agent}|{suite}|{setting}|{index}"


def episode_seed(base_seed: int, suite: str, setting: str, index: int) -> int:
    """Seed of episode ``index`` of ``setting`` in ``suite``: agent-independent, in [0, 2³²)."""
    digest = hashlib.sha256(f"{base_seed}/{suite}/{setting}/{index}".encode()).digest()
    return int.from_bytes(digest[:4], "little")


def env_config(task: EpisodeTask) -> dict:
    """The ``hmdp-lane-change-v0`` config of a task's episode."""
    config: dict[str, Any] = {"low_level": task.low_level, "terminate_on_goal": not task.full_duration}
    if task.suite == "random":
        config.update(scenario="random", traffic_settings=[task.setting])
    elif task.suite in ("paper", "nominal"):
        config["scenario"] = task.suite
    elif task.suite == "adversarial":
        config["scenario"] = adversarial.adversarial_scenario(task.setting, np.random.default_rng(task.seed))
    elif task.suite == "file":
        config["scenario"] = task.scenario_file
    else:
        raise ValueError(f"suite: unknown suite {task.suite!r}")
    return config


_AGENT_CACHE: dict[tuple[str, str | None], Any] = {}


def _set_single_thread() -> None:
    """One BLAS/torch thread per process: workers run side by side, results do not depend on it."""
    if "torch" in sys.modules:
        sys.modules["torch"].set_num_threads(1)


def _agent_for(task: EpisodeTask, env: gym.Env):
    """A fresh agent for the episode; RL agents (a model load each) are built once per process."""
    if task.agent not in RL_AGENTS:
        return make_agent(task.agent, env)
    cache_key = (task.agent, task.model_path)
    if cache_key not in _AGENT_CACHE:
        kwargs = {} if task.model_path is None else {"model_path": task.model_path}
        _AGENT_CACHE[cache_key] = make_agent(task.agent, env, **kwargs)
        _set_single_thread()
    return _AGENT_CACHE[cache_key]


def run_episode(task: EpisodeTask, on_low_level_step: Callable[[gym.Env], None] | None = None) -> dict:
    """Run one episode and return its ``episodes.jsonl`` record.

    :param on_low_level_step: called with the unwrapped env after every low-level step (videos)
    """
    start = time.perf_counter()
    render_mode = "rgb_array" if on_low_level_step is not None else None
    config = env_config(task)
    env = gym.make(hmdp_gym.ENV_ID, config=config, render_mode=render_mode)
    per_decision = on_low_level_step is not None and not _hook_low_level(env, on_low_level_step)
    agent = _agent_for(task, env)
    obs, info = env.reset(seed=task.seed)
    agent.reset(seed=task.seed)
    if on_low_level_step is not None:
        on_low_level_step(env.unwrapped)
    timeline: list[dict] = []
    decision_times: list[float] = []
    while True:
        t0 = time.perf_counter()
        action = agent.act(obs, info)
        elapsed = time.perf_counter() - t0
        diagnostics = agent.diagnostics or {}
        decision_times.append(float(diagnostics.get("decision_time_s", elapsed)))
        obs, _, terminated, truncated, info = env.step(action)
        if per_decision:
            on_low_level_step(env.unwrapped)
        entry = {"time": info["time"], "mode": info["mode"], "hmdp_action": info["hmdp_action"]}
        if info["invalid_action"]:
            entry["invalid_action"] = True
        if diagnostics.get("fallback"):
            entry["fallback"] = True
        timeline.append(entry)
        if terminated or truncated:
            break
    env.close()
    record = {
        "key": task.key,
        "agent": task.agent,
        "suite": task.suite,
        "setting": task.setting,
        "index": task.index,
        "seed": task.seed,
        "low_level": task.low_level,
        "scenario": info["scenario"],
        "decisions": len(timeline),
        "metrics": info["metrics"],
        "timeline": timeline,
        "timing": {"decision_time_s": decision_times, "wall_time_s": time.perf_counter() - start},
    }
    if isinstance(config["scenario"], dict) and "description" in config["scenario"]:
        record["description"] = config["scenario"]["description"]
    return record


def _hook_low_level(env: gym.Env, callback: Callable[[gym.Env], None]) -> bool:
    """Call ``callback`` after each low-level step of the env (a video frame every T_l).

    Returns False if the env has no low-level step to hook (then: a frame per decision).
    """
    base = env.unwrapped
    original = getattr(base, "_low_level_step", None)
    if not callable(original):  # pragma: no cover - depends on the env's internals
        return False

    def step_and_call() -> None:
        original()
        callback(base)

    base._low_level_step = step_and_call
    return True


def comparable(record: dict) -> dict:
    """A record without its wall-clock fields, for comparing runs."""
    return {key: value for key, value in record.items() if key != "timing"}


# --------------------------------------------------------------------------- planning
def plan_tasks(
    agents: Sequence[str],
    suites: dict[str, list[str]],
    episodes: int,
    seed: int,
    low_level: str = "mpc",
    files: dict[str, str] | None = None,
    full_duration: bool = False,
    models: dict[str, str] | None = None,
) -> list[EpisodeTask]:
    """Every (agent, suite, setting, index) to run, ordered so that all agents advance together.

    :param suites: suite -> its settings (``"file"`` -> file stems, paths in ``files``)
    :param models: RL agent -> model file, for agents not using their shipped model
    """
    tasks = []
    for suite, settings in suites.items():
        count = 1 if suite in FIXED_SUITES else episodes
        for setting in settings:
            for index in range(count):
                seed_i = episode_seed(seed, suite, setting, index)
                for agent in agents:
                    tasks.append(
                        EpisodeTask(
                            agent=agent,
                            suite=suite,
                            setting=setting,
                            index=index,
                            seed=seed_i,
                            low_level=low_level,
                            scenario_file=(files or {}).get(setting) if suite == "file" else None,
                            full_duration=full_duration,
                            model_path=(models or {}).get(agent),
                        )
                    )
    return tasks


# --------------------------------------------------------------------------- episodes.jsonl
class EpisodesFileError(ValueError):
    """``episodes.jsonl`` holds a damaged line that is not the last one."""


def read_episodes(path: Path, repair: bool = False) -> list[dict]:
    """The records of ``episodes.jsonl``, one per complete line.

    A last line without its newline or not valid JSON (a kill mid-write) is dropped and, with
    ``repair``, cut from the file so that appending continues on a clean line. A damaged line
    elsewhere raises :class:`EpisodesFileError`.
    """
    if not path.exists():
        return []
    data = path.read_bytes()
    records: list[dict] = []
    offset = good_end = 0
    number = 0
    while offset < len(data):
        number += 1
        newline = data.find(b"\n", offset)
        if newline < 0:  # the last line lost its newline: cut off mid-write
            break
        line, following = data[offset:newline], newline + 1
        if line.strip():
            record = _parse_line(line)
            if record is None:
                if data[following:].strip():
                    raise EpisodesFileError(f"{path}: line {number} is not a valid episode record")
                break
            records.append(record)
        offset = good_end = following
    if repair and good_end < len(data):
        with open(path, "r+b") as handle:
            handle.truncate(good_end)
    return records


def _parse_line(line: bytes) -> dict | None:
    try:
        record = json.loads(line)
    except (json.JSONDecodeError, UnicodeDecodeError):
        return None
    return record if isinstance(record, dict) and "key" in record and "metrics" in record else None


# --------------------------------------------------------------------------- statistics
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
    for group, members in sorted(groups.items(), key=lambda item: _group_order(item[0], by)):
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
            decision_time_mean_ms=1e3 * float(np.mean(times)) if times else None,
            decision_time_p99_ms=1e3 * float(np.percentile(times, 99)) if times else None,
        )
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
        rows.append(row)
    return rows


TIMING_COLUMNS = ("decision_time_mean_ms", "decision_time_p99_ms")
SPREAD_METRICS = ("rss_seconds", "aborts", "max_jerk", "max_lateral_acceleration", "mean_speed", "cost")


def _group_order(group: tuple, by: Sequence[str]) -> tuple:
    """Agents in AGENT_NAMES order, suites in SUITES order, the rest alphabetically."""
    order = []
    for field, value in zip(by, group, strict=True):
        if field == "agent":
            order.append((AGENT_NAMES.index(value) if value in AGENT_NAMES else len(AGENT_NAMES), value))
        elif field == "suite":
            order.append(((SUITES + ("file",)).index(value) if value in SUITES + ("file",) else 99, value))
        else:
            order.append((0, str(value)))
    return tuple(order)


# --------------------------------------------------------------------------- reports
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
    "| agent | suite | episodes | collisions (at fault) | collision rate [95% CI] | success [95% CI] "
    "| time to goal [s] | min gap [m] mean / worst | min TTC [s] median / worst | RSS [s] | aborts "
    "| max jerk [m/s³] | cost J | decision [ms] mean / p99 |"
)
MD_NOTE = (
    'Collision rates carry a 95% Wilson interval; "at fault" excludes rear-end hits on an ego lying wholly '
    "in the hitter's lane. Time to goal: mean ± standard deviation over successful episodes. Min gap: "
    "bumper-to-bumper gap to any of Or, Og, Ob while the ego's body overlaps its lane (negative: overlap). "
    "Min TTC: median over episodes (∞: never closing on anything) and worst. RSS: seconds below the RSS safe "
    "distance. Aborts: Returns per episode. Max jerk, cost J: means (± std). Decision time: wall clock per "
    "decision on this machine. summary.csv has every column, with standard deviations."
)


def markdown_table(rows: Sequence[dict]) -> str:
    """The per agent x suite table of ``summary.md``."""
    lines = [MD_HEADER, "|" + "---|" * MD_HEADER.count(" | ") + "---|"]
    for r in rows:
        lines.append(
            f"| {r['agent']} | {r['suite']} | {r['episodes']} | {r['collisions']} ({r['collisions_at_fault']}) "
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


def write_csv(path: Path, rows: Sequence[dict]) -> None:
    if not rows:
        path.write_text("")
        return
    with open(path, "w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=list(rows[0]))
        writer.writeheader()
        for row in rows:
            writer.writerow({k: ("" if v is None else v) for k, v in row.items()})


def write_markdown(path: Path, rows: Sequence[dict], setting_rows: Sequence[dict], meta: dict) -> None:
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
        f"{meta['arguments']['seed']}; episodes end {'at the scenario duration' if meta['arguments']['full_duration'] else 'at the goal'}.",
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


# --------------------------------------------------------------------------- plots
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
    agents = sorted({r["agent"] for r in setting_rows}, key=lambda a: _group_order((a,), ("agent",)))
    settings = sorted(
        {(r["suite"], r["setting"]) for r in setting_rows},
        key=lambda s: _group_order(s, ("suite", "setting")),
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
    suites = sorted({r["suite"] for r in records}, key=lambda s: _group_order((s,), ("suite",)))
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

    records = sorted(records, key=lambda r: _group_order((r["agent"],), ("agent",)))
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


# --------------------------------------------------------------------------- videos
def worst_episodes(records: Sequence[dict], agent: str, k: int) -> list[dict]:
    """The ``k`` worst episodes of ``agent``: collisions first, then by minimum TTC."""

    def badness(record: dict) -> tuple:
        ttc = record["metrics"]["min_ttc"]
        return (not record["metrics"]["collision"], math.inf if ttc is None else ttc, record["key"])

    return sorted((r for r in records if r["agent"] == agent), key=badness)[:k]


def record_video(task: EpisodeTask, path: Path) -> dict:
    """Re-run ``task`` with rendering, a frame per low-level step, and write an MP4; returns the record."""
    import imageio.v2 as imageio

    os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
    frames: list[np.ndarray] = []
    record = run_episode(task, on_low_level_step=lambda env: frames.append(_even(env.render())))
    duration = record["metrics"]["duration"]
    fps = (len(frames) - 1) / duration if duration > 0 and len(frames) > 1 else 1.0  # real time
    imageio.mimwrite(path, frames, fps=fps, macro_block_size=1)
    return record


def _even(frame: np.ndarray) -> np.ndarray:
    """Crop a frame to even dimensions (H.264's 4:2:0 needs them)."""
    h, w = frame.shape[:2]
    return frame[: h - h % 2, : w - w % 2]


# --------------------------------------------------------------------------- execution
THREAD_VARIABLES = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
"""Worker environment: one BLAS thread each (set before numpy loads), so N workers use N cores."""


def _worker_init() -> None:
    """Set up a worker process: quiet warnings, and exit once the benchmark process is gone.

    The benchmark process is ``multiprocessing.parent_process()`` (also under forkserver, where
    the OS parent is the fork server, which lives on while its children do).
    """
    import multiprocessing.connection

    warnings.filterwarnings("ignore")
    parent = multiprocessing.parent_process()
    if parent is None:  # pragma: no cover - not started by multiprocessing
        return

    def watch() -> None:  # a killed benchmark would otherwise leave its workers blocked for ever
        multiprocessing.connection.wait([parent.sentinel])
        os._exit(1)

    threading.Thread(target=watch, name="parent-watchdog", daemon=True).start()


PRELOAD = (
    "agents.evaluation.benchmark",
    "hmdp_gym.lane_change_env",
    "agents.planning.hmdp_mpc",
    "agents.planning.rule_based",
)
"""Modules a forkserver imports once for all workers (numpy, gymnasium, highway-env, OSQP, ...)."""


def _context(multiprocessing):
    """A fresh-interpreter start method: forkserver with the heavy imports preloaded (Linux), else spawn.

    Never plain fork: the benchmark process may hold threads (tqdm, torch) that fork would copy.
    """
    if "forkserver" in multiprocessing.get_all_start_methods():
        context = multiprocessing.get_context("forkserver")
        context.set_forkserver_preload(list(PRELOAD))
        return context
    return multiprocessing.get_context("spawn")  # pragma: no cover - not Linux


def _run_process(tasks: Sequence[EpisodeTask], workers: int, on_result: Callable[[dict], None]) -> None:
    """Run the tasks in this process (1 worker) or in ``workers`` worker processes."""
    if workers <= 1:
        for task in tasks:
            on_result(run_task(task))
        return
    import multiprocessing
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait

    context = _context(multiprocessing)
    saved = {name: os.environ.get(name) for name in THREAD_VARIABLES}
    os.environ.update(THREAD_VARIABLES)  # inherited by the workers before they import numpy
    executor = ProcessPoolExecutor(max_workers=workers, mp_context=context, initializer=_worker_init)
    queue = iter(tasks)
    try:
        # A bounded number in flight: little is lost or left running when the run is stopped.
        pending = {executor.submit(run_task, task) for task in itertools.islice(queue, 2 * workers)}
        while pending:
            done, pending = wait(pending, return_when=FIRST_COMPLETED)
            for future in done:
                on_result(future.result())
                pending |= {executor.submit(run_task, task) for task in itertools.islice(queue, 1)}
    except BaseException:
        executor.shutdown(wait=False, cancel_futures=True)
        raise
    finally:
        for name, value in saved.items():
            if value is None:
                os.environ.pop(name, None)
            else:
                os.environ[name] = value
    executor.shutdown(wait=True)


def _run_ray(
    tasks: Sequence[EpisodeTask], workers: int, address: str | None, on_result: Callable[[dict], None]
) -> None:
    """Run the tasks as Ray tasks: on a local Ray with ``workers`` CPUs, or on the cluster at ``address``."""
    import ray

    runtime_env = {"env_vars": dict(THREAD_VARIABLES)}
    if address is None:
        ray.init(num_cpus=workers, include_dashboard=False, log_to_driver=False, runtime_env=runtime_env)
    else:
        ray.init(address=address, log_to_driver=False, runtime_env=runtime_env)
        workers = max(1, int(ray.cluster_resources().get("CPU", workers)))
    try:
        remote = ray.remote(num_cpus=1)(_ray_episode)
        queue = iter(tasks)
        pending = [remote.remote(task) for task in itertools.islice(queue, 2 * workers)]
        while pending:
            done, pending = ray.wait(pending, num_returns=1)
            for ref in done:
                on_result(ray.get(ref))
                pending.extend(remote.remote(task) for task in itertools.islice(queue, 1))
    finally:
        ray.shutdown()


def _ray_episode(task: EpisodeTask) -> dict:
    warnings.filterwarnings("ignore")  # Ray manages its workers' lives
    return run_task(task)


class EpisodeError(RuntimeError):
    """An episode raised: the message names its key and seed."""


def run_task(task: EpisodeTask) -> dict:
    """:func:`run_episode`, with any error re-raised naming the episode."""
    try:
        return run_episode(task)
    except Exception as error:
        raise EpisodeError(
            f"episode {task.key} (seed {task.seed}) failed: {type(error).__name__}: {error}"
        ) from error


# --------------------------------------------------------------------------- metadata
def git_state() -> tuple[str | None, bool | None]:
    """(commit, has uncommitted changes) of the checkout the package runs from, or (None, None)."""
    root = Path(__file__).resolve().parents[1]
    try:
        commit = subprocess.run(
            ["git", "-C", str(root), "rev-parse", "HEAD"],
            capture_output=True,
            text=True,
            timeout=10,
            check=True,
        ).stdout.strip()
        status = subprocess.run(
            ["git", "-C", str(root), "status", "--porcelain", "--untracked-files=no"],
            capture_output=True,
            text=True,
            timeout=10,
            check=True,
        ).stdout
    except (OSError, subprocess.SubprocessError):
        return None, None
    return commit or None, bool(status.strip())


def _env_config_snapshot(low_level: str, full_duration: bool) -> dict:
    env = gym.make(hmdp_gym.ENV_ID, config={"low_level": low_level, "terminate_on_goal": not full_duration})
    config = {k: v for k, v in env.unwrapped.config.items() if k not in ("scenario", "traffic_settings")}
    env.close()
    return json.loads(json.dumps(config, default=str))


# --------------------------------------------------------------------------- command line
def _int_at_least(minimum: int):
    """An argparse type: an integer >= ``minimum``."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected an integer >= {minimum}, got {text!r}") from None
        if value < minimum:
            raise argparse.ArgumentTypeError(f"must be >= {minimum}, got {value}")
        return value

    return parse


_positive_int = _int_at_least(1)
_nonnegative_int = _int_at_least(0)


def _default_workers() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        return os.cpu_count() or 1


EPILOG = """examples:
  hmdp-benchmark                                    all agents, every random setting, 3 episodes each
  hmdp-benchmark --agents hmdp-mpc rule-based --suite adversarial --episodes 20 --video 2
  hmdp-benchmark --suite random --settings dense-sudden-stopped dense-sudden-slow --episodes 100 --resume
  hmdp-benchmark --suite paper my_scenario.json --low-level ideal
  hmdp-benchmark --backend ray --address auto --episodes 500      on a running Ray cluster
"""


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="hmdp-benchmark",
        description="Benchmark decision makers on hmdp-lane-change-v0: every agent on every scenario suite.",
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    add = parser.add_argument
    add(
        "--agents",
        nargs="+",
        default=None,
        metavar="NAME",
        help=f"agents, any of {', '.join(AGENT_NAMES)} (default: all; RL agents whose model is missing are then skipped with a note)",
    )
    add(
        "--suite",
        nargs="+",
        default=list(DEFAULT_SUITES),
        metavar="SUITE",
        help=f"suites: {', '.join(SUITES)} or scenario JSON files (default: random)",
    )
    add(
        "--settings",
        nargs="+",
        default=None,
        metavar="NAME",
        help="a subset of the random traffic settings and adversarial kinds (default: all of the chosen suites)",
    )
    add(
        "--episodes",
        type=_positive_int,
        default=DEFAULT_EPISODES,
        help=f"episodes per agent x setting; fixed scenarios run once (default: {DEFAULT_EPISODES})",
    )
    add(
        "--seed",
        type=_nonnegative_int,
        default=0,
        help="base seed; every episode's seed derives from it, the suite, setting and index (default: 0)",
    )
    add(
        "--low-level",
        choices=LOW_LEVELS,
        default="mpc",
        help="low-level controller of the env (default: mpc)",
    )
    add(
        "--full-duration",
        action="store_true",
        help="run every episode to its scenario's duration instead of ending it at the goal",
    )
    add("--out", default=DEFAULT_OUT, metavar="DIR", help=f"output directory (default: {DEFAULT_OUT})")
    add(
        "--resume", action="store_true", help="keep the episodes already in DIR and run only the missing ones"
    )
    add("--overwrite", action="store_true", help="discard a previous run in DIR")
    add(
        "--workers",
        type=_positive_int,
        default=None,
        metavar="N",
        help="parallel processes, or Ray CPUs of a local Ray (default: all cores)",
    )
    add(
        "--backend",
        choices=BACKENDS,
        default="process",
        help="local processes or Ray tasks (default: process)",
    )
    add(
        "--address",
        default=None,
        help="address of a Ray cluster to join, e.g. auto (with --backend ray; default: start a local Ray)",
    )
    add(
        "--model",
        action="append",
        metavar="NAME=PATH",
        help="an RL agent's model file instead of its shipped one, e.g. dqn=runs/dqn/best_model.zip (repeatable)",
    )
    add(
        "--video",
        type=_nonnegative_int,
        default=0,
        metavar="K",
        help="MP4s of the K worst episodes of each agent, by min TTC (default: 0)",
    )
    add(
        "--timeline-episode",
        default=None,
        metavar="SUITE/SETTING/INDEX",
        help="episode shown in plots/timeline.png (default: the most critical one)",
    )
    add("--no-plots", action="store_true", help="skip plots/*.png")
    add("--no-progress", action="store_true", help="no progress bar")
    return parser


@dataclass
class Setup:
    """Validated arguments: what to run and where."""

    agents: list[str]
    suites: dict[str, list[str]]
    files: dict[str, str]
    out: Path
    workers: int
    skipped: list[tuple[str, str]]
    models: dict[str, str]


def _validate(parser: argparse.ArgumentParser, args: argparse.Namespace) -> Setup:
    """Check every argument before any episode runs; ``parser.error`` (exit 2) names the bad one."""
    explicit_agents = args.agents is not None
    agents = list(dict.fromkeys(args.agents if explicit_agents else DEFAULT_AGENTS))
    for name in agents:
        if name not in AGENT_NAMES:
            parser.error(f"--agents: unknown agent {name!r}; expected any of {list(AGENT_NAMES)}")
    suites: dict[str, list[str]] = {}
    files: dict[str, str] = {}
    for item in dict.fromkeys(args.suite):
        if item in SUITES:
            suites[item] = {
                "paper": ["paper"],
                "nominal": ["nominal"],
                "random": list(RANDOM_SUITE_SETTINGS),
                "adversarial": adversarial.adversarial_kinds(),
            }[item]
            continue
        if not (item.endswith(".json") or Path(item).exists()):
            parser.error(
                f"--suite: unknown suite {item!r}; expected any of {list(SUITES)} or a scenario JSON file"
            )
        try:
            load_scenario_file(item)
        except ValueError as error:
            parser.error(f"--suite: {item}: {error}")
        stem = Path(item).stem
        if stem in files or stem in SUITES:
            parser.error(
                f"--suite: two scenario files named {stem!r} (or a file named like a suite); rename one"
            )
        files[stem] = str(Path(item).resolve())
    if files:
        suites["file"] = list(files)
    if args.settings is not None:
        selectable = {
            name: suite for suite in ("random", "adversarial") if suite in suites for name in suites[suite]
        }
        if not selectable:
            parser.error(
                "--settings: only the random and adversarial suites have settings; add --suite random or adversarial"
            )
        for name in args.settings:
            if name not in selectable:
                parser.error(
                    f"--settings: unknown setting {name!r} for suites {[s for s in suites if s in ('random', 'adversarial')]}; expected any of {list(selectable)}"
                )
        for suite in ("random", "adversarial"):
            if suite in suites:
                chosen = [name for name in dict.fromkeys(args.settings) if selectable[name] == suite]
                if chosen:
                    suites[suite] = chosen
                else:
                    del suites[suite]
    if args.address is not None and args.backend != "ray":
        parser.error("--address: only with --backend ray")
    if args.backend == "ray" and importlib.util.find_spec("ray") is None:
        parser.error("--backend: ray is not installed; pip install 'hmdp-gym[distributed]'")
    if args.timeline_episode is not None and args.timeline_episode.count("/") != 2:
        parser.error(f"--timeline-episode: expected SUITE/SETTING/INDEX, got {args.timeline_episode!r}")
    out = Path(args.out)
    try:
        out.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=out, prefix=".write-test-"):
            pass
    except OSError as error:
        parser.error(f"--out: cannot write to {str(out)!r}: {error.strerror or error}")
    episodes_file = out / EPISODES_FILE
    if args.resume and args.overwrite:
        parser.error("--resume: not together with --overwrite")
    if episodes_file.exists() and episodes_file.stat().st_size > 0 and not (args.resume or args.overwrite):
        parser.error(
            f"--out: {str(out)!r} holds a previous run's {EPISODES_FILE}; pass --resume to continue it or --overwrite to start again"
        )
    if args.resume and (out / RUN_FILE).exists():
        try:
            previous = json.loads((out / RUN_FILE).read_text())["arguments"]
        except (json.JSONDecodeError, KeyError, TypeError):
            previous = None
        if previous is not None:
            for key in RESUME_KEYS:
                before, now = previous.get(key), getattr(args, key)
                if key == "model":
                    before, now = sorted(before or []), sorted(now or [])
                if before != now:
                    option = "--" + key.replace("_", "-")
                    parser.error(f"--resume: the run in {str(out)!r} used {option} {before!r}, not {now!r}")
    models: dict[str, str] = {}
    for item in args.model or []:
        name, _, path = item.partition("=")
        if name not in RL_AGENTS or not path:
            parser.error(f"--model: expected NAME=PATH with NAME one of {list(RL_AGENTS)}, got {item!r}")
        if not Path(path).is_file():
            parser.error(f"--model: {name}: model file {path!r} does not exist")
        models[name] = str(Path(path).resolve())
        if name not in agents:
            agents.append(name)
    skipped = []
    probe = gym.make(hmdp_gym.ENV_ID, config={"low_level": args.low_level})
    for name in list(agents):
        try:
            make_agent(name, probe, **({"model_path": models[name]} if name in models else {}))
        except (ValueError, ImportError, OSError) as error:
            if explicit_agents or name in models:
                option = "--model" if name in models else "--agents"
                parser.error(f"{option}: {name}: {error}")
            agents.remove(name)
            skipped.append((name, str(error)))
    probe.close()
    if not agents:
        parser.error("--agents: no agent could be built: " + "; ".join(f"{n}: {e}" for n, e in skipped))
    workers = args.workers if args.workers is not None else _default_workers()
    return Setup(
        agents=agents, suites=suites, files=files, out=out, workers=workers, skipped=skipped, models=models
    )


def main(argv: Sequence[str] | None = None) -> int:
    """Run the benchmark; see ``--help``. Returns the exit status (argument errors exit 2)."""
    parser = build_parser()
    args = parser.parse_args(argv)
    setup = _validate(parser, args)
    out = setup.out
    for name, reason in setup.skipped:
        print(f"note: skipping agent {name}: {reason}", file=sys.stderr)
    tasks = plan_tasks(
        setup.agents,
        setup.suites,
        args.episodes,
        args.seed,
        args.low_level,
        setup.files,
        args.full_duration,
        setup.models,
    )
    planned = {task.key for task in tasks}
    episodes_file = out / EPISODES_FILE
    if args.overwrite:
        episodes_file.unlink(missing_ok=True)
    try:
        existing = read_episodes(episodes_file, repair=True) if args.resume else []
    except EpisodesFileError as error:
        parser.error(f"--resume: {error}")
    done = {record["key"] for record in existing}
    remaining = [task for task in tasks if task.key not in done]
    command = "hmdp-benchmark " + " ".join(_quote(a) for a in (sys.argv[1:] if argv is None else argv))
    commit, dirty = git_state()
    meta = {
        "version": hmdp_gym.__version__,
        "git_commit": commit,
        "git_dirty": dirty,
        "command": command.strip(),
        "arguments": {
            "agents": setup.agents,
            "suite": args.suite,
            "settings": args.settings,
            "episodes": args.episodes,
            "seed": args.seed,
            "low_level": args.low_level,
            "full_duration": args.full_duration,
            "model": args.model,
        },
        "suites": setup.suites,
        "scenario_files": setup.files,
        "models": setup.models,
        "episode_seed_rule": "sha256(f'{seed}/{suite}/{setting}/{index}')[:4] little-endian",
        "skipped_agents": dict(setup.skipped),
        "env_config": _env_config_snapshot(args.low_level, args.full_duration),
        "episodes_planned": len(tasks),
    }
    (out / RUN_FILE).write_text(json.dumps(meta, indent=2) + "\n")
    workers = max(1, min(setup.workers, len(remaining))) if remaining else 1
    print(
        f"hmdp-benchmark: {len(tasks)} episodes ({len(done & planned)} already done, {len(remaining)} to run) "
        f"of {_plural(len(setup.agents), 'agent')} on {_plural(sum(len(s) for s in setup.suites.values()), 'setting')}; "
        f"{workers} {'Ray task slots' if args.backend == 'ray' else 'worker processes' if workers > 1 else 'process'}",
        file=sys.stderr,
    )
    start = time.perf_counter()
    from tqdm import tqdm

    progress = tqdm(
        total=len(tasks),
        initial=len(done & planned),
        unit="ep",
        disable=args.no_progress,
        dynamic_ncols=True,
        file=sys.stderr,
    )
    with open(episodes_file, "a") as handle:

        def on_result(record: dict) -> None:
            if record["key"] in done:  # never duplicate an episode
                return
            handle.write(json.dumps(record) + "\n")
            handle.flush()
            done.add(record["key"])
            progress.update(1)

        try:
            if args.backend == "ray":
                _run_ray(remaining, workers, args.address, on_result)
            else:
                _run_process(remaining, workers, on_result)
        except KeyboardInterrupt:
            progress.close()
            print(
                f"\ninterrupted: {len(done & planned)} of {len(tasks)} episodes in {episodes_file}; rerun with --resume",
                file=sys.stderr,
            )
            return 130
        except EpisodeError as error:
            progress.close()
            traceback.print_exception(error)
            print(
                f"\nerror: {error}\n{len(done & planned)} of {len(tasks)} episodes are in {episodes_file}; "
                "fix the cause and rerun with --resume",
                file=sys.stderr,
            )
            return 1
    progress.close()
    wall = time.perf_counter() - start
    records = [r for r in read_episodes(episodes_file) if r["key"] in planned]
    records = list({r["key"]: r for r in reversed(records)}.values())  # first occurrence wins
    rows = summarise(records)
    setting_rows = summarise(records, by=("agent", "suite", "setting"))
    write_csv(out / "summary.csv", rows)
    write_csv(out / "summary_by_setting.csv", setting_rows)
    write_markdown(out / "summary.md", rows, setting_rows, meta)
    if not args.no_plots:
        make_plots(out, records, setting_rows, args.timeline_episode)
    if args.video:
        _videos(out, records, tasks, setup.agents, args.video)
    meta["wall_time_s"] = wall
    meta["workers"] = workers
    meta["backend"] = args.backend
    (out / RUN_FILE).write_text(json.dumps(meta, indent=2) + "\n")
    print(markdown_table(rows))
    print(
        f"\n{len(remaining)} episodes run in {wall:.1f} s wall time ({workers} {'workers' if workers > 1 else 'worker'}, backend {args.backend}); results in {out}/",
        file=sys.stderr,
    )
    return 0


def _videos(
    out: Path, records: Sequence[dict], tasks: Sequence[EpisodeTask], agents: Sequence[str], k: int
) -> None:
    videos = out / "videos"
    videos.mkdir(exist_ok=True)
    by_key = {task.key: task for task in tasks}
    for agent in agents:
        for record in worst_episodes(records, agent, k):
            task = by_key[record["key"]]
            name = f"{agent}_{task.suite}_{task.setting}_{task.index}.mp4".replace("/", "-")
            replay = record_video(task, videos / name)
            if replay["metrics"] != record["metrics"]:
                print(
                    f"warning: the re-run of {record['key']} for {name} differs from the recorded episode",
                    file=sys.stderr,
                )


def _plural(n: int, word: str) -> str:
    return f"{n} {word}{'s' * (n != 1)}"


def _quote(text: str) -> str:
    return text if text and all(c.isalnum() or c in "-_./=:" for c in text) else json.dumps(text)


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
