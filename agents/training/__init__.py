"""Training the RL baselines (``hmdp-train``): hyperparameters, callbacks, checkpoints, the CLI.

Kept apart from the agents (as rl-agents keeps its ``trainer/``): nothing in :mod:`agents.rl`
imports this package.
"""
