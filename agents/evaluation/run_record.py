"""``run.json``: what a benchmark output holds, and the rule for resuming it.

**The resume rule.** Every episode in ``episodes.jsonl`` was run with the same resume-invariant
arguments (:data:`RESUME_KEYS`: ``--seed``, ``--low-level``, ``--after-goal``, ``--model``,
``--agent-kwargs``, ``--crime`` and the file behind each scenario-file name); ``--resume`` with a different one is refused. Any
other argument may change on resume: other ``--agents``, ``--suite``, ``--settings`` or more
``--episodes`` add their missing episodes to the file, and the summary covers every episode in
the file. ``run.json`` records each invocation (command, commit, what it planned and ran).
"""

from __future__ import annotations

import argparse
import datetime
import json
import sys
from collections.abc import Sequence
from pathlib import Path

import hmdp_gym
from agents.evaluation import provenance
from agents.evaluation.store import RUN_FILE
from agents.evaluation.tasks import EPISODE_SEED_RULE, import_notes

RESUME_KEYS = ("seed", "low_level", "after_goal", "model", "agent_kwargs", "crime")
"""Arguments every episode of an output shares: a resumed run must repeat them."""
REPEATED_KEYS = ("model", "agent_kwargs")
"""Resume-invariant arguments given as repeated items: compared as sorted lists."""


def invariant_arguments(args: argparse.Namespace) -> dict:
    """The resume-invariant arguments of a command line (repeated items sorted; a flag not given
    is None, as in a record written before it existed)."""
    values = {key: getattr(args, key) for key in RESUME_KEYS}
    for key in REPEATED_KEYS:
        values[key] = sorted(values[key]) if values[key] else None
    values["crime"] = values["crime"] or None
    return values


def read_run(out: Path) -> dict | None:
    """The ``run.json`` in ``out``, or None if there is none or it is not a run record."""
    try:
        run = json.loads((out / RUN_FILE).read_text())
    except (OSError, json.JSONDecodeError):
        return None
    return run if isinstance(run, dict) and isinstance(run.get("arguments"), dict) else None


def check_resume(
    parser: argparse.ArgumentParser, previous: dict, args: argparse.Namespace, files: dict
) -> None:
    """``parser.error`` (exit 2) if ``args`` change an invariant of the run ``previous``."""
    now = invariant_arguments(args)
    for key in RESUME_KEYS:
        before = previous["arguments"].get(key)
        before = sorted(before) if key in REPEATED_KEYS and before else before
        if before != now[key]:
            option = "--" + key.replace("_", "-")
            parser.error(f"--resume: the run in {str(args.out)!r} used {option} {before!r}, not {now[key]!r}")
    for stem, path in files.items():
        used = previous.get("scenario_files", {}).get(stem)
        if used is not None and used != path:
            parser.error(f"--suite: the run in {str(args.out)!r} ran {stem!r} from {used}, not from {path}")


def _merged_suites(before: dict[str, list[str]], now: dict[str, list[str]]) -> dict[str, list[str]]:
    merged = {suite: list(settings) for suite, settings in before.items()}
    for suite, settings in now.items():
        merged[suite] = list(dict.fromkeys([*merged.get(suite, []), *settings]))
    return merged


def command_line(argv: Sequence[str] | None) -> str:
    """The command as typed (``hmdp-benchmark ...``), quoted where needed."""
    words = sys.argv[1:] if argv is None else argv
    return " ".join(["hmdp-benchmark", *(_quote(word) for word in words)])


def _quote(text: str) -> str:
    return text if text and all(c.isalnum() or c in "-_./=:" for c in text) else json.dumps(text)


def start_run(
    previous: dict | None, args: argparse.Namespace, setup, argv: Sequence[str] | None, planned: int
) -> dict:
    """The run record with this invocation appended (status ``running``), merged into ``previous``."""
    commit, dirty = provenance.git_state()
    invocation = {
        "command": command_line(argv),
        "started": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
        "version": hmdp_gym.__version__,
        "git_commit": commit,
        "git_dirty": dirty,
        "agents": setup.agents,
        "suite": args.suite,
        "settings": args.settings,
        "episodes": args.episodes,
        "skipped_agents": dict(setup.skipped),
        "episodes_planned": planned,
        "status": "running",
    }
    previous = previous or {}
    invocations = previous.get("invocations")
    if invocations is None and "command" in previous:  # a record from before invocations were kept
        invocations = [
            {key: previous[key] for key in ("command", "version", "git_commit") if key in previous}
        ]
    return {
        "version": hmdp_gym.__version__,
        "git_commit": commit,
        "git_dirty": dirty,
        "arguments": invariant_arguments(args),
        "suites": _merged_suites(previous.get("suites", {}), setup.suites),
        "scenario_files": {**previous.get("scenario_files", {}), **setup.files},
        "models": setup.models,
        "episode_seed_rule": EPISODE_SEED_RULE,
        "env_config": provenance.env_config_snapshot(args.low_level, args.after_goal),
        "import_notes": list(dict.fromkeys([*previous.get("import_notes", []), *import_notes()])),
        "invocations": [*(invocations or []), invocation],
    }


def finish_run(run: dict, status: str, **facts) -> None:
    """Close the last invocation: its ``status`` (finished, interrupted, failed) and ``facts``
    such as ``episodes_run``, ``wall_time_s``, ``workers``, ``backend``."""
    run["invocations"][-1].update(status=status, **facts)


def write_run(out: Path, run: dict) -> None:
    (out / RUN_FILE).write_text(json.dumps(run, indent=2) + "\n")
