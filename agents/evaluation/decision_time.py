"""Decision time of the planners, against a simulator-copy planner's node expansion.

Each agent drives its own episode of ``hmdp-lane-change-v0`` with ``{"scenario": "random"}`` for
seeds 0..N-1 (``low_level="ideal"`` by default: the low level does not change what a decision
costs, only how long the episodes take to simulate); every ``agent.act`` call is timed with
``time.perf_counter`` (wall clock) and ``time.process_time`` (this process's CPU time, which a
busy shared machine inflates less), after one untimed decision per agent that compiles its
kernels (numba; cached on disk, so only a machine's first run pays it). In the same run, the
script times what a planner that searches on copies of the simulator (rl-agents' OPD) pays per node expansion: one ``copy.deepcopy(env.unwrapped)`` of a
reset highway-env ``highway-fast-v0`` plus one ``step`` of the copy. The table gives each agent's
median and p99 decision time and how many times cheaper its median is than one node expansion.

    python scripts/bench_planner.py                    # 200 episodes per agent
    python scripts/bench_planner.py --episodes 20 --low-level mpc
"""

from __future__ import annotations

import argparse
import copy
import time
import warnings

import gymnasium as gym
import highway_env  # noqa: F401  (registers highway-fast-v0)
import numpy as np
from tqdm import tqdm

import hmdp_gym
from agents import REGISTRY, make_agent
from agents.evaluation.rollout import run_episode
from hmdp_gym.settings import LOW_LEVELS

PLANNERS = tuple(name for name, spec in REGISTRY.items() if not spec.needs_model)
MS = 1e3  # [ms/s]


def episode_decision_times(agent_name: str, seed: int, low_level: str) -> list[tuple[float, float]]:
    """Run one random episode with the agent; returns (wall, CPU) time of every decision [s]."""
    env = gym.make(hmdp_gym.ENV_ID, config={"scenario": "random", "low_level": low_level})
    episode = run_episode(env, make_agent(agent_name, env), seed)
    env.close()
    return [(step.decision_wall_s, step.decision_cpu_s) for step in episode.steps]


def warm_up(agent_name: str) -> None:
    """One untimed decision: compiles the agent's kernels (or loads them from numba's cache)."""
    env = gym.make(hmdp_gym.ENV_ID, config={"scenario": "random"})
    obs, _ = env.reset(seed=0)
    make_agent(agent_name, env).act(obs)
    env.close()


def node_expansion_times(repetitions: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """(deepcopy, step) wall times [s] of ``repetitions`` node expansions on highway-fast-v0."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        env = gym.make("highway-fast-v0")
        env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    copies, steps = np.empty(repetitions), np.empty(repetitions)
    for i in range(repetitions):
        start = time.perf_counter()
        state = copy.deepcopy(env.unwrapped)
        copied = time.perf_counter()
        state.step(int(rng.integers(env.action_space.n)))
        copies[i], steps[i] = copied - start, time.perf_counter() - copied
    env.close()
    return copies, steps


def table(rows: list[tuple[str, ...]], header: tuple[str, ...]) -> str:
    """A markdown table, columns padded."""
    widths = [max(len(r[i]) for r in (header, *rows)) for i in range(len(header))]

    def line(row: tuple[str, ...]) -> str:
        return "| " + " | ".join(c.ljust(w) for c, w in zip(row, widths, strict=True)) + " |"

    rule = "|" + "|".join("-" * (w + 2) for w in widths) + "|"
    return "\n".join([line(header), rule, *map(line, rows)])


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--episodes", type=int, default=200, help="random episodes per agent (seeds 0..N-1)")
    parser.add_argument("--low-level", default="ideal", choices=LOW_LEVELS, help="the env's low level")
    parser.add_argument("--repetitions", type=int, default=200, help="highway-fast-v0 node expansions timed")
    args = parser.parse_args(argv)

    times: dict[str, list[tuple[float, float]]] = {name: [] for name in PLANNERS}
    for name in PLANNERS:
        warm_up(name)
    for seed in tqdm(range(args.episodes), desc="episodes", unit="ep"):
        for name in PLANNERS:  # interleaved, so load changes hit all agents alike
            times[name] += episode_decision_times(name, seed, args.low_level)
    copies, steps = node_expansion_times(args.repetitions)
    node = np.median(copies + steps)

    rows = []
    for label in PLANNERS:
        wall, cpu = np.asarray(times[label]).T
        rows.append(
            (label, str(len(wall)), f"{np.median(wall) * MS:.3f}", f"{np.percentile(wall, 99) * MS:.3f}",
             f"{wall.mean() * MS:.3f}", f"{np.median(cpu) * MS:.3f}", f"{np.percentile(cpu, 99) * MS:.3f}",
             f"{node / np.median(wall):.1f}x")
        )  # fmt: skip
    total = copies + steps
    rows.append(
        ("highway-fast-v0 deepcopy + step (1 node)", str(args.repetitions), f"{node * MS:.3f}",
         f"{np.percentile(total, 99) * MS:.3f}", f"{total.mean() * MS:.3f}", "-", "-", "1x")
    )  # fmt: skip
    header = ("decision maker", "decisions", "median [ms]", "p99 [ms]", "mean [ms]", "CPU median [ms]",
              "CPU p99 [ms]", "node / median")  # fmt: skip
    print(
        f"\n{args.episodes} random episodes per agent, low_level={args.low_level!r}, seeds 0..{args.episodes - 1}"
    )
    print(table(rows, header))
    print(
        f"node expansion = deepcopy {np.median(copies) * MS:.3f} ms + step {np.median(steps) * MS:.3f} ms (medians)"
    )
    return 0
