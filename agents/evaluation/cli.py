"""``hmdp-benchmark``: every agent on every scenario suite, with tables, plots and videos.

It runs ``--episodes`` episodes of every agent on every setting of every suite and writes, in
``--out``: ``episodes.jsonl`` (:mod:`agents.evaluation.store`), ``summary.csv`` / ``summary.md``
per agent x suite and ``summary_by_setting.csv`` (:mod:`agents.evaluation.report`), ``run.json``
(the package version, git commit, arguments, env config and seeds), ``plots/*.png``
(:mod:`agents.evaluation.plots`) and with ``--video K`` the K worst episodes of each agent
(:mod:`agents.evaluation.videos`).

Resumable: ``--resume`` keeps the episodes already in ``episodes.jsonl`` and runs only the missing
ones. Parallel: ``--workers N`` processes (default: all cores), or ``--backend ray`` on a Ray
cluster (``--address`` to join one; ``pip install 'hmdp-gym[distributed]'``).
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import sys
import time
import traceback
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import gymnasium as gym

import hmdp_gym
from agents import AGENT_NAMES, MODEL_AGENTS, make_agent
from agents.evaluation import arguments, provenance
from agents.evaluation.plots import make_plots
from agents.evaluation.report import markdown_table, write_csv, write_markdown
from agents.evaluation.runner import EpisodeError, run_process, run_ray
from agents.evaluation.statistics import summarise
from agents.evaluation.store import EPISODES_FILE, RUN_FILE, EpisodesFileError, EpisodeWriter, read_episodes
from agents.evaluation.tasks import (
    AFTER_GOAL_DEFAULT,
    EPISODE_SEED_RULE,
    SETTING_SUITES,
    SUITES,
    commonroad_settings,
    plan_tasks,
    suite_settings,
)
from agents.evaluation.videos import write_videos
from hmdp_gym.config import AFTER_GOAL
from hmdp_gym.scenarios.schema import load_scenario_file

LOW_LEVELS = ("mpc", "ideal")
BACKENDS = ("process", "ray")
DEFAULT_SUITES = ("random",)
DEFAULT_EPISODES = 3  # per agent x setting: the default command finishes in a few minutes
DEFAULT_OUT = "runs/benchmark"
RESUME_KEYS = ("seed", "low_level", "after_goal", "model")  # arguments a resumed run must share

EPILOG = """examples:
  hmdp-benchmark                                    all agents, every random setting, 3 episodes each
  hmdp-benchmark --agents hmdp-mpc rule-based --suite adversarial --episodes 20 --video 2
  hmdp-benchmark --suite random --settings dense-sudden-stopped dense-sudden-slow --episodes 100 --resume
  hmdp-benchmark --suite paper my_scenario.json --low-level ideal
  hmdp-benchmark --agents hmdp-mpc rule-based --suite real recording.xml   recorded traffic (CommonRoad)
  hmdp-benchmark --backend ray --address auto --episodes 500      on a running Ray cluster
"""


# --------------------------------------------------------------------------- the parser
def _what_to_run(parser: argparse.ArgumentParser) -> None:
    group = parser.add_argument_group("what to run")
    group.add_argument(
        "--agents",
        nargs="+",
        default=None,
        metavar="NAME",
        help=f"agents, any of {', '.join(AGENT_NAMES)} (default: all; RL agents whose model is missing are then skipped with a note)",
    )
    group.add_argument(
        "--suite",
        nargs="+",
        default=list(DEFAULT_SUITES),
        metavar="SUITE",
        help=f"suites: {', '.join(SUITES)} (recorded traffic), scenario JSON files or CommonRoad XML files (default: random)",
    )
    group.add_argument(
        "--settings",
        nargs="+",
        default=None,
        metavar="NAME",
        help="a subset of the random traffic settings and adversarial kinds (default: all of the chosen suites)",
    )
    group.add_argument(
        "--episodes",
        type=arguments.positive_int,
        default=DEFAULT_EPISODES,
        help=f"episodes per agent x setting; fixed scenarios run once (default: {DEFAULT_EPISODES})",
    )
    group.add_argument(
        "--model",
        action="append",
        metavar="NAME=PATH",
        help="an RL agent's model file instead of its shipped one, e.g. dqn=runs/dqn/best_model.zip (repeatable)",
    )


def _episodes(parser: argparse.ArgumentParser) -> None:
    group = parser.add_argument_group("episodes")
    group.add_argument(
        "--seed",
        type=arguments.nonnegative_int,
        default=0,
        help="base seed; every episode's seed derives from it, the suite, setting and index (default: 0)",
    )
    group.add_argument(
        "--low-level",
        choices=LOW_LEVELS,
        default="mpc",
        help="low-level controller of the env (default: mpc)",
    )
    group.add_argument(
        "--after-goal",
        choices=AFTER_GOAL,
        default=AFTER_GOAL_DEFAULT,
        help=f"at the goal: idm (post-goal window, ego on IDM), terminate or agent (default: {AFTER_GOAL_DEFAULT})",
    )


def _output(parser: argparse.ArgumentParser) -> None:
    group = parser.add_argument_group("output")
    group.add_argument(
        "--out", default=DEFAULT_OUT, metavar="DIR", help=f"output directory (default: {DEFAULT_OUT})"
    )
    group.add_argument(
        "--resume", action="store_true", help="keep the episodes already in DIR and run only the missing ones"
    )
    group.add_argument("--overwrite", action="store_true", help="discard a previous run in DIR")
    group.add_argument(
        "--video",
        type=arguments.nonnegative_int,
        default=0,
        metavar="K",
        help="MP4s of the K worst episodes of each agent, by min TTC (default: 0)",
    )
    group.add_argument(
        "--timeline-episode",
        default=None,
        metavar="SUITE/SETTING/INDEX",
        help="episode shown in plots/timeline.png (default: the most critical one)",
    )
    group.add_argument("--no-plots", action="store_true", help="skip plots/*.png")
    group.add_argument("--no-progress", action="store_true", help="no progress bar")


def _execution(parser: argparse.ArgumentParser) -> None:
    group = parser.add_argument_group("execution")
    group.add_argument(
        "--workers",
        type=arguments.positive_int,
        default=None,
        metavar="N",
        help="parallel processes, or Ray CPUs of a local Ray (default: all cores)",
    )
    group.add_argument(
        "--backend",
        choices=BACKENDS,
        default="process",
        help="local processes or Ray tasks (default: process)",
    )
    group.add_argument(
        "--address",
        default=None,
        help="address of a Ray cluster to join, e.g. auto (with --backend ray; default: start a local Ray)",
    )


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="hmdp-benchmark",
        description="Benchmark decision makers on hmdp-lane-change-v0: every agent on every scenario suite.",
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    for group in (_what_to_run, _episodes, _output, _execution):
        group(parser)
    return parser


# --------------------------------------------------------------------------- checks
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


def _check_agents(parser: argparse.ArgumentParser, args: argparse.Namespace) -> list[str]:
    agents = list(dict.fromkeys(args.agents if args.agents is not None else AGENT_NAMES))
    for name in agents:
        if name not in AGENT_NAMES:
            parser.error(f"--agents: unknown agent {name!r}; expected any of {list(AGENT_NAMES)}")
    return agents


def _check_suites(parser: argparse.ArgumentParser, args: argparse.Namespace) -> tuple[dict, dict]:
    """The suites and their settings, and the scenario files by stem."""
    suites: dict[str, list[str]] = {}
    files: dict[str, str] = {}
    for item in dict.fromkeys(args.suite):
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
        _choose_settings(parser, args.settings, suites)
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
                f"--settings: unknown setting {name!r} for suites {[s for s in suites if s in SETTING_SUITES]}; expected any of {list(selectable)}"
            )
    for suite in SETTING_SUITES:
        if suite in suites:
            chosen = [name for name in dict.fromkeys(names) if selectable[name] == suite]
            if chosen:
                suites[suite] = chosen
            else:
                del suites[suite]


def _check_execution(parser: argparse.ArgumentParser, args: argparse.Namespace) -> None:
    if args.address is not None and args.backend != "ray":
        parser.error("--address: only with --backend ray")
    if args.backend == "ray" and importlib.util.find_spec("ray") is None:
        parser.error("--backend: ray is not installed; pip install 'hmdp-gym[distributed]'")
    if args.timeline_episode is not None and args.timeline_episode.count("/") < 2:  # a setting may hold "/"
        parser.error(f"--timeline-episode: expected SUITE/SETTING/INDEX, got {args.timeline_episode!r}")


def _check_out(parser: argparse.ArgumentParser, args: argparse.Namespace) -> Path:
    out = arguments.writable_directory(parser, "--out", Path(args.out))
    episodes_file = out / EPISODES_FILE
    if args.resume and args.overwrite:
        parser.error("--resume: not together with --overwrite")
    if episodes_file.exists() and episodes_file.stat().st_size > 0 and not (args.resume or args.overwrite):
        parser.error(
            f"--out: {str(out)!r} holds a previous run's {EPISODES_FILE}; pass --resume to continue it or --overwrite to start again"
        )
    if args.resume and (out / RUN_FILE).exists():
        try:
            previous = json.loads((out / RUN_FILE).read_text())["arguments"]
        except (json.JSONDecodeError, KeyError, TypeError):
            previous = None
        for key in RESUME_KEYS if previous is not None else ():
            before, now = previous.get(key), getattr(args, key)
            if key == "model":
                before, now = sorted(before or []), sorted(now or [])
            if before != now:
                option = "--" + key.replace("_", "-")
                parser.error(f"--resume: the run in {str(out)!r} used {option} {before!r}, not {now!r}")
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


def _probe_agents(parser, args, agents: list[str], models: dict) -> list[tuple[str, str]]:
    """Build every agent once; one that cannot be built fails the run if it was asked for by name,
    and is skipped with a note otherwise. Returns the skipped ones with the reason."""
    skipped = []
    probe = gym.make(hmdp_gym.ENV_ID, config={"low_level": args.low_level})
    for name in list(agents):
        try:
            make_agent(name, probe, **({"model_path": models[name]} if name in models else {}))
        except (ValueError, ImportError, OSError) as error:
            if args.agents is not None or name in models:
                option = "--model" if name in models else "--agents"
                parser.error(f"{option}: {name}: {error}")
            agents.remove(name)
            skipped.append((name, str(error)))
    probe.close()
    if not agents:
        parser.error("--agents: no agent could be built: " + "; ".join(f"{n}: {e}" for n, e in skipped))
    return skipped


def validate(parser: argparse.ArgumentParser, args: argparse.Namespace) -> Setup:
    """Check every argument before any episode runs; ``parser.error`` (exit 2) names the bad one."""
    agents = _check_agents(parser, args)
    suites, files = _check_suites(parser, args)
    _check_execution(parser, args)
    out = _check_out(parser, args)
    models = _check_models(parser, args, agents)
    skipped = _probe_agents(parser, args, agents, models)
    workers = args.workers if args.workers is not None else arguments.default_workers()
    return Setup(
        agents=agents, suites=suites, files=files, out=out, workers=workers, skipped=skipped, models=models
    )


# --------------------------------------------------------------------------- the run
def _meta(args: argparse.Namespace, setup: Setup, argv: Sequence[str] | None, planned: int) -> dict:
    """``run.json``: what ran, with what, from which commit."""
    command = "hmdp-benchmark " + " ".join(_quote(a) for a in (sys.argv[1:] if argv is None else argv))
    commit, dirty = provenance.git_state()
    return {
        "version": hmdp_gym.__version__,
        "git_commit": commit,
        "git_dirty": dirty,
        "command": command.strip(),
        "arguments": {
            "agents": setup.agents,
            "suite": args.suite,
            "settings": args.settings,
            "episodes": args.episodes,
            "seed": args.seed,
            "low_level": args.low_level,
            "after_goal": args.after_goal,
            "model": args.model,
        },
        "suites": setup.suites,
        "scenario_files": setup.files,
        "models": setup.models,
        "episode_seed_rule": EPISODE_SEED_RULE,
        "skipped_agents": dict(setup.skipped),
        "env_config": provenance.env_config_snapshot(args.low_level, args.after_goal),
        "episodes_planned": planned,
    }


def _execute(args, tasks, remaining, done, episodes_file: Path, workers: int) -> int:
    """Run the remaining tasks, each record appended as it finishes; 0, or the exit status."""
    from tqdm import tqdm

    planned = {task.key for task in tasks}
    progress = tqdm(
        total=len(tasks),
        initial=len(done & planned),
        unit="ep",
        disable=args.no_progress,
        dynamic_ncols=True,
        file=sys.stderr,
    )
    with open(episodes_file, "a") as handle:
        writer = EpisodeWriter(handle, done)

        def on_result(record: dict) -> None:
            if writer.write(record):
                progress.update(1)

        try:
            if args.backend == "ray":
                run_ray(remaining, workers, args.address, on_result)
            else:
                run_process(remaining, workers, on_result)
        except KeyboardInterrupt:
            progress.close()
            print(
                f"\ninterrupted: {len(done & planned)} of {len(tasks)} episodes in {episodes_file}; rerun with --resume",
                file=sys.stderr,
            )
            return 130
        except EpisodeError as error:
            progress.close()
            traceback.print_exception(error)
            print(
                f"\nerror: {error}\n{len(done & planned)} of {len(tasks)} episodes are in {episodes_file}; "
                "fix the cause and rerun with --resume",
                file=sys.stderr,
            )
            return 1
    progress.close()
    return 0


def _report(args, setup: Setup, tasks, meta: dict) -> list[dict]:
    """Summaries, plots and videos from ``episodes.jsonl``; returns the per agent x suite rows."""
    out, planned = setup.out, {task.key for task in tasks}
    records = [r for r in read_episodes(out / EPISODES_FILE) if r["key"] in planned]
    records = list({r["key"]: r for r in reversed(records)}.values())  # first occurrence wins
    rows = summarise(records)
    setting_rows = summarise(records, by=("agent", "suite", "setting"))
    write_csv(out / "summary.csv", rows)
    write_csv(out / "summary_by_setting.csv", setting_rows)
    write_markdown(out / "summary.md", rows, setting_rows, meta, records)
    if not args.no_plots:
        make_plots(out, records, setting_rows, args.timeline_episode)
    if args.video:
        write_videos(out, records, tasks, setup.agents, args.video)
    return rows


def main(argv: Sequence[str] | None = None) -> int:
    """Run the benchmark; see ``--help``. Returns the exit status (argument errors exit 2)."""
    parser = build_parser()
    args = parser.parse_args(argv)
    setup = validate(parser, args)
    for name, reason in setup.skipped:
        print(f"note: skipping agent {name}: {reason}", file=sys.stderr)
    tasks = plan_tasks(
        setup.agents,
        setup.suites,
        args.episodes,
        args.seed,
        args.low_level,
        setup.files,
        args.after_goal,
        setup.models,
    )
    episodes_file = setup.out / EPISODES_FILE
    if args.overwrite:
        episodes_file.unlink(missing_ok=True)
    try:
        existing = read_episodes(episodes_file, repair=True) if args.resume else []
    except EpisodesFileError as error:
        parser.error(f"--resume: {error}")
    done = {record["key"] for record in existing}
    remaining = [task for task in tasks if task.key not in done]
    meta = _meta(args, setup, argv, len(tasks))
    (setup.out / RUN_FILE).write_text(json.dumps(meta, indent=2) + "\n")
    workers = max(1, min(setup.workers, len(remaining))) if remaining else 1
    print(
        f"hmdp-benchmark: {len(tasks)} episodes ({len(done & {t.key for t in tasks})} already done, {len(remaining)} to run) "
        f"of {_plural(len(setup.agents), 'agent')} on {_plural(sum(len(s) for s in setup.suites.values()), 'setting')}; "
        f"{workers} {'Ray task slots' if args.backend == 'ray' else 'worker processes' if workers > 1 else 'process'}",
        file=sys.stderr,
    )
    start = time.perf_counter()
    status = _execute(args, tasks, remaining, done, episodes_file, workers)
    if status:
        return status
    wall = time.perf_counter() - start
    rows = _report(args, setup, tasks, meta)
    meta.update(wall_time_s=wall, workers=workers, backend=args.backend)
    (setup.out / RUN_FILE).write_text(json.dumps(meta, indent=2) + "\n")
    print(markdown_table(rows))
    print(
        f"\n{len(remaining)} episodes run in {wall:.1f} s wall time ({workers} {'workers' if workers > 1 else 'worker'}, backend {args.backend}); results in {setup.out}/",
        file=sys.stderr,
    )
    return 0


def _plural(n: int, word: str) -> str:
    return f"{n} {word}{'s' * (n != 1)}"


def _quote(text: str) -> str:
    return text if text and all(c.isalnum() or c in "-_./=:" for c in text) else json.dumps(text)


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
