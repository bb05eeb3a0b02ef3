"""Throughput of ``hmdp-lane-change-v0`` against highway-env's ``highway-fast-v0``, in one process.

Both environments take random valid actions (ours drawn from the action mask), rendering off,
and are reset when an episode ends. They run in alternating rounds of ``--round`` seconds each,
so a load change on a shared machine hits both alike; the figures are env steps per second of
wall-clock time (resets included) and their ratio.

Ours runs the ``"random"`` scenarios restricted to the traffic settings with at least 8 vehicles
(the ``medium`` and ``dense`` ones; the mean count is printed) with ``low_level="mpc"``.

    python scripts/bench_env.py                 # ~4 s per environment
    python scripts/bench_env.py --seconds 10 --profile
"""

from __future__ import annotations

import argparse
import cProfile
import io
import pstats
import time
import warnings

import gymnasium as gym
import highway_env  # noqa: F401  (registers highway-fast-v0)
import numpy as np

import hmdp_gym
from hmdp_gym import scenarios
from hmdp_gym.mpc import MPCController
from hmdp_gym.settings import LOW_LEVELS

DENSE_SETTINGS = [name for name in scenarios.traffic_settings() if not name.startswith("sparse")]


class Runner:
    """Steps one environment with random valid actions and counts steps and wall time."""

    def __init__(self, env: gym.Env, seed: int, masked: bool) -> None:
        self.env = env
        self.masked = masked
        self.rng = np.random.default_rng(seed)
        self.steps = 0
        self.episodes = 0
        self.seconds = 0.0
        self.vehicles: list[int] = []
        env.action_space.seed(seed)
        env.reset(seed=seed)
        self._count_vehicles()

    def _count_vehicles(self) -> None:
        world = getattr(self.env.unwrapped, "world", None)
        if world is not None:
            self.vehicles.append(world.traffic.n)

    def _action(self) -> int:
        if self.masked:
            valid = np.flatnonzero(self.env.unwrapped.action_masks())
            return int(valid[self.rng.integers(len(valid))])
        return int(self.env.action_space.sample())

    def run(self, seconds: float) -> None:
        start = time.perf_counter()
        end = start + seconds
        while True:
            _, _, terminated, truncated, _ = self.env.step(self._action())
            self.steps += 1
            if terminated or truncated:
                self.env.reset()
                self.episodes += 1
                self._count_vehicles()
            now = time.perf_counter()
            if now >= end:
                break
        self.seconds += now - start

    @property
    def rate(self) -> float:
        return self.steps / max(self.seconds, 1e-12)


def make_ours(low_level: str) -> gym.Env:
    config = {"scenario": "random", "traffic_settings": DENSE_SETTINGS, "low_level": low_level}
    return gym.make(hmdp_gym.ENV_ID, config=config)


def mpc_share(seconds: float, seed: int) -> tuple[float, float]:
    """Fraction of our step time spent in ``MPCController.control`` and its mean call time [s]."""
    spent = [0.0, 0]
    original = MPCController.control

    def timed(self, *args, **kwargs):
        start = time.perf_counter()
        try:
            return original(self, *args, **kwargs)
        finally:
            spent[0] += time.perf_counter() - start
            spent[1] += 1

    MPCController.control = timed
    try:
        runner = Runner(make_ours("mpc"), seed, masked=True)
        runner.run(seconds)
    finally:
        MPCController.control = original
    return spent[0] / max(runner.seconds, 1e-12), spent[0] / max(spent[1], 1)


def profile(seconds: float, seed: int, top: int) -> str:
    """cProfile of our env for ``seconds``: the ``top`` entries by internal time."""
    runner = Runner(make_ours("mpc"), seed, masked=True)
    profiler = cProfile.Profile()
    profiler.enable()
    runner.run(seconds)
    profiler.disable()
    out = io.StringIO()
    pstats.Stats(profiler, stream=out).sort_stats("tottime").print_stats(top)
    return out.getvalue()


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=4.0, help="wall time per environment [s]")
    parser.add_argument("--round", type=float, default=0.5, help="length of one alternating round [s]")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--low-level", default="mpc", choices=LOW_LEVELS, help="our low level")
    parser.add_argument("--profile", action="store_true", help="also print a cProfile of our env")
    parser.add_argument("--top", type=int, default=25, help="profile entries to print")
    args = parser.parse_args(argv)
    if args.seconds <= 0 or args.round <= 0:
        parser.error("--seconds and --round must be > 0")

    warnings.filterwarnings("ignore")
    ours = Runner(make_ours(args.low_level), args.seed, masked=True)
    theirs = Runner(gym.make("highway-fast-v0"), args.seed, masked=False)
    ours.run(0.2)  # warm up (solver setup, caches), not counted
    theirs.run(0.2)
    for runner in (ours, theirs):
        runner.steps, runner.seconds = 0, 0.0
    rounds = max(1, round(args.seconds / args.round))
    print(f"{rounds} rounds of {args.seconds / rounds:.2f} s per environment")
    for k in range(rounds):
        ours.run(args.seconds / rounds)
        theirs.run(args.seconds / rounds)
        print(
            f"  round {k + 1:3d}/{rounds}: hmdp-lane-change-v0 {ours.rate:8.1f} steps/s   "
            f"highway-fast-v0 {theirs.rate:6.1f} steps/s   ratio {ours.rate / theirs.rate:5.1f}x",
            flush=True,
        )
    print()
    print(
        f"hmdp-lane-change-v0 (random, {args.low_level}, {np.mean(ours.vehicles):.1f} vehicles on average, "
        f"min {min(ours.vehicles)}): {ours.rate:.1f} env steps/s ({ours.steps} steps, {ours.episodes} episodes)"
    )
    print(
        f"highway-fast-v0: {theirs.rate:.1f} env steps/s ({theirs.steps} steps, {theirs.episodes} episodes)"
    )
    print(f"ratio: {ours.rate / theirs.rate:.1f}x (goal >= 30x)")
    if args.low_level == "mpc":
        share, per_call = mpc_share(min(args.seconds, 2.0), args.seed)
        print(f"MPCController.control: {share:.0%} of our step time, {per_call * 1e6:.0f} us per call")
    if args.profile:
        print()
        print(profile(args.seconds, args.seed, args.top))
