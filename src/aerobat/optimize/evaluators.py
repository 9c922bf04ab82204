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
import socket
import threading
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool

from aerobat import signals
from aerobat.optimize.problems import Evaluation, Problem

#: how long a Ray address may take to answer (a TCP connection, then ray.init), s: the whole
#: wait stays under 30 s (issue 20)
RAY_CONNECT_S = 5.0
RAY_INIT_S = 20.0


def _evaluate(problem: Problem, x) -> Evaluation:
    return problem.evaluate(x)


class EvaluatorError(RuntimeError):
    """The evaluator lost its workers (one was killed, e.g. by the system when out of memory)."""


class RayAddressError(ValueError):
    """A Ray address that does not answer, or Ray missing: the user's input (the message says
    what to give instead)."""


class SerialEvaluator:
    """Evaluate in this process, one after another."""

    workers = 1

    def map(self, problem: Problem, xs) -> list[Evaluation]:
        return [_evaluate(problem, x) for x in xs]

    def close(self, cancel: bool = False) -> None:
        pass


def _leave_signals_to_the_parent() -> None:
    # Ctrl-C and SIGTERM (also when sent to the whole process group) are the parent's to
    # handle: it finishes the generation, saves, then shuts the pool down (cli/common.py).
    # They were held back since the fork (PoolEvaluator.map starts workers inside
    # signals.blocked()): one that came during the start-up imports is discarded here
    signals.leave_to_the_parent()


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
            # the pool starts (or replaces) its workers as the work is submitted: with SIGINT
            # and SIGTERM held back, so that a Ctrl-C to the process group while a worker
            # imports (a second) cannot kill it (it used to: "a worker process died")
            with signals.blocked():
                results = self._pool.map(_evaluate, [problem] * len(xs), xs)
            return list(results)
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


def check_ray_address(address: str, timeout_s: float = RAY_CONNECT_S) -> None:
    """Refuse, within ``timeout_s``, a Ray address (``host:port`` or ``ray://host:port``) that
    does not take a TCP connection; ``"auto"`` and ``"local"`` pass (Ray resolves them).

    Raises
    ------
    RayAddressError
        Naming the address, why (no such host, refused, no answer) and the way out.
    """
    if address in ("auto", "local"):
        return
    where = address.removeprefix("ray://")
    host, sep, port_text = where.rpartition(":")
    try:
        port = int(port_text)
    except ValueError:
        port = -1
    if not sep or not host or not 0 < port < 65536:
        raise RayAddressError(
            f"--ray {address!r} is not HOST:PORT (or ray://HOST:PORT, 'auto', 'local'): give "
            "the address `ray start --head` printed, e.g. --ray 10.0.0.5:6379"
        )
    try:
        socket.create_connection((host.strip("[]"), port), timeout=timeout_s).close()
    except OSError as err:
        if isinstance(err, TimeoutError):
            why = f"no answer within {timeout_s:g} s"
        elif isinstance(err, socket.gaierror):
            why = f"no such host: {err.strerror}"
        else:
            why = err.strerror or str(err)
        raise RayAddressError(
            f"--ray {address}: no Ray cluster answers there ({why}); start one (ray start "
            "--head), give its address, or use --ray local"
        ) from None


class RayEvaluator:
    """Ray remote tasks: ``address="auto"`` joins a running cluster, ``"local"`` starts one.

    An address is tried first (:func:`check_ray_address`), and ``ray.init`` is given
    :data:`RAY_INIT_S` to join it (it retries an address that takes connections but is no Ray
    cluster for minutes otherwise); ``"local"`` starts a cluster here, without a deadline.

    Raises
    ------
    RayAddressError
        For Ray missing, an address that does not answer or a cluster that is not found.
    """

    def __init__(self, address: str = "auto", num_cpus: int | None = None):
        try:
            import ray
        except ImportError:
            raise RayAddressError(
                "the Ray evaluator needs the optional 'ray' package: pip install 'aerobat[ray]'"
            ) from None
        self._ray = ray
        if not ray.is_initialized():
            check_ray_address(address)
            if address == "local":  # started here: it takes what it takes, in the main thread
                ray.init(num_cpus=num_cpus, include_dashboard=False, log_to_driver=False)
            else:  # another machine's, or "auto": given RAY_INIT_S to answer
                _init_within(ray, RAY_INIT_S, address, address=address, log_to_driver=False)
        self._task = ray.remote(_evaluate)
        self.workers = int(ray.cluster_resources().get("CPU", 1))

    def map(self, problem: Problem, xs) -> list[Evaluation]:
        ref = self._ray.put(problem)
        return self._ray.get([self._task.remote(ref, x) for x in xs])

    def close(self, cancel: bool = False) -> None:
        pass


def _init_within(ray, timeout_s: float, address: str, **kwargs) -> None:
    """``ray.init(**kwargs)`` in a thread, given ``timeout_s``; its error as RayAddressError."""
    outcome: dict = {}

    def connect():
        try:
            ray.init(**kwargs)
            outcome["ok"] = True
        except Exception as err:  # Ray raises ConnectionError, RuntimeError, ValueError …
            outcome["error"] = err

    thread = threading.Thread(target=connect, name="ray.init", daemon=True)
    thread.start()
    thread.join(timeout_s)
    if "ok" in outcome:
        return
    why = (
        f"{type(outcome['error']).__name__}: {str(outcome['error']).splitlines()[0]}"
        if "error" in outcome
        else f"no Ray cluster answered within {timeout_s:g} s"
    )
    raise RayAddressError(
        f"--ray {address}: {why}; start one (ray start --head), give its address, or use "
        "--ray local"
    )


def make_evaluator(workers: int | None = None, ray_address: str | None = None):
    """The evaluator the CLI asks for: Ray when an address is given, else serial for one
    worker, else a local pool."""
    if ray_address:
        return RayEvaluator(ray_address)
    if workers == 1:
        return SerialEvaluator()
    return PoolEvaluator(workers)
