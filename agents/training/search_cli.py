"""``hmdp-search``: the Optuna hyperparameter search of one RL baseline (:mod:`agents.training.search`).

Rerunning the same command continues an interrupted search (its study is in ``OUT/study.db``).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from agents.training.search import SEARCH_SPACES, SearchBudget, run_search


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="hmdp-search",
        description="Optuna search (TPE sampler, median pruner) of an RL baseline's hyperparameters.",
    )
    parser.add_argument("--algo", required=True, choices=list(SEARCH_SPACES))
    parser.add_argument("--out", type=Path, required=True, help="search directory (study.db, trial_NNN/)")
    parser.add_argument("--trials", type=int, default=10, help="finished trials to reach (default 10)")
    parser.add_argument("--timesteps", type=int, default=30_000, help="env steps per trial (default 30000)")
    parser.add_argument(
        "--eval-freq", type=int, default=5_000, help="env steps between validations (default 5000)"
    )
    parser.add_argument("--eval-episodes", type=int, default=50, help="validation episodes (default 50)")
    parser.add_argument(
        "--startup-trials",
        type=int,
        default=4,
        help="random trials before TPE, and trials before the pruner prunes (default 4)",
    )
    parser.add_argument("--n-envs", type=int, default=1, help="training envs per trial (default 1)")
    parser.add_argument("--seed", type=int, default=0, help="sampler and run seed (default 0)")
    parser.add_argument("--threads", type=int, default=1, help="torch threads (default 1)")
    return parser


def main(argv: list[str] | None = None) -> int:
    """Check the arguments, run or continue the search, print the winner."""
    parser = build_parser()
    args = parser.parse_args(argv)
    for key, low in (
        ("trials", 1),
        ("timesteps", 1),
        ("eval_freq", 1),
        ("eval_episodes", 1),
        ("startup_trials", 0),
        ("n_envs", 1),
        ("seed", 0),
        ("threads", 1),
    ):
        if getattr(args, key) < low:
            parser.error(f"--{key.replace('_', '-')}: expected an integer >= {low}, got {getattr(args, key)}")
    if args.eval_freq > args.timesteps:
        parser.error(f"--eval-freq: {args.eval_freq} exceeds --timesteps {args.timesteps}: no validation")
    if args.out.exists() and not args.out.is_dir():
        parser.error(f"--out: {args.out} exists and is not a directory")
    budget = SearchBudget(
        args.trials, args.timesteps, args.eval_freq, args.eval_episodes, args.startup_trials, args.n_envs
    )
    result = run_search(args.algo, args.out, budget, seed=args.seed, threads=args.threads)
    print(f"Best trial of {args.algo}: {json.dumps(result['best'])}")
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
