"""The benchmark's argument checks: every argument is checked before any episode runs, and a bad
one fails with ``parser.error`` (exit 2) naming it: first the quick checks
(:func:`check_arguments`), then whether every agent can be built (:func:`probe_agents`, while the
worker processes start)."""

from __future__ import annotations

import argparse
import importlib.util
import json
import sys
from dataclasses import dataclass, field
from pathlib import Path

import gymnasium as gym

import hmdp_gym
from agents import MODEL_AGENTS, REGISTRY, AgentClassError, agent_names, agent_spec, make_agent
from agents.evaluation import arguments
from agents.evaluation.ray_address import ray_address_problem
from agents.evaluation.store import EPISODES_FILE
from agents.evaluation.tasks import (
    FIXED_SUITES,
    SETTING_SUITES,
    SUITES,
    AgentOptions,
    commonroad_settings,
    suite_settings,
)
from hmdp_gym.scenarios.schema import load_scenario_file


@dataclass
class Setup:
    """Validated arguments: what to run and where."""

    agents: list[str]
    suites: dict[str, list[str]]
    files: dict[str, str]
    out: Path
    workers: int
    skipped: list[tuple[str, str]]
    models: dict[str, str]
    options: dict[str, AgentOptions] = field(default_factory=dict)
    export_dir: Path | None = None
    """Agent -> its ``--agent-kwargs`` and, for an agent from outside the package, its ``module:Class``."""

    def outside_targets(self) -> list[str]:
        """The ``module:Class`` of every agent from outside the package."""
        return [options.target for options in self.options.values() if options.target]

    def built_as(self, name: str) -> str:
        """What builds agent ``name`` in another process: its ``module:Class`` if it is from
        outside the package, else its name."""
        options = self.options.get(name)
        return options.target if options is not None and options.target else name

    def kwargs(self, name: str) -> dict:
        """The keyword arguments ``--agent-kwargs`` gives agent ``name``."""
        options = self.options.get(name)
        return json.loads(options.kwargs) if options is not None and options.kwargs else {}


def _check_agents(parser: argparse.ArgumentParser, args: argparse.Namespace) -> tuple[list[str], dict]:
    """The agents, and the ``module:Class`` of those from outside the package, each imported and
    checked to be an agent (an error names what is wrong)."""
    if args.agents is None:
        agents = list(agent_names())
    else:
        agents = arguments.check_names(parser, "--agents", args.agents)
    targets = {}
    for name in agents:
        try:
            spec = agent_spec(name)
        except ValueError:
            parser.error(
                f"--agents: unknown agent {name!r}; expected any of {list(agent_names())} or package.module:Class"
            )
        if name in REGISTRY:
            continue
        try:
            spec.agent_class(name)
        except AgentClassError as error:
            parser.error(f"--agents: {error}")
        targets[name] = spec.target
    return agents, targets


def _check_agent_kwargs(parser: argparse.ArgumentParser, args: argparse.Namespace, agents: list[str]) -> dict:
    """``--agent-kwargs NAME=JSON`` items: NAME one of the run's agents, JSON an object."""
    given: dict[str, dict] = {}
    for item in args.agent_kwargs or []:
        name, equals, text = item.partition("=")
        if not equals or not name:
            parser.error(f"--agent-kwargs: expected NAME='{{json}}', got {item!r}")
        if name not in agents:
            parser.error(f"--agent-kwargs: {name!r} is not among the run's agents {agents}")
        try:
            value = json.loads(text)
        except json.JSONDecodeError as error:
            parser.error(f"--agent-kwargs: {name}: not valid JSON ({error})")
        if not isinstance(value, dict):
            parser.error(f"--agent-kwargs: {name}: expected a JSON object of keyword arguments, got {text!r}")
        given[name] = value
    return given


def _check_suites(parser: argparse.ArgumentParser, args: argparse.Namespace) -> tuple[dict, dict]:
    """The suites and their settings, and the scenario files by stem."""
    suites: dict[str, list[str]] = {}
    files: dict[str, str] = {}
    for item in arguments.check_names(parser, "--suite", args.suite):
        try:
            if item in SUITES:
                suites[item] = suite_settings(item)
                continue
            if item.endswith(".xml"):  # a CommonRoad file: a setting per lane-change situation
                files.update(commonroad_settings(str(Path(item).resolve())))
                continue
        except ValueError as error:
            parser.error(f"--suite: {item}: {error}")
        if not (item.endswith(".json") or Path(item).exists()):
            parser.error(
                f"--suite: unknown suite {item!r}; expected any of {list(SUITES)} or a JSON or CommonRoad file"
            )
        try:
            load_scenario_file(item)
        except ValueError as error:
            parser.error(f"--suite: {item}: {error}")
        stem = Path(item).stem
        if stem in files or stem in SUITES:
            parser.error(
                f"--suite: two scenario files named {stem!r} (or a file named like a suite); rename one"
            )
        files[stem] = str(Path(item).resolve())
    if files:
        suites["file"] = list(files)
    if args.settings is not None:
        _choose_settings(parser, arguments.check_names(parser, "--settings", args.settings), suites)
    return suites, files


def _choose_settings(parser: argparse.ArgumentParser, names: list[str], suites: dict[str, list[str]]) -> None:
    """Narrow the random and adversarial suites to ``--settings`` (a suite left empty is dropped)."""
    selectable = {name: suite for suite in SETTING_SUITES if suite in suites for name in suites[suite]}
    if not selectable:
        parser.error(
            "--settings: only the random and adversarial suites have settings; add --suite random or adversarial"
        )
    for name in names:
        if name not in selectable:
            parser.error(
                f"--settings: unknown setting {name!r} for suites {[s for s in suites if s in SETTING_SUITES]}; "
                f"expected any of {list(selectable)} (hmdp-benchmark --list describes them)"
            )
    for suite in SETTING_SUITES:
        if suite in suites:
            chosen = [name for name in names if selectable[name] == suite]
            if chosen:
                suites[suite] = chosen
            else:
                del suites[suite]


def _check_execution(parser: argparse.ArgumentParser, args: argparse.Namespace) -> None:
    if args.address is not None and args.backend != "ray":
        parser.error("--address: only with --backend ray")
    if args.backend == "ray" and importlib.util.find_spec("ray") is None:
        parser.error("--backend: ray is not installed; pip install 'hmdp-gym[distributed]'")
    if args.backend == "ray" and args.address is not None:
        problem = ray_address_problem(args.address)
        if problem is not None:
            parser.error(problem)
    if args.timeline_episode is not None and args.timeline_episode.count("/") < 2:  # a setting may hold "/"
        parser.error(f"--timeline-episode: expected SUITE/SETTING/INDEX, got {args.timeline_episode!r}")


def _check_commonroad_out(parser: argparse.ArgumentParser, args: argparse.Namespace) -> Path | None:
    """``--export-commonroad DIR`` (a writable folder) and ``--crime`` need commonroad-io, and
    ``--crime`` commonroad-crime: installed, or an error saying how to install it."""
    if (args.export_commonroad or args.crime) and importlib.util.find_spec("commonroad") is None:
        option = "--export-commonroad" if args.export_commonroad else "--crime"
        parser.error(f"{option}: needs commonroad-io: pip install 'hmdp-gym[commonroad]'")
    if args.crime and importlib.util.find_spec("commonroad_crime") is None:
        parser.error("--crime: commonroad-crime is not installed: pip install 'hmdp-gym[crime]'")
    if args.export_commonroad is None:
        return None
    return arguments.writable_directory(parser, "--export-commonroad", Path(args.export_commonroad)).resolve()


def _check_out(parser: argparse.ArgumentParser, args: argparse.Namespace) -> Path:
    out = arguments.writable_directory(parser, "--out", Path(args.out))
    episodes_file = out / EPISODES_FILE
    if args.resume and args.overwrite:
        parser.error("--resume: not together with --overwrite")
    if episodes_file.exists() and episodes_file.stat().st_size > 0 and not (args.resume or args.overwrite):
        parser.error(
            f"--out: {str(out)!r} holds a previous run's {EPISODES_FILE}; pass --resume to continue it or --overwrite to start again"
        )
    return out


def _check_models(parser: argparse.ArgumentParser, args: argparse.Namespace, agents: list[str]) -> dict:
    """``--model NAME=PATH`` items; a named model's agent joins the run."""
    models: dict[str, str] = {}
    for item in args.model or []:
        name, _, path = item.partition("=")
        if name not in MODEL_AGENTS or not path:
            parser.error(f"--model: expected NAME=PATH with NAME one of {list(MODEL_AGENTS)}, got {item!r}")
        if not Path(path).is_file():
            parser.error(f"--model: {name}: model file {path!r} does not exist")
        models[name] = str(Path(path).resolve())
        if name not in agents:
            agents.append(name)
    return models


def _episodes_planned(args: argparse.Namespace, agents: list[str], suites: dict[str, list[str]]) -> int:
    """How many episodes the arguments ask for (fixed scenarios run once per agent)."""
    per_agent = sum(
        len(settings) * (1 if suite in FIXED_SUITES else args.episodes) for suite, settings in suites.items()
    )
    return per_agent * len(agents)


def _check_workers(parser: argparse.ArgumentParser, args: argparse.Namespace, planned: int) -> int:
    """The processes (or local Ray CPUs) to run: ``--workers`` (default: every core), capped at the
    cores this process may use and at the episodes asked for, with a note when capped; a Ray
    cluster (``--address``) brings its own CPUs."""
    cores = arguments.default_workers()
    if args.address is not None:
        return cores if args.workers is None else args.workers
    requested = cores if args.workers is None else args.workers
    workers = min(requested, cores, max(planned, 1))
    if args.workers is not None and workers < args.workers:
        limit = (
            f"the {cores} cores this process may use"
            if workers == cores
            else f"the {planned} episodes asked for"
        )
        print(f"note: --workers {args.workers}: capped at {workers}, {limit}", file=sys.stderr)
    return workers


def _probe_agents(parser, args, setup: Setup) -> list[tuple[str, str]]:
    """Build every agent once; one that cannot be built fails the run if it was asked for by name,
    and is skipped with a note otherwise. Returns the skipped ones with the reason."""
    skipped = []
    agents, models = setup.agents, setup.models
    probe = gym.make(hmdp_gym.ENV_ID, config={"low_level": args.low_level})
    for name in list(agents):
        kwargs = {**setup.kwargs(name), **({"model_path": models[name]} if name in models else {})}
        try:
            make_agent(name, probe, **kwargs)
        except Exception as error:  # an outside agent's constructor may raise anything
            reason = (
                str(error)
                if isinstance(error, (ValueError, ImportError, OSError))
                else f"{type(error).__name__}: {error}"
            )
            if args.agents is not None or name in models or setup.kwargs(name):
                option = (
                    "--model" if name in models else "--agent-kwargs" if setup.kwargs(name) else "--agents"
                )
                parser.error(f"{option}: {name}: {reason}")
            agents.remove(name)
            skipped.append((name, reason))
    probe.close()
    if not agents:
        parser.error("--agents: no agent could be built: " + "; ".join(f"{n}: {e}" for n, e in skipped))
    return skipped


def check_arguments(parser: argparse.ArgumentParser, args: argparse.Namespace) -> Setup:
    """Check every argument but whether the agents can be built (:func:`probe_agents`), quickly;
    ``parser.error`` (exit 2) names the bad one."""
    agents, targets = _check_agents(parser, args)
    suites, files = _check_suites(parser, args)
    _check_execution(parser, args)
    out = _check_out(parser, args)
    models = _check_models(parser, args, agents)
    kwargs = _check_agent_kwargs(parser, args, agents)
    options = {
        name: AgentOptions(
            json.dumps(kwargs[name], sort_keys=True) if name in kwargs else None, targets.get(name)
        )
        for name in agents
        if name in kwargs or name in targets
    }
    workers = _check_workers(parser, args, _episodes_planned(args, agents, suites))
    export_dir = _check_commonroad_out(parser, args)
    return Setup(
        agents=agents,
        suites=suites,
        files=files,
        out=out,
        workers=workers,
        skipped=[],
        models=models,
        options=options,
        export_dir=export_dir,
    )


def probe_agents(parser: argparse.ArgumentParser, args: argparse.Namespace, setup: Setup) -> None:
    """Build every agent of ``setup`` once (the seconds of the env's imports); one that cannot be
    built fails the run if asked for by name, and is dropped into ``setup.skipped`` otherwise."""
    setup.skipped = _probe_agents(parser, args, setup)


def check_timeline_episode(parser: argparse.ArgumentParser, episode: str | None, known: set[str]) -> None:
    """``--timeline-episode`` must name an episode of the output (planned now or already run)."""
    if episode is not None and episode not in known:
        examples = ", ".join(sorted(known)[:3])
        parser.error(
            f"--timeline-episode: no episode {episode!r} in this run; expected SUITE/SETTING/INDEX such as {examples}"
        )
