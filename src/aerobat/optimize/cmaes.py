"""CMA-ES (the ``cma`` package, ask/tell) with bounds, a seed, an append-only history and a
checkpoint after every generation, so that an interrupted run resumes to the same result.

Files in the output folder::

    history.jsonl     one JSON line per evaluation: generation, x, cost, status, reason, wall
    checkpoint.pkl    the optimiser and numpy's random state after the last full generation
    result.json       the best parameters with units, cost, evaluations, wall time, seed, config

``cma`` draws its samples from numpy's global random generator (seeded by ``seed``); the
checkpoint carries that generator's state, which is why resuming is exact.
"""

from __future__ import annotations

import json
import os
import pickle
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from aerobat.optimize.problems import Problem


@dataclass(frozen=True)
class Budget:
    """How long a run may be."""

    evaluations: int = 200
    popsize: int | None = None  # None: cma's default 4 + 3 ln n
    sigma0: float = 0.25  # initial step, as a fraction of each parameter's range
    refine: int = 0  # evaluations of a bounded local search (Powell) from the CMA-ES best


class Interrupted(Exception):
    """The run was asked to stop; the checkpoint of the last full generation is on disk."""


def _atomic_write(path: Path, data: bytes) -> None:
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_bytes(data)
    os.replace(tmp, path)


def run_cmaes(
    problem: Problem,
    evaluator,
    out_dir: str | Path,
    budget: Budget | None = None,
    seed: int = 1,
    x0=None,
    resume: bool = False,
    progress: Callable[[dict], None] | None = None,
    should_stop: Callable[[], bool] | None = None,
) -> dict:
    """Minimise a problem's cost with CMA-ES in the scaled box [0, 1]^n.

    Parameters
    ----------
    problem
        What to evaluate (:class:`Problem`); its bounds scale the search.
    evaluator
        An object with ``map(problem, xs) -> list[Evaluation]``.
    out_dir
        Where history, checkpoint and result go (created).
    x0
        Start point in the problem's units (default: the middle of the box).
    resume
        Continue from ``out_dir/checkpoint.pkl``.
    progress
        Called after each generation with a dict: generation, best_cost, evaluations,
        evaluations_per_s.
    should_stop
        Asked after each generation (once its checkpoint is written); True raises
        :class:`Interrupted` (how Ctrl-C stops a run after saving).

    Returns
    -------
    dict
        The result (also written to ``result.json``).
    """
    import cma

    budget = budget or Budget()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    lower = np.asarray(problem.lower, float)
    upper = np.asarray(problem.upper, float)
    span = upper - lower

    def to_x(z):
        return lower + np.clip(np.asarray(z, float), 0.0, 1.0) * span

    checkpoint = out / "checkpoint.pkl"
    history = out / "history.jsonl"
    start = time.perf_counter()
    if resume:
        if not checkpoint.exists():
            raise ValueError(f"--resume: no checkpoint in {out}; start without --resume")
        state = pickle.loads(checkpoint.read_bytes())
        es, rng_state, generation, wall_before = (
            state["es"],
            state["rng"],
            state["generation"],
            state["wall_s"],
        )
        np.random.set_state(rng_state)  # noqa: NPY002 (cma draws from the legacy global generator)
        # drop history lines of a generation that did not finish before the interruption
        lines = history.read_text().splitlines() if history.exists() else []
        kept = [ln for ln in lines if json.loads(ln)["generation"] < generation]
        _atomic_write(history, ("\n".join(kept) + "\n" if kept else "").encode())
    else:
        if history.exists():
            history.unlink()
        z0 = 0.5 * np.ones(len(lower)) if x0 is None else (np.asarray(x0, float) - lower) / span
        opts = {
            "bounds": [[0.0] * len(lower), [1.0] * len(lower)],
            "seed": seed,
            "maxfevals": budget.evaluations,
            "verbose": -9,
        }
        if budget.popsize:
            opts["popsize"] = budget.popsize
        es = cma.CMAEvolutionStrategy(list(np.clip(z0, 0, 1)), budget.sigma0, opts)
        generation = 0
        wall_before = 0.0
    while not es.stop():
        zs = es.ask()
        xs = [tuple(to_x(z)) for z in zs]
        t_gen = time.perf_counter()
        evals = evaluator.map(problem, xs)
        es.tell(zs, [e.cost for e in evals])
        with history.open("a") as f:
            for e in evals:
                f.write(json.dumps({"generation": generation, **asdict(e)}) + "\n")
        generation += 1
        state = {
            "es": es,
            "rng": np.random.get_state(),  # noqa: NPY002
            "generation": generation,
            "wall_s": wall_before + time.perf_counter() - start,
        }
        _atomic_write(checkpoint, pickle.dumps(state))
        if progress is not None:
            progress(
                {
                    "generation": generation,
                    "best_cost": float(es.result.fbest),
                    "evaluations": int(es.countevals),
                    "evaluations_per_s": len(evals) / max(time.perf_counter() - t_gen, 1e-9),
                }
            )
        if should_stop is not None and should_stop():
            raise Interrupted(f"stopped after generation {generation}; resume from {checkpoint}")
    best = to_x(es.result.xbest)
    best_cost = float(es.result.fbest)
    n_evals = int(es.countevals)
    if budget.refine > 0:
        best, best_cost, n_refine = _refine(
            problem, evaluator, history, es.result.xbest, best_cost, budget.refine, to_x, generation
        )
        n_evals += n_refine
    result = {
        "kind": problem.kind,
        "design": problem.design,
        "parameters": dict(zip(problem.names, (float(v) for v in best), strict=True)),
        "units": "mm and deg" if problem.kind == "gait" else "mm of FDC per deg of pitch",
        "cost": best_cost,
        "evaluations": n_evals,
        "generations": generation,
        "wall_time_s": wall_before + time.perf_counter() - start,
        "seed": seed,
        "config": problem.base,
        "weights": asdict(problem.weights),
    }
    _atomic_write(out / "result.json", json.dumps(result, indent=2).encode())
    return result


def _refine(problem, evaluator, history: Path, z_best, cost_best, n: int, to_x, generation):
    """A bounded Powell search in the scaled box from the CMA-ES best, n evaluations at most,
    each recorded in the history (generation number: the one after CMA-ES)."""
    from scipy.optimize import minimize

    best = {"z": np.asarray(z_best, float), "cost": cost_best}
    count = 0

    def f(z):
        nonlocal count
        count += 1
        (e,) = evaluator.map(problem, [tuple(to_x(z))])
        with history.open("a") as fh:
            fh.write(json.dumps({"generation": generation, "refine": True, **asdict(e)}) + "\n")
        if e.cost < best["cost"]:
            best.update(z=np.asarray(z, float), cost=e.cost)
        return e.cost

    n_dim = len(best["z"])
    minimize(
        f,
        best["z"],
        method="Powell",
        bounds=[(0.0, 1.0)] * n_dim,
        options={"maxfev": n, "xtol": 1e-4, "ftol": 1e-8},
    )
    return to_x(best["z"]), float(best["cost"]), count
