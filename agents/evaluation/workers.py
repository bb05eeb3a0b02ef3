"""The benchmark's processes: this one and its helper processes, started before they are needed.

:class:`Workers` with N processes starts N - 1 helpers at once, while the benchmark process checks
the agents (the helpers' start-up, a fresh interpreter with the heavy imports and a short warm-up
episode that loads the compiled kernels, is seconds that would otherwise come before any
episode). Then it shares out the episodes (:meth:`Workers.run`) and the plots and videos
(:meth:`Workers.map`), the benchmark process taking its part from the same queue, so every
process is busy from the start to the end of each phase. Helpers run one BLAS/torch thread
each; results do not depend on N, since every episode's seed comes from its task.
"""

from __future__ import annotations

import os
import threading
import warnings
from collections.abc import Callable, Iterable, Iterator, Sequence
from queue import SimpleQueue
from typing import Any

from agents.evaluation.runner import THREAD_VARIABLES, run_task
from agents.evaluation.tasks import EpisodeTask

PRELOAD = (
    "agents.evaluation.runner",
    "hmdp_gym.lane_change_env",
    "agents.planning.hmdp_mpc",
    "agents.planning.rule_based",
)
"""Modules the fork server imports once for all helpers (numpy, gymnasium, highway-env, OSQP, ...)."""
IN_FLIGHT = 2
"""Tasks queued per helper, so that it never waits for the next one."""


def _context(multiprocessing):
    """A fresh-interpreter start method: forkserver with the heavy imports preloaded (Linux), else spawn.

    Never plain fork: the benchmark process may hold threads (tqdm, torch) that fork would copy.
    """
    if "forkserver" in multiprocessing.get_all_start_methods():
        context = multiprocessing.get_context("forkserver")
        context.set_forkserver_preload(list(PRELOAD))
        return context
    return multiprocessing.get_context("spawn")  # pragma: no cover - not Linux


def _helper_init() -> None:
    """Set up a helper: quiet warnings, and exit once the benchmark process is gone.

    The benchmark process is ``multiprocessing.parent_process()`` (also under forkserver, where
    the OS parent is the fork server, which lives on while its children do).
    """
    import multiprocessing.connection

    warnings.filterwarnings("ignore")
    parent = multiprocessing.parent_process()
    if parent is None:  # pragma: no cover - not started by multiprocessing
        return

    def watch() -> None:  # a killed benchmark would otherwise leave its helpers blocked for ever
        multiprocessing.connection.wait([parent.sentinel])
        os._exit(1)

    threading.Thread(target=watch, name="parent-watchdog", daemon=True).start()


def warm_up() -> None:
    """What a helper's first episode and first plot would load: the env's and the MPC's compiled
    kernels, the planners, matplotlib (a short episode that is thrown away)."""
    import gymnasium as gym
    import matplotlib

    import hmdp_gym
    from agents import REGISTRY, make_agent

    env = gym.make(hmdp_gym.ENV_ID)
    obs, info = env.reset(seed=0)
    for name, spec in REGISTRY.items():
        if not spec.needs_model:
            agent = make_agent(name, env)
            agent.reset(seed=0)
            agent.act(obs, info)
    env.step(0)
    env.close()
    matplotlib.use("Agg")
    import matplotlib.pyplot  # noqa: F401


class Workers:
    """N processes: this one and N - 1 helpers (a ProcessPoolExecutor), started on construction.

    :param processes: N; with 1 everything runs in this process
    """

    def __init__(self, processes: int) -> None:
        self.processes = max(processes, 1)
        self.executor = None
        self._lock = threading.Lock()
        if self.processes > 1:
            import multiprocessing
            from concurrent.futures import ProcessPoolExecutor

            saved = {name: os.environ.get(name) for name in THREAD_VARIABLES}
            os.environ.update(THREAD_VARIABLES)  # the fork server starts now, with these
            try:
                self.executor = ProcessPoolExecutor(
                    self.processes - 1, mp_context=_context(multiprocessing), initializer=_helper_init
                )
                for _ in range(self.processes - 1):
                    self.executor.submit(warm_up)
            finally:
                for name, value in saved.items():
                    if value is None:
                        os.environ.pop(name, None)
                    else:
                        os.environ[name] = value

    def run(self, tasks: Sequence[EpisodeTask], on_result: Callable[[dict], None]) -> None:
        """Play every task's episode; each record to ``on_result`` (in this thread) as it comes."""
        for result in self._share(run_task, tasks):
            on_result(result)

    def map(self, function: Callable[[Any], Any], items: Iterable[Any]) -> list[Any]:
        """``[function(item) for item in items]``, shared out over the processes (in item order)."""
        items = list(items)
        results: dict[int, Any] = {}
        for index, result in self._share(_indexed, [(function, k, item) for k, item in enumerate(items)]):
            results[index] = result
        return [results[k] for k in range(len(items))]

    def _share(self, function: Callable[[Any], Any], items: Sequence[Any]) -> Iterator[Any]:
        """``function`` of every item, in the order they finish: the helpers take items as they
        finish one (a callback submits the next), this process takes the others in turn."""
        queue = iter(items)
        if self.executor is None:
            yield from map(function, queue)
            return
        done: SimpleQueue = SimpleQueue()
        submitted = [0]

        def finished(future) -> None:  # in the executor's thread
            done.put(future)
            submit_next()

        def submit_next() -> None:
            with self._lock:  # counted as it is taken: this thread waits for every one submitted
                item = None if self.executor is None else next(queue, None)
                submitted[0] += item is not None
                if item is not None:
                    self.executor.submit(function, item).add_done_callback(finished)

        for _ in range(IN_FLIGHT * (self.processes - 1)):
            submit_next()
        received = 0
        while True:
            with self._lock:
                item = next(queue, None)
            if item is None:
                break
            while not done.empty():
                received += 1
                yield done.get().result()
            yield function(item)
        while received < submitted[0]:
            received += 1
            yield done.get().result()

    def stop(self) -> None:
        """Stop at once (an error or an interrupt): queued work is dropped, helpers are ended."""
        with self._lock:
            executor, self.executor = self.executor, None
        if executor is not None:
            processes = list((getattr(executor, "_processes", None) or {}).values())  # no public handle
            executor.shutdown(wait=False, cancel_futures=True)
            for process in processes:
                process.terminate()

    def close(self) -> None:
        """End the helpers once every result is in (one still warming up is not waited for)."""
        self.stop()


def _indexed(job: tuple[Callable[[Any], Any], int, Any]) -> tuple[int, Any]:
    function, index, item = job
    return index, function(item)
