"""Cost curves: what a decision, an env step, a benchmark and a benchmark worker cost as the work grows.

* planner decision time against the vehicles around (``vehicles_count`` and a scenario with that
  many vehicles within the perception distance) and against the horizon N_h (the planners'
  ``horizon``), every ``agent.act`` timed (wall clock) on its own episodes;
* env step time against the vehicles on the road (the MPC low level, random valid actions);
* the benchmark's wall time against its worker processes, the runs alternating so that a change
  of the machine's load hits both alike;
* the peak memory (resident set) of a process playing benchmark episodes, as a worker does.

:mod:`agents.evaluation.cost_report` writes the plots and the table. The default run takes a few
minutes; ``python scripts/cost_curves.py --help`` lists the knobs.
"""

from __future__ import annotations

import json
import math
import os
import re
import subprocess
import sys
import tempfile
import time
from collections.abc import Sequence

import gymnasium as gym
import numpy as np

import hmdp_gym
from agents import make_agent

PLANNERS = ("hmdp-mpc", "hmdp-mpc-interval", "hmdp-mpc-safe")
PERCEPTION_SPAN = 380.0  # the stretch of target lane the "around" scenarios fill, inside ±200 m [m]
FOLLOWER_SPAN = 190.0  # the stretch behind the ego its lane's followers fill [m]
ROAD_SPACING = 30.0  # centre spacing of the "on the road" scenarios' vehicles [m]
OBSTACLE_X = 120.0  # the stopped car ahead of the ego in its lane [m]


def crowded_scenario(n: int, spacing: float | None = None, seed: int = 0) -> dict:
    """A scenario with ``n`` vehicles: a stopped car 120 m ahead of the ego, two thirds of the
    others an IDM platoon in the target lane centred on the ego, the rest IDM followers behind it.

    :param spacing: centre spacing [m]; None packs the platoon into ±190 m and the followers into
        190 m behind (all within the perception distance), else the road grows with ``n``
    """
    rng = np.random.default_rng(seed)
    rest = n - 1
    left = math.ceil(2 * rest / 3)
    right = rest - left
    spacing_left = spacing or min(ROAD_SPACING, PERCEPTION_SPAN / max(left, 1))
    spacing_right = spacing or min(ROAD_SPACING, FOLLOWER_SPAN / max(right, 1))
    vehicles = [{"name": "Or", "lane": "right", "x": OBSTACLE_X, "speed": 0.0, "behavior": "profile"}]
    vehicles += [
        {
            "name": f"L{k}",
            "lane": "left",
            "x": (k - (left - 1) / 2) * spacing_left,
            "speed": 26.0 + rng.uniform(-1, 1),
        }
        for k in range(left)
    ]
    vehicles += [
        {
            "name": f"F{k}",
            "lane": "right",
            "x": -10.0 - (k + 1) * spacing_right,
            "speed": 25.0 + rng.uniform(-1, 1),
        }
        for k in range(right)
    ]
    for vehicle in vehicles:
        vehicle["speed"] = float(vehicle["speed"])
    return {"name": f"{n} vehicles", "ego": {"lane": "right", "x": 0.0, "speed": 25.0}, "vehicles": vehicles}


def decision_times(planner: str, config: dict, seeds: Sequence[int], decisions: int, **kwargs) -> list[float]:
    """Wall time [s] of the planner's first ``decisions`` decisions of an episode per seed."""
    env = gym.make(hmdp_gym.ENV_ID, config=config)
    times = []
    for seed in seeds:
        agent = make_agent(planner, env, **kwargs)
        obs, info = env.reset(seed=seed)
        agent.reset(seed=seed)
        for _ in range(decisions):
            start = time.perf_counter()
            action = agent.act(obs, info)
            times.append(time.perf_counter() - start)
            obs, _, terminated, truncated, info = env.step(action)
            if terminated or truncated:
                break
    env.close()
    return times


def _summary(values: Sequence[float], scale: float = 1e3) -> dict:
    """Median, p90 and count of ``values`` (times scaled to ms by default)."""
    values = np.asarray(values) * scale
    return {"median": float(np.median(values)), "p90": float(np.percentile(values, 90)), "n": len(values)}


def planner_vs_vehicles(counts: Sequence[int], episodes: int, decisions: int) -> list[dict]:
    """Decision time [ms] of each planner with ``n`` vehicles around (``vehicles_count`` = n)."""
    rows = []
    for n in counts:
        config = {"scenario": crowded_scenario(n), "vehicles_count": n, "low_level": "ideal"}
        for planner in PLANNERS:  # one after the other at each point: a load change hits all alike
            times = decision_times(planner, config, range(episodes), decisions)
            rows.append({"planner": planner, "vehicles": n, **_summary(times)})
    return rows


def planner_vs_horizon(horizons: Sequence[int], episodes: int, decisions: int) -> list[dict]:
    """Decision time [ms] of each planner against its horizon N_h, on random traffic."""
    rows = []
    config = {"scenario": "random", "low_level": "ideal"}
    for horizon in horizons:
        for planner in PLANNERS:
            times = decision_times(planner, config, range(episodes), decisions, horizon=horizon)
            rows.append({"planner": planner, "horizon": horizon, **_summary(times)})
    return rows


def env_step_times(counts: Sequence[int], steps: int) -> list[dict]:
    """Env step time [ms] with ``n`` vehicles on the road (MPC low level, random valid actions)."""
    rows = []
    for n in counts:
        env = gym.make(hmdp_gym.ENV_ID, config={"scenario": crowded_scenario(n, spacing=ROAD_SPACING)})
        rng = np.random.default_rng(0)
        env.reset(seed=0)
        times, seed = [], 0
        for k in range(steps + 5):  # 5 to warm up (the kernels' first calls)
            valid = np.flatnonzero(env.unwrapped.action_masks())
            start = time.perf_counter()
            _, _, terminated, truncated, _ = env.step(int(valid[rng.integers(len(valid))]))
            if k >= 5:
                times.append(time.perf_counter() - start)
            if terminated or truncated:
                seed += 1
                env.reset(seed=seed)
        env.close()
        rows.append({"vehicles": n, **_summary(times)})
    return rows


BENCHMARK_AGENTS = ("hmdp-mpc", "rule-based")


def _benchmark_run(workers: int, episodes: int, out: str) -> tuple[float, float]:
    """One ``hmdp-benchmark`` run in a fresh process: (whole command, episodes) wall time [s]."""
    command = [sys.executable, "-m", "agents.evaluation.cli", "--agents", *BENCHMARK_AGENTS,
               "--episodes", str(episodes), "--workers", str(workers), "--out", out, "--overwrite",
               "--no-progress"]  # fmt: skip
    start = time.perf_counter()
    result = subprocess.run(command, capture_output=True, text=True, check=True)
    whole = time.perf_counter() - start
    found = re.search(r"episodes run in ([0-9.]+) s wall time", result.stderr)
    return whole, float(found.group(1)) if found else math.nan


def benchmark_vs_workers(workers: Sequence[int], episodes: int, rounds: int) -> list[dict]:
    """Wall time [s] of the same benchmark with each worker count, in ``rounds`` alternating rounds."""
    runs: dict[int, list[tuple[float, float, float]]] = {w: [] for w in workers}
    with tempfile.TemporaryDirectory() as tmp:
        for _ in range(rounds):
            for w in workers:
                whole, episodes_s = _benchmark_run(w, episodes, os.path.join(tmp, f"w{w}"))
                runs[w].append((whole, episodes_s, os.getloadavg()[0]))
    rows = []
    for w, values in runs.items():
        whole, episodes_s, load = (np.array(column) for column in zip(*values, strict=True))
        rows.append(
            {
                "workers": w,
                "whole_s": whole.tolist(),
                "episodes_s": episodes_s.tolist(),
                "load": load.tolist(),
            }
        )
    return rows


def peak_worker_memory(agent_sets: dict[str, Sequence[str]], episodes: int) -> list[dict]:
    """Peak resident memory [MiB] of a fresh process that plays ``episodes`` random episodes per
    agent of each set, as a benchmark worker does (its imports, models and envs)."""
    rows = []
    for label, agents in agent_sets.items():
        code = f"from agents.evaluation.cost_curves import _play_and_report; _play_and_report({list(agents)!r}, {episodes})"
        result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
        rows.append({"agents": label, **json.loads(result.stdout.strip().splitlines()[-1])})
    return rows


def _play_and_report(agents: list[str], episodes: int) -> None:
    """In a fresh process: play the episodes as a worker would, print the peak RSS as JSON."""
    import resource
    import warnings

    from agents.evaluation.runner import run_task
    from agents.evaluation.tasks import plan_tasks, suite_settings

    warnings.filterwarnings("ignore")
    tasks = plan_tasks(agents, {"random": suite_settings("random")[:episodes]}, 1, 0)
    for task in tasks:
        run_task(task)
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024  # KiB on Linux -> MiB
    print(json.dumps({"peak_mib": round(peak, 1), "episodes": len(tasks)}))


def _commit() -> str:
    try:
        root = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
        result = subprocess.run(
            ["git", "-C", root, "rev-parse", "--short", "HEAD"], capture_output=True, text=True
        )
        return result.stdout.strip() or "unknown"
    except OSError:
        return "unknown"


def build_parser():
    import argparse

    parser = argparse.ArgumentParser(
        prog="cost_curves.py", description=__doc__.splitlines()[0], epilog="python scripts/cost_curves.py"
    )
    parser.add_argument("--out", default="results/speed", help="output directory (default: results/speed)")
    parser.add_argument("--vehicles", type=int, nargs="+", default=[8, 16, 32, 64], help="vehicles around")
    parser.add_argument("--horizons", type=int, nargs="+", default=[3, 4, 5, 6], help="planner horizons N_h")
    parser.add_argument("--episodes", type=int, default=2, help="episodes per planner and point (default: 2)")
    parser.add_argument("--decisions", type=int, default=15, help="decisions timed per episode (default: 15)")
    parser.add_argument("--road", type=int, nargs="+", default=[10, 100, 1000], help="vehicles on the road")
    parser.add_argument("--steps", type=int, default=300, help="env steps timed per point (default: 300)")
    parser.add_argument("--workers", type=int, nargs="+", default=[1, 2], help="benchmark worker counts")
    parser.add_argument("--benchmark-episodes", type=int, default=3, help="per agent x setting (default: 3)")
    parser.add_argument("--rounds", type=int, default=2, help="alternating benchmark rounds (default: 2)")
    parser.add_argument("--memory-episodes", type=int, default=6, help="episodes per agent (default: 6)")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Measure every curve, then write the plots and the table (:mod:`agents.evaluation.cost_report`)."""
    import warnings
    from pathlib import Path

    from agents.evaluation.cost_report import write_report

    warnings.filterwarnings("ignore")
    args = build_parser().parse_args(argv)
    meta = {
        "command": " ".join(["python scripts/cost_curves.py", *(argv if argv is not None else sys.argv[1:])]),
        "commit": _commit(),
        "date": time.strftime("%Y-%m-%d %H:%M"),
        "cpus": os.cpu_count(),
        "load_start": round(os.getloadavg()[0], 2),
    }
    results = {
        "vehicles": planner_vs_vehicles(args.vehicles, args.episodes, args.decisions),
        "horizon": planner_vs_horizon(args.horizons, args.episodes, args.decisions),
        "env": env_step_times(args.road, args.steps),
        "workers": benchmark_vs_workers(args.workers, args.benchmark_episodes, args.rounds),
        "memory": peak_worker_memory(
            {"planners": ("hmdp-mpc", "rule-based"), "planners and RL": ("hmdp-mpc", "rule-based", "ppo")},
            args.memory_episodes,
        ),
    }
    results["meta"] = {**meta, "load_end": round(os.getloadavg()[0], 2)}
    for path in write_report(Path(args.out), results):
        print(path)
    return 0
