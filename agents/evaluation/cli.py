"""``hmdp-benchmark``: every agent on every scenario suite, with tables, plots, videos and a report.

It runs ``--episodes`` episodes of every agent on every setting of every suite and writes, in
``--out``: ``episodes.jsonl`` (:mod:`agents.evaluation.store`), ``summary.csv`` / ``summary.md``
per agent x suite and ``summary_by_setting.csv`` (:mod:`agents.evaluation.report`), ``run.json``
(:mod:`agents.evaluation.run_record`), ``plots/*.png`` (:mod:`agents.evaluation.plots`), with
``--video K`` the K worst episodes of each agent (:mod:`agents.evaluation.videos`), and
``report.html`` (:mod:`agents.evaluation.report_html`); then it prints a compact summary and where
the files are (:mod:`agents.evaluation.terminal`). Arguments are checked first
(:mod:`agents.evaluation.validation`).

Resumable: ``--resume`` keeps the episodes already in ``episodes.jsonl`` and runs only the missing
ones; the summary covers every episode in the file (the rule: :mod:`agents.evaluation.run_record`).
Parallel: ``--workers N`` processes (default: all cores), or ``--backend ray`` on a Ray cluster
(``--address`` to join one; ``pip install 'hmdp-gym[distributed]'``).
"""

from __future__ import annotations

import argparse
import sys
import time
import traceback
from collections.abc import Sequence
from functools import partial
from pathlib import Path

import hmdp_gym
from agents import agent_names
from agents.evaluation import arguments, provenance
from agents.evaluation.catalogue import benchmark_catalogue
from agents.evaluation.plots import episode_id, make_plots
from agents.evaluation.report import write_csv, write_markdown
from agents.evaluation.report_html import write_report
from agents.evaluation.run_record import check_resume, finish_run, read_run, start_run, write_run
from agents.evaluation.runner import EpisodeError, run_ray
from agents.evaluation.statistics import summarise
from agents.evaluation.store import EPISODES_FILE, EpisodesFileError, EpisodeWriter, read_episodes
from agents.evaluation.tasks import AFTER_GOAL_DEFAULT, SUITES, plan_tasks, task_of_record
from agents.evaluation.terminal import print_summary
from agents.evaluation.validation import Setup, check_arguments, check_timeline_episode, probe_agents
from agents.evaluation.videos import write_videos
from agents.evaluation.workers import Workers
from hmdp_gym.scenarios import adversarial_kinds
from hmdp_gym.settings import AFTER_GOAL, LOW_LEVELS

BACKENDS = ("process", "ray")
DEFAULT_SUITES = ("random",)
DEFAULT_EPISODES = 3  # per agent x setting: the default command finishes in a few minutes
DEFAULT_OUT = "runs/benchmark"

EPILOG = """examples:
  hmdp-benchmark                                    all agents, every random setting, 3 episodes each
  hmdp-benchmark --agents hmdp-mpc rule-based --suite adversarial --episodes 20 --video 2
  hmdp-benchmark --suite random --settings dense-sudden-stopped dense-sudden-slow --episodes 100 --resume
  hmdp-benchmark --suite paper my_scenario.json --low-level ideal
  hmdp-benchmark --agents hmdp-mpc rule-based --suite real recording.xml   recorded traffic (CommonRoad)
  hmdp-benchmark --backend ray --address auto --episodes 500      on a running Ray cluster
  hmdp-benchmark --agents my_agents.gap_keeper:GapKeeper idm-mobil   your own agent beside the standard peer
  hmdp-benchmark --agents rule-based --suite real --crime --export-commonroad runs/xml   CommonRoad out, crime's measures
"""


# --------------------------------------------------------------------------- the parser
def _what_to_run(parser: argparse.ArgumentParser) -> None:
    group = parser.add_argument_group("what to run")
    group.add_argument(
        "--agents",
        nargs="+",
        default=None,
        metavar="NAME",
        help=f"agents, any of {', '.join(agent_names())}, or your own as package.module:Class "
        "(default: all; RL agents whose model is missing are then skipped with a note)",
    )
    group.add_argument(
        "--agent-kwargs",
        action="append",
        metavar="NAME=JSON",
        help="keyword arguments of an agent's constructor as a JSON object, e.g. hmdp-mpc='{\"horizon\": 3}' (repeatable)",
    )
    group.add_argument(
        "--suite",
        nargs="+",
        default=list(DEFAULT_SUITES),
        metavar="SUITE",
        help=f"suites: {', '.join(SUITES)} (recorded traffic), scenario JSON files or CommonRoad XML files "
        "(default: random; --list describes each)",
    )
    group.add_argument(
        "--settings",
        nargs="+",
        default=None,
        metavar="NAME",
        help="a subset of the settings of the chosen suites (default: all): random traffic settings "
        "<density>-<surge>-<obstacle> with density sparse|medium|dense, surge calm|moderate|sudden, obstacle "
        "stopped|slow (e.g. dense-sudden-stopped) and on more lanes <lanes>-<density>-<traffic>-<obstacle> "
        "(e.g. 3lane-dense-mobil-stopped, 4lane-medium-cutin-slow), adversarial kinds "
        f"{', '.join(adversarial_kinds())}; "
        "--list describes each",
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
    group.add_argument(
        "--crime",
        action="store_true",
        help="also compute commonroad-crime's criticality measures (time headway, required deceleration, "
        "PET, TET/TIT, TTC) on each episode exported to CommonRoad (pip install 'hmdp-gym[crime]')",
    )


def _output(parser: argparse.ArgumentParser) -> None:
    group = parser.add_argument_group("output")
    group.add_argument(
        "--out", default=DEFAULT_OUT, metavar="DIR", help=f"output directory (default: {DEFAULT_OUT})"
    )
    group.add_argument(
        "--resume",
        action="store_true",
        help="keep the episodes already in DIR and run only the missing ones; other agents, suites, "
        "settings or more episodes are added, --seed, --low-level, --after-goal and --model must stay",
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
    group.add_argument(
        "--export-commonroad",
        default=None,
        metavar="DIR",
        help="write every episode run as a CommonRoad scenario file into DIR (needs commonroad-io)",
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


def _information(parser: argparse.ArgumentParser) -> None:
    group = parser.add_argument_group("information")
    group.add_argument(
        "--list",
        action="store_true",
        help="list the agents, suites and settings with a line on each, then exit",
    )
    group.add_argument("--version", action="version", version=f"%(prog)s {hmdp_gym.__version__}")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="hmdp-benchmark",
        description="Benchmark decision makers on hmdp-lane-change-v0: every agent on every scenario suite.",
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    for group in (_what_to_run, _episodes, _output, _execution, _information):
        group(parser)
    return parser


# --------------------------------------------------------------------------- the run
def _execute(args, setup: Setup, tasks, remaining, done, workers: int, pool: Workers | None) -> int:
    """Run the remaining tasks, each record appended to ``episodes.jsonl`` as it finishes; 0, or
    the exit status."""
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
    episodes_file = setup.out / EPISODES_FILE
    with open(episodes_file, "a") as handle:
        writer = EpisodeWriter(handle, done)

        def on_result(record: dict) -> None:
            if writer.write(record):
                progress.update(1)

        try:
            if args.backend == "ray":
                run_ray(remaining, workers, args.address, on_result, setup.outside_targets())
            else:
                pool.run(remaining, on_result)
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


def _report(args, setup: Setup, run: dict, pool: Workers | None) -> tuple[list[dict], list[Path], list]:
    """Tables, plots, videos and report.html over every episode in ``episodes.jsonl`` (plots and
    videos shared out over the benchmark's processes).

    Returns the per agent x suite rows, the plots and the videos written.
    """
    out = setup.out
    records = list({r["key"]: r for r in reversed(read_episodes(out / EPISODES_FILE))}.values())  # first wins
    rows = summarise(records)
    setting_rows = summarise(records, by=("agent", "suite", "setting"))
    write_csv(out / "summary.csv", rows)
    write_csv(out / "summary_by_setting.csv", setting_rows)
    write_markdown(out / "summary.md", rows, setting_rows, run, records)
    plots = [] if args.no_plots else make_plots(out, records, rows, setting_rows, args.timeline_episode, pool)
    task_of = partial(
        task_of_record,
        files=run["scenario_files"],
        after_goal=args.after_goal,
        models=setup.models,
        agents=setup.options,
    )
    videos = write_videos(out, records, args.video, task_of, pool) if args.video else []
    write_report(out, rows, setting_rows, records, run, plots, videos, provenance.versions())
    return rows, plots, videos


def _plan(parser, args, setup: Setup):
    """The tasks of this invocation, the records already in the output (with ``--resume``) and the
    output's run record so far (None for a new output)."""
    tasks = plan_tasks(
        setup.agents,
        setup.suites,
        args.episodes,
        args.seed,
        args.low_level,
        setup.files,
        args.after_goal,
        setup.models,
        setup.options,
        args.crime,
        None if setup.export_dir is None else str(setup.export_dir),
    )
    episodes_file = setup.out / EPISODES_FILE
    if args.overwrite:
        episodes_file.unlink(missing_ok=True)
    previous = read_run(setup.out) if args.resume else None
    if previous is not None:
        check_resume(parser, previous, args, setup.files)
    try:
        existing = read_episodes(episodes_file, repair=True) if args.resume else []
    except EpisodesFileError as error:
        parser.error(f"--resume: {error}")
    known = {task.episode_id for task in tasks} | {episode_id(record) for record in existing}
    check_timeline_episode(parser, args.timeline_episode, known)
    return tasks, existing, previous


def main(argv: Sequence[str] | None = None) -> int:
    """Run the benchmark; see ``--help``. Returns the exit status (argument errors exit 2)."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.list:
        print(benchmark_catalogue())
        return 0
    setup = check_arguments(parser, args)
    # The worker processes start now and boot while the agents are probed.
    built = [setup.built_as(name) for name in setup.agents]
    pool = Workers(setup.workers, built, not args.no_plots) if args.backend == "process" else None
    try:
        status = _run(parser, args, argv, setup, pool)
    except BaseException:
        if pool is not None:
            pool.stop()
        raise
    if pool is not None:
        pool.close()
    return status


def _run(parser, args, argv, setup: Setup, pool: Workers | None) -> int:
    """The run after the quick argument checks: probe, plan, episodes, report."""
    probe_agents(parser, args, setup)
    for name, reason in setup.skipped:
        print(f"note: skipping agent {name}: {reason}", file=sys.stderr)
    tasks, existing, previous = _plan(parser, args, setup)
    done = {record["key"] for record in existing}
    remaining = [task for task in tasks if task.key not in done]
    run = start_run(previous, args, setup, argv, len(tasks))
    write_run(setup.out, run)
    workers = max(1, min(setup.workers, len(remaining))) if remaining else 1
    print(
        f"hmdp-benchmark: {len(tasks)} episodes ({len(tasks) - len(remaining)} already done, {len(remaining)} to run) "
        f"of {_plural(len(setup.agents), 'agent')} on {_plural(sum(len(s) for s in setup.suites.values()), 'setting')}; "
        f"{workers} {'Ray task slots' if args.backend == 'ray' else 'worker processes' if workers > 1 else 'process'}",
        file=sys.stderr,
    )
    start = time.perf_counter()
    status = _execute(args, setup, tasks, remaining, done, workers, pool)
    wall = time.perf_counter() - start
    ran = len(done & {task.key for task in remaining})
    facts = {"episodes_run": ran, "wall_time_s": round(wall, 3), "workers": workers, "backend": args.backend}
    finish_run(run, {0: "finished", 130: "interrupted"}.get(status, "failed"), **facts)
    write_run(setup.out, run)
    if status:
        return status
    rows, plots, videos = _report(args, setup, run, pool)
    print(
        f"\n{ran} episodes run in {wall:.1f} s wall time ({workers} {'workers' if workers > 1 else 'worker'}, "
        f"backend {args.backend}); the summary covers all {sum(r['episodes'] for r in rows)} episodes in {setup.out}/",
        file=sys.stderr,
    )
    print_summary(rows, setup.out, plots, [video.path for video in videos])
    return 0


def _plural(n: int, word: str) -> str:
    return f"{n} {word}{'s' * (n != 1)}"


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
