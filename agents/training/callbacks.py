"""stable-baselines3 callbacks of a training run: checkpoints, validation, training-episode rates."""

from __future__ import annotations

import copy
import time
from collections.abc import Callable
from pathlib import Path

import gymnasium as gym
import numpy as np
from stable_baselines3.common.callbacks import BaseCallback

import hmdp_gym
from agents.evaluation.rollout import Episode, run_episode
from agents.rl.agent import RLAgent
from agents.rl.shielded_agent import ShieldedRLAgent
from agents.training.files import atomic_save, plot_learning_curve, save_checkpoint, write_json

VALIDATION_SEED_BASE = 1_000_000  # validation episodes during training: seeds 1_000_000 + i


def validation_summary(episodes: list[Episode]) -> dict:
    """Rates and means over validation episodes."""
    n = len(episodes)
    returns = np.array([e.total_reward for e in episodes], dtype=float)
    decisions = sum(len(e.steps) for e in episodes)
    return {
        "episodes": n,
        "success_rate": sum(bool(e.info["success"]) for e in episodes) / n,
        "collision_rate": sum(bool(e.info["crashed"]) for e in episodes) / n,
        "mean_return": float(returns.mean()),
        "std_return": float(returns.std()),
        "mean_length": decisions / n,
        "invalid_rate": sum(e.invalid_requests for e in episodes) / max(decisions, 1),
        "masked_actions": sum(e.masked_requests for e in episodes),
        "mean_decision_time_s": sum(sum(e.decision_times) for e in episodes) / max(decisions, 1),
        "fallback_decisions": sum(bool(s.diagnostics.get("fallback")) for e in episodes for s in e.steps),
    }


class CheckpointCallback(BaseCallback):
    """Save a checkpoint every ``save_freq`` timesteps, atomically (tmp file + rename).

    DQN's replay buffer is saved before the model, so a checkpoint zip implies its buffer.
    """

    def __init__(self, save_freq: int, directory: Path, prefix: str, keep: int, replay_buffer: bool) -> None:
        super().__init__()
        self.save_freq = save_freq
        self.directory = directory
        self.prefix = prefix
        self.keep = keep
        self.replay_buffer = replay_buffer
        self._last = 0

    def _on_training_start(self) -> None:
        self._last = self.num_timesteps

    def _on_step(self) -> bool:
        if self.num_timesteps - self._last >= self.save_freq:
            self._last = self.num_timesteps
            save_checkpoint(self.model, self.directory, self.prefix, self.replay_buffer, self.keep)
        return True


class ValidationCallback(BaseCallback):
    """Every ``eval_freq`` timesteps, run the same seeded validation episodes; keep the best model.

    "Best" is the highest success rate, ties broken by the mean return. Results go to
    TensorBoard (``eval/*``), ``evaluations.json`` and ``learning_curve.png``. ``on_validation``
    (the hyperparameter search's pruner) gets each validation's stats and returns False to stop.
    With ``shield`` the validation episodes are played behind the shield, as the model acts.
    """

    def __init__(
        self,
        algo: str,
        env_config: dict,
        out: Path,
        eval_freq: int,
        episodes: int,
        history: dict,
        on_validation: Callable[[dict], bool] | None = None,
        shield: bool = False,
    ) -> None:
        super().__init__()
        self.on_validation = on_validation
        self.agent_class = ShieldedRLAgent if shield else RLAgent
        self.algo = algo
        self.env = gym.make(hmdp_gym.ENV_ID, config=copy.deepcopy(env_config))
        self.out = out
        self.eval_freq = eval_freq
        self.seeds = [VALIDATION_SEED_BASE + i for i in range(episodes)]
        self.history = history
        self.eval_time_s = 0.0
        self._last = 0

    def _on_training_start(self) -> None:
        self._last = self.num_timesteps

    def _on_step(self) -> bool:
        if self.eval_freq > 0 and self.num_timesteps - self._last >= self.eval_freq:
            self._last = self.num_timesteps
            stats = self.evaluate()
            return self.on_validation is None or bool(self.on_validation(stats))
        return True

    def evaluate(self) -> dict:
        start = time.perf_counter()
        agent = self.agent_class.from_model(self.env, self.algo, self.model, deterministic=True)
        stats = validation_summary([run_episode(self.env, agent, seed) for seed in self.seeds])
        stats["timesteps"] = int(self.num_timesteps)
        self.history["evaluations"].append(stats)
        score = [stats["success_rate"], stats["mean_return"]]
        best = self.history.get("best")
        if best is None or score > best["score"]:
            self.history["best"] = {"timesteps": stats["timesteps"], "score": score}
            atomic_save(self.model, self.out / "best_model.zip")
        for key in ("success_rate", "collision_rate", "mean_return", "mean_length", "invalid_rate"):
            self.logger.record(f"eval/{key}", stats[key])
        self.logger.dump(self.num_timesteps)
        write_json(self.out / "evaluations.json", self.history)
        plot_learning_curve(self.history["evaluations"], self.out / "learning_curve.png", title=self.algo)
        self.eval_time_s += time.perf_counter() - start
        print(
            f"[eval] {stats['timesteps']} steps: success {stats['success_rate']:.0%}, "
            f"collisions {stats['collision_rate']:.0%}, return {stats['mean_return']:.1f}",
            flush=True,
        )
        return stats


class EpisodeStatsCallback(BaseCallback):
    """Log the training episodes' success and collision rates (``rollout/*``) to TensorBoard."""

    def _on_step(self) -> bool:
        return True

    def _on_rollout_end(self) -> None:
        episodes = [e for e in self.model.ep_info_buffer if "success" in e]
        if episodes:
            self.logger.record("rollout/success_rate", float(np.mean([e["success"] for e in episodes])))
            self.logger.record("rollout/collision_rate", float(np.mean([e["crashed"] for e in episodes])))
