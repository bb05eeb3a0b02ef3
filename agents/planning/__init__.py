"""Planners over the HMDP's modes: HMDP-MPC (the paper's Algorithm 1) and the rule-based agent.

:mod:`~agents.planning.abstract_model` holds the abstract models both predict with;
:mod:`~agents.planning.rule_based` is the paper's comparison and, batched, the planner's
baseline policy π̄.
"""
