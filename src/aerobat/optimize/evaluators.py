"""Evaluators: run a population of parameter vectors through a problem, behind one interface.

``evaluator.map(problem, xs) -> list[Evaluation]`` in the order of xs. Three kinds:

- :class:`SerialEvaluator`: in this process (tests, debugging);
- :class:`PoolEvaluator`: a local process pool on all cores (the default);
- :class:`RayEvaluator`: Ray tasks on a cluster (``ray`` is an optional extra).

Every evaluation is a pure function of (problem, x), so every evaluator gives the same numbers
and an optimiser with a fixed seed reaches the same result on each.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import signal
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool

from aerobat.optimize.problems import Evaluation, Problem


def _evaluate(problem: Problem, x) -> Evaluation:
    return problem.evaluate(x)


class EvaluatorError(RuntimeError):
    """The evaluator lost its workers (one was killed, e.g. by the system when out of memory)."""


class SerialEvaluator:
    """Evaluate in this process, one after another."""

    workers = 1

    def map(self, problem: Problem, xs) -> list[Evaluation]:
        return [_evaluate(problem, x) for x in xs]

    def close(self, cancel: bool = False) -> None:
        pass


def _leave_signals_to_the_parent() -> None:
    # Ctrl-C and SIGTERM (also when sent to the whole process group) are the parent's to
    # handle: it finishes the generation, saves, then shuts the pool down (cli/common.py)
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)


class PoolEvaluator:
    """A local process pool (spawned workers; each loads the numba cache once)."""

    def __init__(self, workers: int | None = None):
        self.workers = workers or os.cpu_count() or 1
        if self.workers < 1:
            raise ValueError(f"--workers {workers}: need at least 1")
        self._pool = ProcessPoolExecutor(
            self.workers,
            mp_context=mp.get_context("spawn"),
            initializer=_leave_signals_to_the_parent,
        )

    def map(self, problem: Problem, xs) -> list[Evaluation]:
        try:
            return list(self._pool.map(_evaluate, [problem] * len(xs), xs))
        except BrokenProcessPool as err:
            raise EvaluatorError(
                f"a worker process died during the evaluations ({err}); it may have been "
                "killed by the system (out of memory?): try fewer --workers"
            ) from None

    def close(self, cancel: bool = False) -> None:
        """Shut the pool down: let running rollouts finish, or with ``cancel`` kill the workers
        at once (they ignore SIGTERM, so SIGKILL)."""
        if cancel:
            # ProcessPoolExecutor has no public way to stop running work before Python 3.14
            # (kill_workers); its _processes map is stable from 3.8 to 3.13
            kill = getattr(self._pool, "kill_workers", None)
            if kill is not None:
                kill()
            else:
                for process in list((self._pool._processes or {}).values()):
                    process.kill()
        self._pool.shutdown(wait=True, cancel_futures=True)


class RayEvaluator:
    """Ray remote tasks: ``address="auto"`` joins a running cluster, ``"local"`` starts one."""

    def __init__(self, address: str = "auto", num_cpus: int | None = None):
        try:
            import ray
        except ImportError:
            raise ValueError(
                "the Ray evaluator needs the optional 'ray' package: pip install 'aerobat[ray]'"
            ) from None
        self._ray = ray
        if not ray.is_initialized():
            if address == "local":
                ray.init(num_cpus=num_cpus, include_dashboard=False, log_to_driver=False)
            else:
                ray.init(address=address, log_to_driver=False)
        self._task = ray.remote(_evaluate)
        self.workers = int(ray.cluster_resources().get("CPU", 1))

    def map(self, problem: Problem, xs) -> list[Evaluation]:
        ref = self._ray.put(problem)
        return self._ray.get([self._task.remote(ref, x) for x in xs])

    def close(self, cancel: bool = False) -> None:
        pass


def make_evaluator(workers: int | None = None, ray_address: str | None = None):
    """The evaluator the CLI asks for: Ray when an address is given, else serial for one
    worker, else a local pool."""
    if ray_address:
        return RayEvaluator(ray_address)
    if workers == 1:
        return SerialEvaluator()
    return PoolEvaluator(workers)
