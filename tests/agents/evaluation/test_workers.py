"""The benchmark's processes (agents.evaluation.workers): work shared out, results in order, errors through."""

from __future__ import annotations

import math
import os
import time

import pytest

from agents.evaluation.workers import Workers


def _square_root(x: float) -> float:
    return math.sqrt(x)  # a negative x raises ValueError, in whichever process runs it


def _pid_after(seconds: float) -> int:
    time.sleep(seconds)
    return os.getpid()


@pytest.mark.slow
def test_work_is_shared_out_in_order_and_an_error_in_a_helper_comes_through():
    pool = Workers(2)
    try:
        pids = pool.map(_pid_after, [0.05] * 200)  # 10 s of work: the helper is up after a few
        assert len(set(pids)) == 2 and os.getpid() in pids
        assert pool.map(_square_root, [float(k * k) for k in range(200)]) == [float(k) for k in range(200)]
        with pytest.raises(ValueError):
            pool.map(_square_root, [1.0] * 50 + [-1.0] * 50)
    finally:
        pool.stop()


def test_one_process_runs_everything_here():
    pool = Workers(1)
    assert pool.map(_square_root, [4.0, 9.0]) == [2.0, 3.0] and pool.executor is None
    pool.close()
