"""The case study of paper section 5.2 reproduced: HMDP-MPC against the rule-based method.

Runs both agents on the ``"paper"`` scenario (11 s, low-level MPC) and writes, in ``out``:

* ``states_actions.png``  HMDP state transitions s(t) and actions a(t)   (paper Fig. ex2MDPactions)
* ``lateral.png``         lateral position of the ego under both methods (Fig. ex2MDPy)
* ``gap.png``             gap between the ego and the rear vehicle Ob, and d_safe (Fig. gap)
* ``frames_hmdp.png``, ``frames_rule.png``  strips of rendered frames      (Figs. ex2MDPscreenshots, ex2rulescreenshots)
* ``ob_speed.png``        speed of the rear vehicle Ob                      (Fig. ex2speedrearvehicle)
* ``timeline.md``         the decision timeline of both methods, a markdown table

``python scripts/reproduce_paper.py [--out results/paper] [--low-level mpc|ideal]``
"""

from __future__ import annotations

import argparse
from pathlib import Path

import gymnasium as gym
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from tqdm import tqdm  # noqa: E402

import hmdp_gym  # noqa: E402
from agents import make_agent  # noqa: E402
from agents.evaluation.rollout import run_episode  # noqa: E402
from hmdp_gym.constants import D_SAFE, LANE_WIDTH, VEHICLE_LENGTH  # noqa: E402
from hmdp_gym.frame_panels import LEGEND_HEIGHT  # noqa: E402
from hmdp_gym.hmdp import Action, Mode  # noqa: E402
from hmdp_gym.settings import LOW_LEVELS  # noqa: E402

AGENTS = {"hmdp-mpc": "HMDP-MPC", "rule-based": "Rule-based"}
FRAME_TIMES = (0.0, 0.8, 1.6, 2.4, 3.2, 4.4)  # [s]
MODE_IDS = {m.label: m.paper_id for m in Mode}
ACTION_IDS = {a.label: a.paper_id for a in Action}


def run(agent_name: str, low_level: str) -> dict:
    """One episode of the paper scenario; decisions, low-level trace, frames at FRAME_TIMES and the
    road (its lanes, the ego's original and target lane)."""
    config = {
        "scenario": "paper",
        "after_goal": "agent",  # the agents decide for the whole 11 s, as in the paper
        "low_level": low_level,
        "record_low_level": True,
    }
    env = gym.make(hmdp_gym.ENV_ID, config=config, render_mode="rgb_array")
    frames = {}

    def frame_at(time: float) -> None:
        if any(abs(time - t) < 1e-6 for t in FRAME_TIMES):
            frames[round(time, 1)] = env.render()

    episode = run_episode(
        env,
        make_agent(agent_name, env),
        seed=0,
        on_reset=lambda obs, info: frame_at(info["time"]),
        on_step=lambda step: frame_at(step.info["time"]),
    )
    scenario = env.unwrapped.scenario
    road = {"lanes": scenario.lanes_count, "origin": scenario.ego_lane, "target": scenario.target_lane}
    env.close()
    decisions = [
        {
            "time": step.info["time"],
            "mode": step.info["mode"],
            "action": step.info["hmdp_action"],
            "plan": step.diagnostics.get("plan"),
        }
        for step in episode.steps
    ]
    trace = [record for step in episode.steps for record in step.info["low_level"]]
    return {
        "decisions": decisions,
        "trace": trace,
        "frames": frames,
        "metrics": episode.metrics,
        "road": road,
    }


def ego_lateral(trace: list[dict], start_y: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """The ego's lateral position y [m] (road coordinates) over time [s] of a low-level trace,
    from ``start_y`` at t = 0."""
    t = np.concatenate([[0.0], [r["time"] for r in trace]])
    return t, np.concatenate([[start_y], [r["ego"]["y"] for r in trace]])


def series(trace: list[dict]) -> dict[str, np.ndarray]:
    """The paper's series of a low-level trace: time [s], the ego's lateral position y [m], the
    gap to Ob [m], the ego's body over the lane line, Ob's speed [m/s]."""
    t = np.array([r["time"] for r in trace])
    ego_x = np.array([r["ego"]["x"] for r in trace])
    ob_x = np.array([r["vehicles"]["Ob"]["x"] for r in trace])
    lateral_t, lateral_y = ego_lateral(trace)
    return {
        "t": lateral_t,
        "y": lateral_y,
        "gap": ego_x - ob_x - VEHICLE_LENGTH,
        "over_line": np.array([r["ego"]["y"] + 1.25 > 1.9 for r in trace]),
        "t_gap": t,
        "ob_speed": np.array([r["vehicles"]["Ob"]["speed"] for r in trace]),
    }


def plot_states_actions(runs: dict, out: Path) -> None:
    fig, axes = plt.subplots(2, 1, figsize=(7, 4.5), sharex=True)
    for name, label in AGENTS.items():
        d = runs[name]["decisions"]
        t = [0.0] + [x["time"] for x in d]
        s = [MODE_IDS["Cruise"]] + [MODE_IDS[x["mode"]] for x in d]
        a = [ACTION_IDS.get(x["action"], np.nan) for x in d]
        axes[0].step(t, s, where="post", label=label, lw=2 if name == "hmdp-mpc" else 1.2)
        axes[1].plot([x["time"] for x in d], a, "o" if name == "hmdp-mpc" else "x", label=label, ms=5)
    axes[0].set_yticks(list(MODE_IDS.values()), [f"{v} {k}" for k, v in MODE_IDS.items()])
    axes[1].set_yticks(list(ACTION_IDS.values()), [f"{v} {k}" for k, v in ACTION_IDS.items()])
    axes[0].set_ylabel("state s(t)")
    axes[1].set_ylabel("action a(t)")
    axes[1].set_xlabel("time [s]")
    axes[0].legend(loc="upper right")
    axes[0].set_title("HMDP state transitions and actions (paper scenario)")
    for ax in axes:
        ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(out / "states_actions.png", dpi=120)
    plt.close(fig)


def lateral_paths(trace: list[dict], least: float = 0.1) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """The other vehicles that move sideways by more than ``least`` [m] in a low-level trace: name
    -> (times [s], lateral positions y [m]) while present."""
    paths: dict[str, tuple[list, list]] = {}
    for record in trace:
        for name, vehicle in record["vehicles"].items():
            times, ys = paths.setdefault(name, ([], []))
            times.append(record["time"])
            ys.append(vehicle["y"])
    return {
        name: (np.array(times), np.array(ys)) for name, (times, ys) in paths.items() if np.ptp(ys) > least
    }


def plot_lateral(runs: dict, file: Path, lane_width: float) -> None:
    """The ego's lateral position under both methods (road coordinates: lane k's centre at k lane
    widths), the target lane's centre, the lines between lanes and the lateral paths of the
    vehicles that change lanes."""
    road = next(iter(runs.values())).get("road", {"lanes": 2, "origin": 0, "target": 1})
    fig, ax = plt.subplots(figsize=(7, 3))
    for name, label in reversed(AGENTS.items()):  # HMDP-MPC drawn last, on top
        ax.plot(*ego_lateral(runs[name]["trace"], road["origin"] * lane_width), label=label)
    for colour, (name, label) in enumerate(reversed(AGENTS.items())):
        for vehicle, (t, y) in lateral_paths(runs[name]["trace"]).items():
            ax.plot(t, y, color=f"C{colour}", ls="-.", lw=0.9, label=f"{vehicle} changing lanes ({label})")
    ax.axhline(road["target"] * lane_width, color="k", ls=":", lw=0.8)
    for line in range(road["lanes"] - 1):
        ax.axhline((line + 0.5) * lane_width, color="k", ls="--", lw=0.6)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("lateral position [m]")
    ax.set_title("Lateral position of the ego")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(file, dpi=120)
    plt.close(fig)


def plot_gap(runs: dict, file: Path, d_safe: float = D_SAFE) -> None:
    """The gap to Ob, a panel per method: solid while the ego's body is over the lane line (the
    exposure the paper's figure shows), and the safety distance d_safe.
    The time axis ends shortly after the later goal, where the gaps only grow."""
    goal = max(r["metrics"]["time_to_goal"] or 0.0 for r in runs.values())
    fig, axes = plt.subplots(len(AGENTS), 1, figsize=(7, 4.2), sharex=True, sharey=True)
    for ax, (colour, (name, label)) in zip(axes, enumerate(AGENTS.items()), strict=True):
        s = series(runs[name]["trace"])
        shown = s["t_gap"] <= goal + 1.5
        t, gap, exposed = s["t_gap"][shown], s["gap"][shown], s["over_line"][shown]
        ax.plot(t, gap, ls=":", lw=1, color=f"C{colour}", label=f"{label}: ego in its lane")
        ax.plot(
            t,
            np.where(exposed, gap, np.nan),
            lw=2.2,
            color=f"C{colour}",
            label=f"{label}: body over the lane line",
        )
        ax.axhline(d_safe, color="tab:red", ls="--", lw=0.9, label=f"d_safe = {d_safe:g} m")
        ax.set_ylim(min(gap.min(), d_safe) - 2.0, gap.max() + 1.0)
        ax.set_ylabel("gap ego - Ob [m]")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="upper left")
    axes[0].set_title("Gap between the ego and the rear vehicle Ob")
    axes[-1].set_xlabel("time [s]")
    fig.tight_layout()
    fig.savefig(file, dpi=120)
    plt.close(fig)


def plot_ob_speed(runs: dict, file: Path) -> None:
    s = series(runs["hmdp-mpc"]["trace"])
    fig, ax = plt.subplots(figsize=(7, 2.8))
    ax.plot(s["t_gap"], s["ob_speed"], color="tab:blue")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("speed of Ob [m/s]")
    ax.set_title("Speed of the rear vehicle Ob")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(file, dpi=120)
    plt.close(fig)


def save_strip(frames: dict, file: Path, title: str) -> None:
    """The frames one above the other, the legend kept only under the last."""
    times = sorted(frames)
    heights = [len(frames[t]) - (LEGEND_HEIGHT if t != times[-1] else 0) for t in times]
    width = 9.0  # [in]
    fig, axes = plt.subplots(
        len(times),
        1,
        figsize=(width, width * sum(heights) / frames[times[0]].shape[1] + 0.4),
        gridspec_kw={"height_ratios": heights},
    )
    for ax, t, height in zip(np.atleast_1d(axes), times, heights, strict=True):
        ax.imshow(frames[t][:height])
        ax.set_axis_off()
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(file, dpi=110)
    plt.close(fig)


def timeline_table(runs: dict) -> str:
    d_h, d_r = runs["hmdp-mpc"]["decisions"], runs["rule-based"]["decisions"]
    rows = [
        "| t [s] | HMDP-MPC s(t) | HMDP-MPC a(t) | rule-based s(t) | rule-based a(t) |",
        "|---|---|---|---|---|",
    ]
    for h, r in zip(d_h, d_r, strict=False):
        if h["time"] > 5.0:
            break
        rows.append(f"| {h['time']:.1f} | {h['mode']} | {h['action']} | {r['mode']} | {r['action']} |")
    m_h, m_r = runs["hmdp-mpc"]["metrics"], runs["rule-based"]["metrics"]
    rows += [
        "",
        "| metric | HMDP-MPC | rule-based |",
        "|---|---|---|",
        f"| time to goal [s] | {m_h['time_to_goal']:.1f} | {m_r['time_to_goal']:.1f} |",
        f"| lane-change aborts | {m_h['aborts']} | {m_r['aborts']} |",
        f"| min gap to Ob with the ego over the lane line [m] | {m_h['min_gap_rear_during_change']:.2f} | {m_r['min_gap_rear_during_change']:.2f} |",
        f"| collision | {m_h['collision']} | {m_r['collision']} |",
        f"| HMDP cost ΣJ | {m_h['cost']:.0f} | {m_r['cost']:.0f} |",
    ]
    return "\n".join(rows) + "\n"


def reproduce(out: Path, low_level: str = "mpc") -> str:
    """Run both methods on the paper scenario and write the figures and ``timeline.md`` in ``out``;
    returns the timeline table."""
    runs = {name: run(name, low_level) for name in tqdm(AGENTS, desc="episodes")}
    plot_states_actions(runs, out)
    plot_lateral(runs, out / "lateral.png", LANE_WIDTH)
    plot_gap(runs, out / "gap.png")
    plot_ob_speed(runs, out / "ob_speed.png")
    save_strip(runs["hmdp-mpc"]["frames"], out / "frames_hmdp.png", "HMDP-MPC")
    save_strip(runs["rule-based"]["frames"], out / "frames_rule.png", "Rule-based")
    table = timeline_table(runs)
    (out / "timeline.md").write_text(table)
    return table


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("results/paper"), help="output folder")
    parser.add_argument("--low-level", choices=LOW_LEVELS, default="mpc")
    args = parser.parse_args(argv)
    try:
        args.out.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        parser.error(f"--out: cannot create {str(args.out)!r} ({error.strerror})")
    print(reproduce(args.out, args.low_level))
    print(f"figures written to {args.out}/")
    return 0
