"""Evaluation: the one episode loop, statistics, the benchmark runner and its report (``hmdp-benchmark``)."""
