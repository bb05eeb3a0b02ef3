"""Episodes out of the package as CommonRoad scenario files, and commonroad-crime's measures on them.

:func:`export_episode` is the API: an agent drives one seeded episode and the episode is written
as a CommonRoad file (:func:`hmdp_gym.scenarios.commonroad_export.to_commonroad`). The benchmark
does the same for each task with ``--export-commonroad DIR`` or ``--crime``
(:func:`task_outputs`); a recorded situation keeps its file's road and ids.
"""

from __future__ import annotations

import re
import tempfile
from pathlib import Path

import gymnasium as gym

from agents.base import Agent
from agents.evaluation.rollout import Episode, run_episode
from agents.evaluation.tasks import EpisodeTask
from hmdp_gym.config import env_defaults
from hmdp_gym.recording import Recording, RecordTrajectories

DECISION_STEPS = round(env_defaults()["simulation_frequency"] / env_defaults()["policy_frequency"])
"""Low-level steps per decision in the benchmark's env (4): where crime's per-decision measures are taken."""


def export_episode(
    env: gym.Env, agent: Agent, seed: int, path: str | Path, recorded_from: str | Path | None = None
) -> tuple[Episode, dict[str, int]]:
    """Let ``agent`` drive the episode of ``seed`` in ``env`` and write it as a CommonRoad file at
    ``path``; the episode and each vehicle's obstacle id by name (the ego's as ``"ego"``).
    An ``env`` already wrapped in :class:`~hmdp_gym.recording.RecordTrajectories` keeps its
    ``recording``.

    :param recorded_from: for a recorded situation (:func:`hmdp_gym.scenarios.from_commonroad`),
        the CommonRoad file it came from: its road, obstacle ids and time steps are kept
    """
    from hmdp_gym.scenarios.commonroad_export import to_commonroad

    recorder = env if isinstance(env, RecordTrajectories) else RecordTrajectories(env)
    episode = run_episode(recorder, agent, seed)
    return episode, to_commonroad(recorder.recording, path, recorded_from)


def recorded_source(task: EpisodeTask) -> Path | None:
    """The CommonRoad file a task's recorded situation came from, or None for other scenarios."""
    if task.suite == "real":
        from hmdp_gym.scenarios.commonroad import shipped_file

        return shipped_file(task.setting.partition("/")[0])
    if task.suite == "file" and task.scenario_file.endswith(".xml"):
        return Path(task.scenario_file)
    return None


def export_name(task: EpisodeTask) -> str:
    """The file name of a task's export: ``agent__suite__setting__index.xml``, other characters
    than letters, digits, ``.``, ``_`` and ``-`` as ``_``."""
    name = f"{task.agent}__{task.suite}__{task.setting}__{task.index}"
    return re.sub(r"[^A-Za-z0-9._-]", "_", name) + ".xml"


def task_outputs(task: EpisodeTask, recording: Recording) -> dict:
    """What ``--export-commonroad`` and ``--crime`` add to a task's record: the file written
    (``commonroad_file``) and crime's measures (``crime``); nothing is kept of a file written only
    for crime."""
    from hmdp_gym.scenarios.commonroad_export import to_commonroad

    extra: dict = {}
    with tempfile.TemporaryDirectory() as scratch:
        folder = Path(task.export_dir) if task.export_dir else Path(scratch)
        path = folder / export_name(task)
        ids = to_commonroad(recording, path, recorded_source(task))
        if task.export_dir:
            extra["commonroad_file"] = str(path)
        if task.crime:
            from agents.evaluation.criticality import crime_measures

            extra["crime"] = crime_measures(path, ids["ego"], DECISION_STEPS)
    return extra
