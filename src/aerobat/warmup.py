"""Compile the kernels once into numba's cache, before anything else needs them.

On an empty cache the first flight compiles the linkage's kernels (packing a design) and the
rollout with everything it calls: about 1.5 min of one core (the rollout alone ~1 min). Two
processes that start at the same time on an empty cache (the test suite's workers, an
optimisation's pool) would each compile the same code, since numba has no lock across
processes; running this first makes them load the compiled code instead (about 1 s).
``make test`` and ``make`` run it first.

``python -m aerobat.warmup`` prints what it compiled and how long each took; on a warm cache
it returns in about 2 s.
"""

from __future__ import annotations

import multiprocessing
import os
import sys
import time
from collections.abc import Callable

import numpy as np

__all__ = ["model_type", "warm_up"]

# (dtype, rank) of each array of a packed Model (aerobat.dynamics.Model, its ks an
# aerobat.linkage.PackedLinkage), in field order; a test checks them against a packed design
_KS_ARRAYS = (
    (np.float64, 1),  # lengths0
    (np.int64, 1),  # fdc_len
    (np.float64, 2),  # point_ground
    (np.int64, 1),  # term_ptr
    (np.int64, 1),  # term_link
    (np.int64, 1),  # term_len
    (np.float64, 1),  # term_phi
    (np.float64, 1),  # term_sign
    (np.int64, 1),  # loop_a
    (np.int64, 1),  # loop_b
    (np.int64, 1),  # crank_link
    (np.float64, 1),  # crank_phase
    (np.int64, 1),  # len_col
    (np.int64, 1),  # dep_col
)
_MODEL_ARRAYS = (
    (np.float64, 1),  # s
    (np.float64, 2),  # vec
    (np.float64, 3),  # inertia
    (np.float64, 2),  # fdc
    (np.int64, 1),  # ints
    (np.float64, 3),  # strips
)


def model_type():
    """numba's type of a packed :class:`aerobat.dynamics.Model`, from placeholder arrays of
    its dtypes and ranks: no design is packed, so the rollout can compile while another
    process compiles the linkage's kernels (which packing runs)."""
    import numba as nb

    from aerobat.dynamics import Model
    from aerobat.linkage import PackedLinkage

    def arrays(spec):
        return (np.zeros((1,) * rank, dtype) for dtype, rank in spec)

    return nb.typeof(Model(PackedLinkage(*arrays(_KS_ARRAYS)), *arrays(_MODEL_ARRAYS)))


def _compile_rollout() -> None:
    """Compile :func:`aerobat.sim.rollout` for the types every caller passes (in a process
    of its own: see :func:`warm_up`)."""
    import numba as nb

    from aerobat import sim as S

    f8 = nb.float64
    S.rollout.compile(
        (model_type(), f8[::1], f8[:, ::1], f8[:, ::1], f8, nb.int64, nb.int64, f8, nb.boolean)
    )


def _linkage_batches(rigid) -> None:
    """The linkage's kernels over many configurations (the wingbeat and sensitivity plots,
    ``design fit``), and its accelerations, on two configurations of ``rigid``."""
    from aerobat.linkage import assemble_many, point_positions, sensitivities, vector_pairs

    _, q = rigid.sweep(np.asarray(rigid.fdc_nominal_m), points=2)
    pk = rigid.packed
    fdcs = np.tile(np.asarray(rigid.fdc_nominal_m, float), (len(q), 1))
    assemble_many(pk, q, q[:, pk.crank_link[0]], fdcs)
    point_positions(pk, q)
    pairs = np.array([[0, 1, 0, 1]], dtype=np.int64)
    vector_pairs(pk, q, pairs)
    d_packed = {
        name: np.zeros((1, *getattr(pk, name).shape))
        for name in ("lengths0", "term_phi", "point_ground", "crank_phase")
    }
    sensitivities(pk, q, d_packed, np.zeros((len(q), 1, len(pk.fdc_len))), pairs)
    rigid.accelerations(q[0], np.zeros_like(q[0]), 0.0)


def warm_up(
    log: Callable[[str], None] = lambda m: None, yield_to_rollout: int = 0
) -> dict[str, float]:
    """Compile (or load from the cache) every kernel a flight, a linkage sweep and the
    analysis's term-by-term evaluation use.

    The rollout (with everything it calls) compiles in a second process while this one packs
    ``mimic`` (the linkage's kernels), so an empty cache takes about the longer of the two.
    Every kernel is compiled for the argument types every caller passes (one compiled copy
    each: see ``aerobat.dynamics.BOTH``), so this covers every design.

    Parameters
    ----------
    yield_to_rollout
        Once the rollout's process has started, lower this process's priority by this much
        (``os.nice``): the rollout's compile is the longest, so on a busy machine it gets the
        core first. 0 (the default) leaves the priority alone; ``python -m aerobat.warmup``
        passes 10.

    Returns
    -------
    dict
        Wall seconds of each step, by name.
    """
    from aerobat import sim as S
    from aerobat.design import load_design
    from aerobat.design.settings import Settings
    from aerobat.integrate import evaluate_terms
    from aerobat.linkage import build

    walls: dict[str, float] = {}

    def step(name: str, fn: Callable[[], object]) -> None:
        t0 = time.perf_counter()
        fn()
        walls[name] = time.perf_counter() - t0
        log(f"{name}: {walls[name]:.1f} s")

    rollout = multiprocessing.get_context("spawn").Process(target=_compile_rollout)
    t_start = time.perf_counter()
    rollout.start()
    if yield_to_rollout:
        os.nice(yield_to_rollout)
    design = load_design("mimic")
    packed: list = []
    step("linkage (pack a design)", lambda: packed.append(S.pack_model(design, Settings())))
    rigid = build(design, "rigid")
    step("linkage sweep", lambda: rigid.sweep(np.asarray(rigid.fdc_nominal_m), points=8))
    step("linkage batches (plots, design fit)", lambda: _linkage_batches(rigid))
    rollout.join()
    walls["rollout"] = time.perf_counter() - t_start
    log(f"rollout (its own process, from the start): {walls['rollout']:.1f} s")
    if rollout.exitcode != 0:
        raise RuntimeError(f"compiling the rollout failed (exit code {rollout.exitcode})")
    p = packed[0]
    # from the cache the other process wrote: these load, they do not compile again
    step("rollout (load)", lambda: S.rollout(p.model, p.y0, p.r0, p.q1_0, p.dt, 2, 1, 0.0, True))
    step("term-by-term evaluation", lambda: evaluate_terms(p.model, p.y0, p.r0, p.q1_0))
    return walls


def main() -> int:
    t0 = time.perf_counter()
    warm_up(lambda m: print(m, flush=True), yield_to_rollout=10)
    print(f"kernels ready in {time.perf_counter() - t0:.1f} s", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
