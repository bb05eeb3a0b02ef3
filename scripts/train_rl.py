"""Train an RL baseline on hmdp-lane-change-v0 (same as ``hmdp-train``); see ``--help``."""

from agents.training.run import main

if __name__ == "__main__":
    raise SystemExit(main())
