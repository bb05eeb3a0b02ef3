"""Train an RL baseline (same as ``hmdp-train``); see ``--help``."""

from agents.training.cli import main

if __name__ == "__main__":
    raise SystemExit(main())
