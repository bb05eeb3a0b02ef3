"""Running benchmark tasks: one episode's record, here or on Ray (local processes:
:mod:`agents.evaluation.workers`).

Workers run one BLAS/torch thread each, so N workers use N cores; results do not depend on the
number of workers, since every episode's seed comes from its task.
"""

from __future__ import annotations

import itertools
import json
import sys
import warnings
from collections.abc import Callable, Sequence
from typing import Any

import gymnasium as gym

import hmdp_gym
from agents import agent_spec, make_agent
from agents.evaluation.commonroad_out import task_outputs
from agents.evaluation.rollout import Episode, run_episode
from agents.evaluation.tasks import EpisodeTask, env_config
from hmdp_gym.recording import RecordTrajectories

_AGENT_CACHE: dict[tuple[str, str | None, str | None], Any] = {}


def _set_single_thread() -> None:
    """One BLAS/torch thread per process: workers run side by side, results do not depend on it."""
    if "torch" in sys.modules:
        sys.modules["torch"].set_num_threads(1)


def agent_for(task: EpisodeTask, env: gym.Env):
    """A fresh agent for the episode; model agents (a model load each) are built once per process.

    An agent from outside the package is built from its ``module:Class`` (``task.agent_target``),
    with the task's keyword arguments.
    """
    name = task.agent_target or task.agent
    kwargs = json.loads(task.agent_kwargs) if task.agent_kwargs else {}
    if not agent_spec(name).needs_model:
        return make_agent(name, env, **kwargs)
    cache_key = (task.agent, task.model_path, task.agent_kwargs)
    if cache_key not in _AGENT_CACHE:
        if task.model_path is not None:
            kwargs["model_path"] = task.model_path
        _AGENT_CACHE[cache_key] = make_agent(name, env, **kwargs)
        _set_single_thread()
    return _AGENT_CACHE[cache_key]


def play(
    task: EpisodeTask,
    render_mode: str | None = None,
    on_env: Callable[[gym.Env], Any] | None = None,
    **rollout: Any,
) -> tuple[dict, Episode, gym.Env]:
    """Play a task's episode; its ``episodes.jsonl`` record, the episode and the (open) env.

    :param on_env: called with the env once it is made, before the episode (to hook it)
    :param rollout: ``on_reset`` and ``on_step`` callbacks of :func:`~agents.evaluation.rollout.run_episode`
    """
    config = env_config(task)
    env = gym.make(hmdp_gym.ENV_ID, config=config, render_mode=render_mode)
    if task.crime or task.export_dir:
        env = RecordTrajectories(env)
    if on_env is not None:
        on_env(env)
    agent = agent_for(task, env)
    episode = run_episode(env, agent, task.seed, **rollout)
    record = {
        "key": task.key,
        "agent": task.agent,
        "suite": task.suite,
        "setting": task.setting,
        "index": task.index,
        "seed": task.seed,
        "low_level": task.low_level,
        "scenario": episode.info["scenario"],
        "decisions": len(episode.steps),
        "metrics": episode.metrics,
        "timeline": episode.timeline(),
        "timing": {"decision_time_s": episode.decision_times, "wall_time_s": episode.wall_time_s},
    }
    for key in (
        "description",
        "reference",
        "recording_end",
    ):  # what a scenario says of itself (recorded traffic: its reference, where its recording ends)
        if isinstance(config["scenario"], dict) and key in config["scenario"]:
            record[key] = config["scenario"][key]
    if isinstance(env, RecordTrajectories):
        record.update(task_outputs(task, env.recording))
    return record, episode, env


class EpisodeError(RuntimeError):
    """An episode raised: the message names its key and seed."""


def run_task(task: EpisodeTask) -> dict:
    """The ``episodes.jsonl`` record of a task's episode; any error re-raised naming the episode."""
    try:
        record, _, env = play(task)
        env.close()
        return record
    except Exception as error:
        raise EpisodeError(
            f"episode {task.key} (seed {task.seed}) failed: {type(error).__name__}: {error}"
        ) from error


THREAD_VARIABLES = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
"""Worker environment: one BLAS thread each (set before numpy loads), so N workers use N cores."""


def run_ray(
    tasks: Sequence[EpisodeTask],
    workers: int,
    address: str | None,
    on_result: Callable[[dict], None],
    outside: Sequence[str] = (),
) -> None:
    """Run the tasks as Ray tasks: on a local Ray with ``workers`` CPUs, or on the cluster at ``address``.

    :param outside: the ``module:Class`` of the agents from outside the package; those not
        installed are shipped to Ray's workers (``runtime_env["py_modules"]``)
    """
    import ray

    from agents.outside import local_module

    runtime_env: dict[str, Any] = {"env_vars": dict(THREAD_VARIABLES)}
    modules = {id(m): m for m in (local_module(target) for target in outside) if m is not None}
    if modules:
        runtime_env["py_modules"] = list(modules.values())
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
