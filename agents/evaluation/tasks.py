"""What a benchmark runs: suites, their settings, and one seeded task per episode.

Seeds: episode ``i`` of ``setting`` in ``suite`` has the seed ``episode_seed(seed, suite, setting,
i)``, independent of the agent (every agent meets the same episodes) and of the number of workers.
The ``paper`` suite, the ``real`` suite (every lane-change situation of the shipped CommonRoad
recordings, :mod:`hmdp_gym.scenarios.commonroad`) and scenario files (JSON, or CommonRoad XML:
a setting per situation) are fixed scenarios; the env and the agents are deterministic, so they
run one episode per agent whatever the episode count says (copies would be identical and would
narrow the intervals falsely).
"""

from __future__ import annotations

import functools
import hashlib
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from hmdp_gym import scenarios
from hmdp_gym.config import env_defaults

SUITES = ("paper", "random", "nominal", "adversarial", "real")
SUITE_DESCRIPTIONS = {
    "paper": "the paper's case study: a stopped car 150 m ahead, Ob surging behind in the target lane",
    "random": "seeded random traffic in 18 named settings (density x surge x obstacle)",
    "nominal": "seeded traffic that moves exactly as the planner's model predicts",
    "adversarial": "seeded families of scripted target-lane traffic that turns against the lane change",
    "real": "recorded traffic: every lane change of the shipped NGSIM US-101 CommonRoad recordings",
}
FIXED_SUITES = ("paper", "real", "file")  # deterministic single scenarios: one episode per agent
SETTING_SUITES = ("random", "adversarial")  # suites with named settings to choose from
AFTER_GOAL_DEFAULT = env_defaults()["after_goal"]
EPISODE_SEED_RULE = "sha256(f'{seed}/{suite}/{setting}/{index}')[:4] little-endian"


def suite_settings(suite: str) -> list[str]:
    """The settings of a named suite: traffic settings, adversarial kinds, or the suite itself."""
    if suite == "random":
        return scenarios.traffic_settings()
    if suite == "adversarial":
        return scenarios.adversarial_kinds()
    if suite in ("paper", "nominal"):
        return [suite]
    if suite == "real":
        return [situation["name"] for situation in _needs_commonroad(_real_situations)]
    raise ValueError(f"suite: unknown suite {suite!r}, expected one of {list(SUITES)}")


@dataclass(frozen=True)
class EpisodeTask:
    """One episode to run: an agent on one setting of one suite, with its seed.

    :param suite: ``"paper"``, ``"random"``, ``"nominal"``, ``"adversarial"`` or ``"file"``
    :param setting: the traffic setting, adversarial kind, ``"paper"``, ``"nominal"`` or file stem
    :param index: episode number within agent x setting
    :param seed: the env's (and agent's) seed, from :func:`episode_seed`
    :param scenario_file: the JSON or CommonRoad XML file of a ``"file"`` suite setting
    :param after_goal: the env's ``after_goal``: ``"idm"`` (a post-goal window, the env's default),
        ``"terminate"`` or ``"agent"``
    :param model_path: an RL agent's model file (None: the shipped one)
    :param agent_kwargs: the agent's keyword arguments as JSON (``--agent-kwargs``), None for none
    :param agent_target: ``module:Class`` of an agent from outside the package (an installed or a
        ``module:Class`` one), so that a helper process builds it without looking the name up again
    :param crime: compute commonroad-crime's measures on the episode's CommonRoad export
    :param export_dir: write the episode as a CommonRoad file into this folder
    """

    agent: str
    suite: str
    setting: str
    index: int
    seed: int
    low_level: str = "mpc"
    scenario_file: str | None = None
    after_goal: str = AFTER_GOAL_DEFAULT
    model_path: str | None = None
    agent_kwargs: str | None = None
    agent_target: str | None = None
    crime: bool = False
    export_dir: str | None = None

    @property
    def key(self) -> str:
        """The episode's identity in ``episodes.jsonl``: agent|suite|setting|index."""
        return episode_key(self.agent, self.suite, self.setting, self.index)

    @property
    def episode_id(self) -> str:
        """``suite/setting/index``: the same episode for every agent."""
        return f"{self.suite}/{self.setting}/{self.index}"


@dataclass(frozen=True)
class AgentOptions:
    """How a task builds its agent beyond the name: keyword arguments as JSON (sorted keys) and
    the ``module:Class`` of an agent from outside the package (None for a shipped one)."""

    kwargs: str | None = None
    target: str | None = None


def episode_key(agent: str, suite: str, setting: str, index: int) -> str:
    return f"{agent}|{suite}|{setting}|{index}"


def episode_seed(base_seed: int, suite: str, setting: str, index: int) -> int:
    """Seed of episode ``index`` of ``setting`` in ``suite``: agent-independent, in [0, 2³²)."""
    digest = hashlib.sha256(f"{base_seed}/{suite}/{setting}/{index}".encode()).digest()
    return int.from_bytes(digest[:4], "little")


def env_config(task: EpisodeTask) -> dict:
    """The ``hmdp-lane-change-v0`` config of a task's episode."""
    config: dict[str, Any] = {"low_level": task.low_level, "after_goal": task.after_goal}
    if task.suite == "random":
        config.update(scenario="random", traffic_settings=[task.setting])
    elif task.suite in ("paper", "nominal"):
        config["scenario"] = task.suite
    elif task.suite == "adversarial":
        config["scenario"] = scenarios.adversarial_scenario(task.setting, np.random.default_rng(task.seed))
    elif task.suite == "real":
        config["scenario"] = _by_name(_real_situations(), task.setting)
    elif task.suite == "file" and task.scenario_file.endswith(".xml"):
        config["scenario"] = _by_name(commonroad_situations(task.scenario_file), task.setting)
    elif task.suite == "file":
        config["scenario"] = task.scenario_file
    else:
        raise ValueError(f"suite: unknown suite {task.suite!r}")
    return config


def task_of_record(
    record: dict,
    files: dict[str, str],
    after_goal: str,
    models: dict[str, str],
    agents: dict[str, AgentOptions] | None = None,
) -> EpisodeTask:
    """The task that ran an ``episodes.jsonl`` record (to replay it, say for a video).

    :param files: scenario file stem -> path; :param models: RL agent -> model file (run.json's)
    :param agents: agent -> its keyword arguments and outside target (:class:`AgentOptions`)
    """
    options = (agents or {}).get(record["agent"], AgentOptions())
    return EpisodeTask(
        agent=record["agent"],
        suite=record["suite"],
        setting=record["setting"],
        index=record["index"],
        seed=record["seed"],
        low_level=record["low_level"],
        scenario_file=files.get(record["setting"]) if record["suite"] == "file" else None,
        after_goal=after_goal,
        model_path=models.get(record["agent"]),
        agent_kwargs=options.kwargs,
        agent_target=options.target,
    )


def plan_tasks(
    agents: Sequence[str],
    suites: dict[str, list[str]],
    episodes: int,
    seed: int,
    low_level: str = "mpc",
    files: dict[str, str] | None = None,
    after_goal: str = AFTER_GOAL_DEFAULT,
    models: dict[str, str] | None = None,
    agents_options: dict[str, AgentOptions] | None = None,
    crime: bool = False,
    export_dir: str | None = None,
) -> list[EpisodeTask]:
    """Every (agent, suite, setting, index) to run, ordered so that all agents advance together.

    :param suites: suite -> its settings (``"file"`` -> file stems, paths in ``files``)
    :param models: RL agent -> model file, for agents not using their shipped model
    :param agents_options: agent -> its keyword arguments and outside target
    :param crime, export_dir: commonroad-crime's measures, CommonRoad files of the episodes (:class:`EpisodeTask`)
    """
    tasks = []
    for suite, settings in suites.items():
        count = 1 if suite in FIXED_SUITES else episodes
        for setting in settings:
            for index in range(count):
                seed_i = episode_seed(seed, suite, setting, index)
                for agent in agents:
                    options = (agents_options or {}).get(agent, AgentOptions())
                    tasks.append(
                        EpisodeTask(
                            agent=agent,
                            suite=suite,
                            setting=setting,
                            index=index,
                            seed=seed_i,
                            low_level=low_level,
                            scenario_file=(files or {}).get(setting) if suite == "file" else None,
                            after_goal=after_goal,
                            model_path=(models or {}).get(agent),
                            agent_kwargs=options.kwargs,
                            agent_target=options.target,
                            crime=crime,
                            export_dir=export_dir,
                        )
                    )
    return tasks


_IMPORT_NOTES: dict[str, list[str]] = {}
"""What the CommonRoad importer left out, by source (``"real"`` or a file), as it imported them."""


def import_notes() -> list[str]:
    """The importer's notes on the recorded situations imported so far (``run.json``'s ``import_notes``)."""
    return [note for notes in _IMPORT_NOTES.values() for note in notes]


@functools.cache
def _real_situations() -> tuple[dict, ...]:
    """The ``real`` suite's situations, imported once per process."""
    from hmdp_gym.scenarios.commonroad import real_situations

    return tuple(real_situations(report=_IMPORT_NOTES.setdefault("real", [])))


def commonroad_settings(path: str) -> dict[str, str]:
    """Situation name -> file, the ``file`` suite's settings of a CommonRoad file; ValueError if it has none."""
    return dict.fromkeys((s["name"] for s in _needs_commonroad(commonroad_situations, path)), path)


def _needs_commonroad(function, *args):
    """``function(*args)``; without commonroad-io installed, a ValueError that says how to get it."""
    try:
        return function(*args)
    except ImportError as error:
        raise ValueError(f"needs commonroad-io: pip install 'hmdp-gym[commonroad]' ({error})") from error


@functools.cache
def commonroad_situations(path: str) -> tuple[dict, ...]:
    """The lane-change situations of a CommonRoad file, imported once per process."""
    from hmdp_gym.scenarios.commonroad import from_commonroad

    return tuple(from_commonroad(path, report=_IMPORT_NOTES.setdefault(path, [])))


def _by_name(situations: Sequence[dict], name: str) -> dict:
    for situation in situations:
        if situation["name"] == name:
            return situation
    raise ValueError(f"setting: no situation {name!r}, expected one of {[s['name'] for s in situations]}")
