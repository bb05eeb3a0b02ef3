"""The cost curves' plots and table (:mod:`agents.evaluation.cost_curves` measures them).

``write_report(out, results)`` writes ``decision_time_vs_vehicles.png``,
``decision_time_vs_horizon.png``, ``env_step_vs_vehicles.png``, ``benchmark_vs_workers.png``,
``cost_curves.md`` (every number, the command, the machine's load) and ``cost_curves.json``.
"""

from __future__ import annotations

import json
from pathlib import Path

DPI = 100
PLANNER_STYLES = {"hmdp-mpc": "o-", "hmdp-mpc-interval": "s--", "hmdp-mpc-safe": "^-."}


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(plt, fig, ax, path: Path, grid: str = "major") -> Path:
    """A plot's grid (on ``grid`` ticks) and legend, laid out and written to ``path``."""
    ax.grid(alpha=0.3, which=grid)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=DPI)
    plt.close(fig)
    return path


def _planner_plot(rows: list[dict], key: str, xlabel: str, title: str, path: Path, log_x: bool) -> Path:
    """Median decision time per planner against ``key``, the p90 as a shaded band."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(6.4, 3.6))
    for planner in dict.fromkeys(r["planner"] for r in rows):
        points = [r for r in rows if r["planner"] == planner]
        x = [r[key] for r in points]
        ax.plot(
            x, [r["median"] for r in points], PLANNER_STYLES.get(planner, "o-"), label=f"{planner} (median)"
        )
        ax.fill_between(x, [r["median"] for r in points], [r["p90"] for r in points], alpha=0.15)
    if log_x:
        ax.set_xscale("log", base=2)
    ax.set_xticks([r[key] for r in rows], [str(r[key]) for r in rows])
    ax.set_yscale("log")
    ax.set_xlabel(xlabel)
    ax.set_ylabel("decision time [ms] (band: to the p90)")
    ax.set_title(title, fontsize=10)
    return _save(plt, fig, ax, path, grid="both")


def _env_plot(rows: list[dict], path: Path) -> Path:
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(6.4, 3.6))
    x = [r["vehicles"] for r in rows]
    ax.plot(x, [r["median"] for r in rows], "o-", label="median")
    ax.plot(x, [r["p90"] for r in rows], "o:", label="p90")
    ax.set_xscale("log")
    ax.set_xticks(x, [str(v) for v in x])
    ax.set_xlabel("vehicles on the road")
    ax.set_ylabel("env step time [ms]")
    ax.set_ylim(bottom=0)
    ax.set_title("hmdp-lane-change-v0 step (MPC low level, random valid actions)", fontsize=10)
    return _save(plt, fig, ax, path)


def _workers_plot(rows: list[dict], path: Path) -> Path:
    """Every run's wall time (whole command and its episodes) against the worker count."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(6.4, 3.6))
    for key, style, label in (("whole_s", "o", "whole command"), ("episodes_s", "s", "episodes")):
        for r in rows:
            ax.plot([r["workers"]] * len(r[key]), r[key], style, color="C0" if key == "whole_s" else "C1",
                    label=label if r is rows[0] else None, alpha=0.7)  # fmt: skip
    ax.set_xticks([r["workers"] for r in rows])
    ax.set_xlabel("worker processes (--workers)")
    ax.set_ylabel("wall time [s]")
    ax.set_ylim(bottom=0)
    ax.set_title("hmdp-benchmark, the same episodes, runs alternating", fontsize=10)
    return _save(plt, fig, ax, path)


def _table(header: tuple[str, ...], rows: list[tuple]) -> list[str]:
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    return lines + ["| " + " | ".join(str(v) for v in row) + " |" for row in rows]


def _markdown(results: dict) -> str:
    meta = results["meta"]
    lines = ["# Cost curves", "", f"`{meta['command']}` at commit `{meta['commit']}`, {meta['date']}; "
             f"{meta['cpus']} cores, load average {meta['load_start']} at the start, {meta['load_end']} at the end "
             "(the machine is shared: the figures are wall clock under that load).", ""]  # fmt: skip
    lines += ["## Planner decision time against the vehicles around", ""]
    lines += _table(("planner", "vehicles", "median [ms]", "p90 [ms]", "decisions"),
                    [(r["planner"], r["vehicles"], f"{r['median']:.2f}", f"{r['p90']:.2f}", r["n"])
                     for r in results["vehicles"]])  # fmt: skip
    lines += ["", "## Planner decision time against the horizon N_h", ""]
    lines += _table(("planner", "N_h", "median [ms]", "p90 [ms]", "decisions"),
                    [(r["planner"], r["horizon"], f"{r['median']:.2f}", f"{r['p90']:.2f}", r["n"])
                     for r in results["horizon"]])  # fmt: skip
    lines += ["", "## Env step time against the vehicles on the road", ""]
    lines += _table(("vehicles", "median [ms]", "p90 [ms]", "steps"),
                    [(r["vehicles"], f"{r['median']:.3f}", f"{r['p90']:.3f}", r["n"]) for r in results["env"]])  # fmt: skip
    lines += ["", "## Benchmark wall time against workers", ""]
    lines += _table(("workers", "whole command [s]", "episodes [s]", "load average"),
                    [(r["workers"], " / ".join(f"{v:.1f}" for v in r["whole_s"]),
                      " / ".join(f"{v:.1f}" for v in r["episodes_s"]), " / ".join(f"{v:.1f}" for v in r["load"]))
                     for r in results["workers"]])  # fmt: skip
    lines += ["", "## Peak memory of a benchmark worker", ""]
    lines += _table(("agents", "peak resident memory [MiB]", "episodes played"),
                    [(r["agents"], r["peak_mib"], r["episodes"]) for r in results["memory"]])  # fmt: skip
    return "\n".join(lines) + "\n"


def write_report(out: Path, results: dict) -> list[Path]:
    """The plots, ``cost_curves.md`` and ``cost_curves.json`` in ``out``; returns the files written."""
    out.mkdir(parents=True, exist_ok=True)
    written = [
        _planner_plot(results["vehicles"], "vehicles", "vehicles around (vehicles_count = vehicles in the scenario)",
                      "planner decision time against the vehicles around", out / "decision_time_vs_vehicles.png", True),
        _planner_plot(results["horizon"], "horizon", "horizon N_h (decisions planned ahead)",
                      "planner decision time against the horizon", out / "decision_time_vs_horizon.png", False),
        _env_plot(results["env"], out / "env_step_vs_vehicles.png"),
        _workers_plot(results["workers"], out / "benchmark_vs_workers.png"),
    ]  # fmt: skip
    (out / "cost_curves.md").write_text(_markdown(results))
    (out / "cost_curves.json").write_text(json.dumps(results, indent=1) + "\n")
    return [*written, out / "cost_curves.md", out / "cost_curves.json"]
