"""Lockstep probe (issue 22 item 3): the kernel's 10 × 10 Cholesky solve of B rollouts at once.

    .venv/bin/python benchmarks/probe_lockstep.py [B ...]   (default: 4 8 16)

The lane (rollout) index is innermost, so each operation of the solve runs over B rollouts in
one vectorisable loop; every lane does exactly the operations of
:func:`aerobat.integrate.cholesky_solve_inplace` in the same order, so its solution is bitwise
that of the kernel's solve (checked). Timed in one process against B calls of the kernel's
solve (each timing includes copying the matrices in, as a rollout's workspace would): the ratio
says what lockstep rollouts would gain on the scalar part of a state evaluation at B lanes.
A tool for performance work, not a test.
"""

from __future__ import annotations

import math
import sys
import time

import numba as nb
import numpy as np

from aerobat.integrate import cholesky_solve_inplace


@nb.njit(error_model="numpy")
def chol_lanes(a, x, det):
    """cholesky_solve_inplace on B lanes: a (n, n, B), x (n, B), det (B,) (no pivot test: the
    probe's matrices are positive definite)."""
    n, B = x.shape
    for b in range(B):
        det[b] = 1.0
    d = np.empty(B)
    for j in range(n):
        for b in range(B):
            d[b] = a[j, j, b]
        for k in range(j):
            for b in range(B):
                d[b] -= a[j, k, b] * a[j, k, b]
        for b in range(B):
            det[b] *= d[b]
            ljj = math.sqrt(d[b])
            a[j, j, b] = ljj
            d[b] = 1.0 / ljj
        for i in range(j + 1, n):
            for k in range(j):
                for b in range(B):
                    a[i, j, b] -= a[i, k, b] * a[j, k, b]
            for b in range(B):
                a[i, j, b] = a[i, j, b] * d[b]
    for i in range(n):
        for k in range(i):
            for b in range(B):
                x[i, b] -= a[i, k, b] * x[k, b]
        for b in range(B):
            x[i, b] = x[i, b] / a[i, i, b]
    for i in range(n - 1, -1, -1):
        for k in range(i + 1, n):
            for b in range(B):
                x[i, b] -= a[k, i, b] * x[k, b]
        for b in range(B):
            x[i, b] = x[i, b] / a[i, i, b]


@nb.njit(error_model="numpy")
def run_lanes(a0, x0, a, x, det, reps):
    for _ in range(reps):
        a[:] = a0
        x[:] = x0
        chol_lanes(a, x, det)


@nb.njit(error_model="numpy")
def run_single(a0, x0, a, x, reps):
    B = x0.shape[1]
    for _ in range(reps):
        for b in range(B):
            for i in range(10):
                x[i] = x0[i, b]
                for j in range(10):
                    a[i, j] = a0[i, j, b]
            cholesky_solve_inplace(a, x)


def probe(B: int) -> None:
    rng = np.random.default_rng(0)
    a0 = np.empty((10, 10, B))
    x0 = rng.normal(size=(10, B))
    for b in range(B):
        j = rng.normal(size=(14, 10))
        a0[:, :, b] = j.T @ j + 1e-3 * np.eye(10)
    a = a0.copy()
    x = x0.copy()
    det = np.empty(B)
    chol_lanes(a, x, det)
    for b in range(B):
        ab = a0[:, :, b].copy()
        xb = x0[:, b].copy()
        cholesky_solve_inplace(ab, xb)
        assert np.array_equal(xb, x[:, b]), b
    print(f"{B} lanes: each bitwise equal to the kernel's solve")
    a1 = np.empty((10, 10))
    x1 = np.empty(10)
    run_lanes(a0, x0, a, x, det, 1)
    run_single(a0, x0, a1, x1, 1)
    R = 100000
    best = [1e9, 1e9]
    for _ in range(7):
        for k in (0, 1):
            t0 = time.perf_counter()
            if k == 0:
                run_lanes(a0, x0, a, x, det, R)
            else:
                run_single(a0, x0, a1, x1, R)
            best[k] = min(best[k], (time.perf_counter() - t0) / R / B * 1e9)
    lock, one = best
    print(
        f"per rollout: lockstep {lock:.0f} ns, one at a time {one:.0f} ns, ratio {one / lock:.2f}"
    )


if __name__ == "__main__":
    for lanes in [int(v) for v in sys.argv[1:]] or [4, 8, 16]:
        probe(lanes)
