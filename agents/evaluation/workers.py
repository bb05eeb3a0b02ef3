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

import functools
import os
import sys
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
IN_FLIGHT = 1
"""Items queued per helper: the next is submitted the moment it finishes one, and at the end of a
phase this process waits for at most one item per helper."""


def _context(multiprocessing):
    """A fresh-interpreter start method: forkserver with the heavy imports preloaded (Linux), else spawn.

    Never plain fork: the benchmark process may hold threads (tqdm, torch) that fork would copy.
    """
    if "forkserver" in multiprocessing.get_all_start_methods():
        context = multiprocessing.get_context("forkserver")
        context.set_forkserver_preload(list(PRELOAD))
        return context
    return multiprocessing.get_context("spawn")  # pragma: no cover - not Linux


def _helper_init(path: Sequence[str] = ()) -> None:
    """Set up a helper: the benchmark process's module path (where agents from outside the
    package are imported from), quiet warnings, and exit once the benchmark process is gone.

    The benchmark process is ``multiprocessing.parent_process()`` (also under forkserver, where
    the OS parent is the fork server, which lives on while its children do, with the path it
    started with).
    """
    import multiprocessing.connection

    sys.path.extend(entry for entry in path if entry not in sys.path)  # after the helper's own entries
    warnings.filterwarnings("ignore")
    parent = multiprocessing.parent_process()
    if parent is None:  # pragma: no cover - not started by multiprocessing
        return

    def watch() -> None:  # a killed benchmark would otherwise leave its helpers blocked for ever
        multiprocessing.connection.wait([parent.sentinel])
        os._exit(1)

    threading.Thread(target=watch, name="parent-watchdog", daemon=True).start()


def warm_up(agents: Sequence[str] = (), plots: bool = False) -> None:
    """What a helper's first episodes and plots would load: the env's and the MPC's compiled
    kernels, the planners among ``agents`` (their kernels; names or ``module:Class``), matplotlib
    if it is to draw ``plots``; a short episode that is thrown away."""
    import gymnasium as gym

    import hmdp_gym
    from agents import agent_spec, make_agent

    env = gym.make(hmdp_gym.ENV_ID)
    obs, info = env.reset(seed=0)
    for name in agents:
        if agent_spec(name).needs_model:
            continue
        try:
            agent = make_agent(name, env)
            agent.reset(seed=0)
            agent.act(obs, info)
        except Exception:  # e.g. an outside agent that needs --agent-kwargs: its episodes will say so
            continue
    env.step(0)
    env.close()
    if plots:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot  # noqa: F401


class Workers:
    """N processes: this one and N - 1 helpers (a ProcessPoolExecutor), started on construction
    in a thread (the fork server imports :data:`PRELOAD` before it forks the first helper:
    seconds this process spends probing the agents instead).

    :param processes: N; with 1 everything runs in this process
    :param agents, plots: what the helpers will run, for their warm-up (:func:`warm_up`): the
        names of shipped agents, the ``module:Class`` of others
    """

    def __init__(self, processes: int, agents: Sequence[str] = (), plots: bool = False) -> None:
        self.processes = max(processes, 1)
        self._warm_up = functools.partial(warm_up, tuple(agents), plots)
        self.executor = None
        self._lock = threading.Lock()
        self._warm: list = []  # the helpers' warm-up futures: a helper gets work once its is done
        self._stopped = False
        self._saved = {name: os.environ.get(name) for name in THREAD_VARIABLES}
        self._starter = None
        if self.processes > 1:
            os.environ.update(THREAD_VARIABLES)  # for the fork server and its helpers; stop() restores
            self._starter = threading.Thread(target=self._start, name="helpers-start", daemon=True)
            self._starter.start()

    def _start(self) -> None:
        import multiprocessing
        from concurrent.futures import ProcessPoolExecutor

        context = _context(multiprocessing)
        executor = ProcessPoolExecutor(
            self.processes - 1, mp_context=context, initializer=_helper_init, initargs=(list(sys.path),)
        )
        warm = [executor.submit(self._warm_up) for _ in range(self.processes - 1)]
        with self._lock:
            if not self._stopped:
                self.executor, self._warm = executor, warm
                return
        executor.shutdown(wait=False, cancel_futures=True)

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
        """``function`` of every item, in the order they finish: each helper, once warmed up, gets
        the next item as it finishes one (a callback submits it); this process takes the others."""
        queue = iter(items)
        if self.processes == 1:
            yield from map(function, queue)
            return
        done: SimpleQueue = SimpleQueue()
        counts = {"submitted": 0, "finished": 0}

        def finished(future) -> None:  # in the executor's thread
            done.put(future)
            with self._lock:
                counts["finished"] += 1
            top_up()

        def top_up() -> None:
            """Keep IN_FLIGHT items queued per helper that is ready (a helper still warming up
            would hold them while this process waits at the end)."""
            ready = sum(future.done() for future in self._warm)
            while True:
                with self._lock:  # counted as it is taken: this thread waits for every one submitted
                    if self.executor is None or counts["submitted"] - counts["finished"] >= IN_FLIGHT * ready:
                        return
                    item = next(queue, None)
                    if item is None:
                        return
                    counts["submitted"] += 1
                    future = self.executor.submit(function, item)
                future.add_done_callback(finished)

        received = 0
        while True:
            top_up()
            with self._lock:
                item = next(queue, None)
            if item is None:
                break
            while not done.empty():
                received += 1
                yield done.get().result()
            yield function(item)
        while received < counts["submitted"]:
            received += 1
            yield done.get().result()

    def stop(self) -> None:
        """Stop at once (an error or an interrupt): queued work is dropped, helpers are ended."""
        with self._lock:
            self._stopped = True
            executor, self.executor = self.executor, None
        if self._starter is not None:
            self._starter.join()  # still starting: it ends what it started itself
            self._starter = None
        if executor is not None:
            processes = list((getattr(executor, "_processes", None) or {}).values())  # no public handle
            executor.shutdown(wait=False, cancel_futures=True)
            for process in processes:
                process.terminate()
        for name, value in self._saved.items():
            if value is None:
                os.environ.pop(name, None)
            else:
                os.environ[name] = value

    def close(self) -> None:
        """End the helpers once every result is in (one still warming up is not waited for)."""
        self.stop()


def _indexed(job: tuple[Callable[[Any], Any], int, Any]) -> tuple[int, Any]:
    function, index, item = job
    return index, function(item)
