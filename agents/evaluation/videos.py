"""Videos of the worst episodes: each re-run with rendering (same seed, same episode), a frame per T_l."""

from __future__ import annotations

import math
import os
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from agents.evaluation.runner import play
from agents.evaluation.statistics import group_order
from agents.evaluation.tasks import EpisodeTask


def worst_episodes(records: Sequence[dict], agent: str, k: int) -> list[dict]:
    """The ``k`` worst episodes of ``agent``: collisions first, then by minimum TTC."""

    def badness(record: dict) -> tuple:
        ttc = record["metrics"]["min_ttc"]
        return (not record["metrics"]["collision"], math.inf if ttc is None else ttc, record["key"])

    return sorted((r for r in records if r["agent"] == agent), key=badness)[:k]


class FrameRecorder:
    """Collects a frame after the reset and after every low-level step of an env it is attached to."""

    def __init__(self) -> None:
        self.frames: list[np.ndarray] = []
        self._env = None

    def attach(self, env) -> None:
        self._env = env.unwrapped
        self._env.set_low_level_callback(self.capture)

    def capture(self, *_) -> None:
        self.frames.append(_even(self._env.render()))


def record_video(task: EpisodeTask, path: Path) -> dict:
    """Re-run ``task`` with rendering, a frame per low-level step, and write an MP4 and, beside it
    with the suffix ``.png``, its last frame (the collision, or how the episode ended) as the
    still a page shows before it plays; returns the record."""
    import imageio.v2 as imageio

    os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
    recorder = FrameRecorder()
    record, _, env = play(task, render_mode="rgb_array", on_env=recorder.attach, on_reset=recorder.capture)
    env.close()
    frames = recorder.frames
    duration = record["metrics"]["duration"]
    fps = (len(frames) - 1) / duration if duration > 0 and len(frames) > 1 else 1.0  # real time
    imageio.mimwrite(path, frames, fps=fps, macro_block_size=1)
    imageio.imwrite(path.with_suffix(".png"), frames[-1])
    return record


def _even(frame: np.ndarray) -> np.ndarray:
    """Crop a frame to even dimensions (H.264's 4:2:0 needs them)."""
    h, w = frame.shape[:2]
    return frame[: h - h % 2, : w - w % 2]


@dataclass(frozen=True)
class Video:
    """A written video and the record of the episode it shows."""

    path: Path
    record: dict


def write_videos(
    out: Path, records: Sequence[dict], k: int, task_of: Callable[[dict], EpisodeTask], pool=None
) -> list[Video]:
    """MP4s of each agent's ``k`` worst episodes in ``out/videos``; returns them.

    :param task_of: the task that ran a record (:func:`agents.evaluation.tasks.task_of_record`)
    :param pool: an :class:`~agents.evaluation.workers.Workers` to render the videos side by side
    """
    videos = out / "videos"
    videos.mkdir(exist_ok=True)
    agents = sorted({r["agent"] for r in records}, key=lambda a: group_order((a,), ("agent",)))
    chosen = [record for agent in agents for record in worst_episodes(records, agent, k)]
    jobs = []
    for record in chosen:
        task = task_of(record)
        path = videos / f"{record['agent']}_{task.suite}_{task.setting}_{task.index}.mp4".replace("/", "-")
        jobs.append((task, path))
    replays = pool.map(_record_video, jobs) if pool is not None else [_record_video(job) for job in jobs]
    for record, (_, path), replay in zip(chosen, jobs, replays, strict=True):
        if replay["metrics"] != record["metrics"]:
            print(
                f"warning: the re-run of {record['key']} for {path.name} differs from the recorded episode",
                file=sys.stderr,
            )
    return [Video(path, record) for record, (_, path) in zip(chosen, jobs, strict=True)]


def _record_video(job: tuple[EpisodeTask, Path]) -> dict:
    return record_video(*job)
