"""``hmdp-train``: train one DQN, PPO or MaskablePPO baseline, resume it, export it.

Every argument is checked before any work starts, and an error names the argument. An ``--out``
that already holds a run is refused unless ``--resume`` or ``--overwrite`` is given.
"""

from __future__ import annotations

import argparse
import copy
import json
import os
import warnings
from pathlib import Path

import gymnasium as gym

import hmdp_gym
from agents.evaluation.arguments import check_names
from agents.evaluation.catalogue import training_catalogue
from agents.rl.loading import ALGOS
from agents.training.files import list_checkpoints
from agents.training.hyperparams import RUN_DEFAULTS, VEC_ENVS, hyperparams
from hmdp_gym.settings import LOW_LEVELS

RESUMABLE = (
    "algo",
    "seed",
    "n_envs",
    "scenario",
    "traffic_settings",
    "low_level",
    "env_config",
    "eval_episodes",
    "shield",
)
"""Settings a resumed run keeps: an argument that contradicts them is an error."""
ENV_ARGUMENTS = ("scenario", "traffic_settings", "low_level")
"""Env config keys that have their own argument."""


# --------------------------------------------------------------------------- the parser
def _run_arguments(parser: argparse.ArgumentParser) -> None:
    group = parser.add_argument_group("the run")
    group.add_argument(
        "--algo", choices=ALGOS, help="algorithm (required unless --resume reads it from DIR/config.json)"
    )
    group.add_argument(
        "--timesteps", type=int, default=None, help=f"total env steps (default {RUN_DEFAULTS['timesteps']})"
    )
    group.add_argument(
        "--seed",
        type=int,
        default=None,
        help=f"run seed: torch, numpy, training envs (default {RUN_DEFAULTS['seed']})",
    )
    group.add_argument(
        "--n-envs", type=int, default=None, help="parallel training envs; > 1 uses SubprocVecEnv (default 1)"
    )
    group.add_argument(
        "--hp",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a hyperparameter (VALUE is JSON); repeatable; net_arch=[64,64] sets the policy network",
    )
    group.add_argument("--threads", type=int, default=1, help="torch threads")
    group.add_argument(
        "--shield",
        action="store_true",
        default=None,
        help="maskable-ppo only: train behind the shield (agents.rl.shield), the maskable-ppo-shielded agent's model",
    )
    group.add_argument(
        "--vec-env",
        choices=VEC_ENVS,
        default="auto",
        help="envs in a process each (subproc) or in the learner's process (dummy); auto: a process each "
        "when there is a core for each and one for the learner (default: auto; the weights are the same)",
    )


def _env_arguments(parser: argparse.ArgumentParser) -> None:
    group = parser.add_argument_group("the env")
    group.add_argument(
        "--scenario",
        default=None,
        help='"random", "paper", "nominal", "adversarial" or a scenario JSON file (default "random")',
    )
    group.add_argument(
        "--traffic-settings",
        nargs="+",
        default=None,
        metavar="NAME",
        help="random traffic settings <density>-<surge>-<obstacle>: density sparse|medium|dense, surge "
        "calm|moderate|sudden, obstacle stopped|slow, e.g. dense-sudden-stopped, and on three and four lanes "
        "e.g. 3lane-dense-mobil-stopped (default: all 26; hmdp-benchmark --list describes each)",
    )
    group.add_argument(
        "--low-level", choices=LOW_LEVELS, default=None, help='the env\'s low level (default "mpc")'
    )
    group.add_argument(
        "--env-config",
        default=None,
        help="JSON dict of further env config keys, e.g. '{\"vehicles_count\": 8}'",
    )


def _output_arguments(parser: argparse.ArgumentParser) -> None:
    group = parser.add_argument_group("output and validation")
    group.add_argument("--out", type=Path, default=None, help="run directory (required)")
    group.add_argument(
        "--resume", action="store_true", help="continue the run in --out from its latest checkpoint"
    )
    group.add_argument("--overwrite", action="store_true", help="delete an existing run in --out first")
    group.add_argument(
        "--eval-freq",
        type=int,
        default=None,
        help=f"timesteps between validations, 0 disables (default {RUN_DEFAULTS['eval_freq']})",
    )
    group.add_argument(
        "--eval-episodes",
        type=int,
        default=None,
        help=f"validation episodes (default {RUN_DEFAULTS['eval_episodes']})",
    )
    group.add_argument(
        "--checkpoint-freq",
        type=int,
        default=None,
        help=f"timesteps between checkpoints (default {RUN_DEFAULTS['checkpoint_freq']})",
    )
    group.add_argument(
        "--keep-checkpoints",
        type=int,
        default=None,
        help=f"checkpoints kept (default {RUN_DEFAULTS['keep_checkpoints']})",
    )
    group.add_argument(
        "--export",
        type=Path,
        default=None,
        help="after training, write a compact copy of the best model here (+ .json config and .png curve)",
    )
    group.add_argument(
        "--no-progress", action="store_true", help="no progress bar (e.g. when logging to a file)"
    )


def _information(parser: argparse.ArgumentParser) -> None:
    group = parser.add_argument_group("information")
    group.add_argument(
        "--list", action="store_true", help="list the algorithms, scenarios and traffic settings, then exit"
    )
    group.add_argument("--version", action="version", version=f"%(prog)s {hmdp_gym.__version__}")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="hmdp-train",
        description="Train a DQN, PPO or MaskablePPO baseline on hmdp-lane-change-v0 (stable-baselines3).",
    )
    for group in (_run_arguments, _env_arguments, _output_arguments, _information):
        group(parser)
    return parser


# --------------------------------------------------------------------------- checks
def _given(parser: argparse.ArgumentParser, args: argparse.Namespace) -> dict:
    """Arguments given on the command line, parsed (None means not given)."""
    keys = (
        "algo",
        "timesteps",
        "seed",
        "n_envs",
        "scenario",
        "low_level",
        "eval_freq",
        "eval_episodes",
        "shield",
    )
    given = {key: getattr(args, key) for key in (*keys, "checkpoint_freq", "keep_checkpoints")}
    given = {key: value for key, value in given.items() if value is not None}
    if args.traffic_settings is not None:
        given["traffic_settings"] = check_names(parser, "--traffic-settings", args.traffic_settings)
    if args.env_config is not None:
        try:
            value = json.loads(args.env_config)
        except json.JSONDecodeError as error:
            parser.error(f"--env-config: not valid JSON ({error})")
        if not isinstance(value, dict):
            parser.error(f"--env-config: expected a JSON object, got {value!r}")
        given["env_config"] = value
    return given


def _hyperparams(parser: argparse.ArgumentParser, algo: str, overrides: list[str]) -> dict:
    try:
        return hyperparams(algo, overrides)
    except ValueError as error:
        parser.error(f"--hp: {error}")


def _resumed_run(parser: argparse.ArgumentParser, args: argparse.Namespace) -> dict:
    """The settings of the run in ``--out``, with the arguments a resumed run may change."""
    out, config_path = args.out, args.out / "config.json"
    if not config_path.is_file():
        parser.error(f"--resume: {config_path} not found; is {out} a training run directory?")
    try:
        saved = json.loads(config_path.read_text())
    except json.JSONDecodeError as error:
        parser.error(f"--resume: {config_path} is not valid JSON ({error})")
    run = dict(saved["run"])
    given = _given(parser, args)
    for key in RESUMABLE:
        if key in given and given[key] != run.get(key):
            parser.error(
                f"--{key.replace('_', '-')}: the run in {out} used {run.get(key)!r}, got {given[key]!r}"
            )
    if args.hp and _hyperparams(parser, run["algo"], args.hp) != saved["hyperparams"]:
        parser.error(
            f"--hp: differs from the hyperparameters of the run in {out}; a resumed run keeps its own"
        )
    for key in ("timesteps", "eval_freq", "checkpoint_freq", "keep_checkpoints"):
        if key in given:
            run[key] = given[key]
    run["hyperparams"] = saved["hyperparams"]
    if not list_checkpoints(out / "checkpoints"):
        parser.error(f"--resume: no checkpoint in {out / 'checkpoints'} to resume from")
    return run


def _new_run(parser: argparse.ArgumentParser, args: argparse.Namespace) -> dict:
    out = args.out
    if args.algo is None:
        parser.error("--algo: required (one of dqn, ppo, maskable-ppo)")
    if out.exists() and not out.is_dir():
        parser.error(f"--out: {out} exists and is not a directory")
    if (
        out.is_dir()
        and ((out / "config.json").exists() or (out / "checkpoints").exists())
        and not args.overwrite
    ):
        parser.error(
            f"--out: {out} already holds a training run; pass --resume to continue it or --overwrite"
        )
    run = {**RUN_DEFAULTS, **_given(parser, args)}
    run["env_config"] = run.get("env_config") or {}
    run["hyperparams"] = _hyperparams(parser, args.algo, args.hp)
    return run


def _check_numbers(run: dict, parser: argparse.ArgumentParser) -> None:
    for key, low in (
        ("timesteps", 1),
        ("n_envs", 1),
        ("eval_episodes", 1),
        ("checkpoint_freq", 1),
        ("eval_freq", 0),
        ("seed", 0),
        ("keep_checkpoints", 1),
    ):
        if not isinstance(run[key], int) or run[key] < low:
            parser.error(f"--{key.replace('_', '-')}: expected an integer >= {low}, got {run[key]!r}")
    if run["shield"] and run["algo"] != "maskable-ppo":
        parser.error(f"--shield: needs --algo maskable-ppo (the shield is an action mask), got {run['algo']}")
    cpus = os.cpu_count() or 1
    if run["n_envs"] > 8 * cpus:
        parser.error(f"--n-envs: {run['n_envs']} processes on {cpus} cores is surely a mistake")


def _env_overrides(run: dict, parser: argparse.ArgumentParser) -> dict:
    """The env config the run passes to ``gym.make``; made once here, so a bad value fails now."""
    overrides = dict(run["env_config"])
    for key in ENV_ARGUMENTS:
        if key in overrides and run.get(key) not in (None, RUN_DEFAULTS[key]):
            parser.error(f"--env-config: {key!r} is also given as --{key.replace('_', '-')}")
    scenario = run["scenario"]
    if isinstance(scenario, str) and scenario.endswith(".json"):
        scenario = str(Path(scenario).resolve())
    overrides.setdefault("scenario", scenario)
    overrides.setdefault("traffic_settings", run["traffic_settings"])
    overrides.setdefault("low_level", run["low_level"])
    try:
        env = gym.make(hmdp_gym.ENV_ID, config=copy.deepcopy(overrides))
        env.reset(seed=0)
        env.close()
    except ValueError as error:
        text = str(error)
        for key in ENV_ARGUMENTS:
            if text.startswith((f"config.{key}", key)) and key not in run["env_config"]:
                parser.error(f"--{key.replace('_', '-')}: {text}")
        parser.error(f"--env-config: {text}")
    return overrides


def _check_export(parser: argparse.ArgumentParser, export: Path) -> None:
    """``--export``: a ``.zip`` path whose folder is, or can be made, a writable directory."""
    if export.suffix != ".zip":
        parser.error(f"--export: expected a path ending in .zip, got {export}")
    folder = export.resolve().parent
    existing = next(p for p in (folder, *folder.parents) if p.exists())
    if not existing.is_dir():
        parser.error(f"--export: {existing} is a file, so {export} cannot be written")
    if not os.access(existing, os.W_OK | os.X_OK):
        parser.error(f"--export: cannot write into {existing}")


def resolve_run(args: argparse.Namespace, parser: argparse.ArgumentParser) -> dict:
    """Check every argument and return the run's settings; nothing is trained or written yet.

    With ``--resume`` the settings come from ``DIR/config.json``; an argument that contradicts
    them is an error naming it (``--timesteps`` may raise the target).
    """
    if args.resume and args.overwrite:
        parser.error("--resume: cannot be combined with --overwrite")
    run = _resumed_run(parser, args) if args.resume else _new_run(parser, args)
    _check_numbers(run, parser)
    run["env_overrides"] = _env_overrides(run, parser)
    return run


def main(argv: list[str] | None = None) -> int:
    """``hmdp-train``: parse, validate, train (or resume), optionally export."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.list:
        print(training_catalogue())
        return 0
    if args.out is None:
        parser.error("--out: required (the run directory)")
    if args.threads < 1:
        parser.error(f"--threads: expected an integer >= 1, got {args.threads}")
    if args.export is not None:
        _check_export(parser, args.export)
    run = resolve_run(args, parser)
    from agents.training.trainer import export_run, train

    warnings.filterwarnings("ignore", message="rich is experimental")  # tqdm's note on SB3's progress bar
    train(
        run,
        args.out,
        resume=args.resume,
        progress_bar=not args.no_progress,
        threads=args.threads,
        vec_env=args.vec_env,
    )
    if args.export is not None:
        export_run(args.out, args.export, run["algo"])
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
