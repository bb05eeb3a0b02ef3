"""Success and collision rates of agents over the same seeded random episodes; see ``--help``."""

from agents.training.run import evaluate_main

if __name__ == "__main__":
    raise SystemExit(evaluate_main())
