"""The one episode loop: an agent drives one seeded episode of an env.

Every caller that plays episodes uses :func:`run_episode`: the benchmark, the RL validation during
training, the paper's case study and the planner's timing benchmark (as stable-baselines3 keeps
one ``evaluate_policy``). What a caller needs beyond the :class:`Episode` it gets from the
``on_step`` callback, called after every decision.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym
import numpy as np

from agents.base import Agent


@dataclass
class Step:
    """One decision: what the agent saw and chose, and what the env answered.

    :param obs: the observation the agent decided on, shape ``(observation_size,)``
    :param info: the env's info after the step
    :param diagnostics: the agent's diagnostics of this decision
    :param decision_time_s: time of the decision [s]: the agent's own measure if it gives one, else
        ``decision_wall_s``
    :param decision_wall_s: wall time of ``agent.act`` [s]
    :param decision_cpu_s: this process's CPU time of ``agent.act`` [s]
    :param masked: the request was outside ``info["action_mask"]`` of the step before
    """

    obs: np.ndarray
    action: int
    reward: float
    info: dict
    diagnostics: dict
    decision_time_s: float
    decision_wall_s: float
    decision_cpu_s: float
    masked: bool


@dataclass
class Episode:
    """A finished episode: the reset's observation and info, the ``steps`` in order, the last
    observation and ``info`` (which carries ``info["metrics"]``)."""

    seed: int
    reset_obs: np.ndarray
    reset_info: dict
    steps: list[Step] = field(default_factory=list)
    obs: np.ndarray | None = None
    info: dict = field(default_factory=dict)
    wall_time_s: float = 0.0

    @property
    def metrics(self) -> dict:
        return self.info["metrics"]

    @property
    def total_reward(self) -> float:
        return float(sum(step.reward for step in self.steps))

    @property
    def decision_times(self) -> list[float]:
        return [step.decision_time_s for step in self.steps]

    @property
    def invalid_requests(self) -> int:
        """Requests the transition function refused (the env kept the mode)."""
        return sum(bool(step.info["invalid_action"]) for step in self.steps)

    @property
    def masked_requests(self) -> int:
        """Requests outside the action mask the agent was given."""
        return sum(step.masked for step in self.steps)

    def timeline(self) -> list[dict]:
        """Per decision: ``time``, ``mode``, ``hmdp_action``; ``invalid_action`` and ``fallback`` if so."""
        entries = []
        for step in self.steps:
            info = step.info
            entry = {"time": info["time"], "mode": info["mode"], "hmdp_action": info["hmdp_action"]}
            if info["invalid_action"]:
                entry["invalid_action"] = True
            if step.diagnostics.get("fallback"):
                entry["fallback"] = True
            entries.append(entry)
        return entries


def run_episode(
    env: gym.Env,
    agent: Agent,
    seed: int,
    on_reset: Callable[[np.ndarray, dict], Any] | None = None,
    on_step: Callable[[Step], Any] | None = None,
) -> Episode:
    """Reset ``env`` and ``agent`` with ``seed`` and let the agent drive until the episode ends.

    :param on_reset: called with the first observation and info (a frame at t = 0, say)
    :param on_step: called with each :class:`Step` right after the env stepped (frames, traces)
    """
    start = time.perf_counter()
    obs, info = env.reset(seed=seed)
    agent.reset(seed=seed)
    if on_reset is not None:
        on_reset(obs, info)
    episode = Episode(seed=seed, reset_obs=obs, reset_info=info, obs=obs, info=info)
    done = False
    while not done:
        wall, cpu = time.perf_counter(), time.process_time()
        action = agent.act(obs, info)
        elapsed, cpu = time.perf_counter() - wall, time.process_time() - cpu
        diagnostics = dict(agent.diagnostics or {})
        masked = not bool(info["action_mask"][action])
        seen = obs
        obs, reward, terminated, truncated, info = env.step(action)
        step = Step(
            obs=seen,
            action=int(action),
            reward=float(reward),
            info=info,
            diagnostics=diagnostics,
            decision_time_s=float(diagnostics.get("decision_time_s", elapsed)),
            decision_wall_s=elapsed,
            decision_cpu_s=cpu,
            masked=masked,
        )
        episode.steps.append(step)
        if on_step is not None:
            on_step(step)
        done = terminated or truncated
    episode.obs, episode.info = obs, info
    episode.wall_time_s = time.perf_counter() - start
    return episode
