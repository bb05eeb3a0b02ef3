"""Search an RL baseline's hyperparameters (same as ``hmdp-search``); see ``--help``."""

from agents.training.search_cli import main

if __name__ == "__main__":
    raise SystemExit(main())
