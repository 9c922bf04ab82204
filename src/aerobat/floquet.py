"""Floquet analysis of a periodic system through its return map, for any map.

A periodic system ẋ = f(t, x) with period T has the return (Poincaré, here stroboscopic) map
P: x(t0) ↦ x(t0 + T). A periodic orbit is a fixed point x* = P(x*); its stability is the
spectrum of the monodromy matrix ∂P/∂x at x*, the Floquet multipliers λ: |λ| < 1 for every
mode means the orbit attracts, a multiplier near 1 a slow (drifting) mode, and a mode's
deviation is multiplied by λ every period.

Everything here takes the map as a *batch* function ``P(X) -> X⁺`` on (B, n) arrays, so the 2n
evaluations of a central-difference Jacobian run as one batch (in parallel, for the robot's
wingbeat map: :mod:`aerobat.stability`). States are scaled (``scale`` (n,)): the steps, the
Newton tolerance and the eigenvectors are in units where every component is of order one.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

BatchMap = Callable[[np.ndarray], np.ndarray]


def jacobian(P: BatchMap, x: np.ndarray, step: np.ndarray, fx: np.ndarray | None = None):
    """∂P/∂x (n, n) at x by central differences, all 2n evaluations in one batch.

    Parameters
    ----------
    P
        The batch map (B, n) -> (B, n).
    x : (n,) array
    step : (n,) array
        The step of each component (its own units).
    fx : (n,) array, optional
        Ignored (the central differences do not use P(x)); accepted so callers can pass it.

    Returns
    -------
    (n, n) array
        Column j is (P(x + h_j e_j) − P(x − h_j e_j)) / (2 h_j).
    """
    n = x.shape[0]
    plus = x + np.diag(step)
    minus = x - np.diag(step)
    out = P(np.vstack([plus, minus]))
    return ((out[:n] - out[n:]) / (2.0 * step)).T


class FloquetError(RuntimeError):
    """The map failed (a non-finite value) where the analysis needs it: at the first guess,
    or within a difference step of the best state, so no monodromy matrix exists there."""


@dataclass(frozen=True)
class FixedPoint:
    """A fixed point x* of P found by Newton shooting.

    Attributes
    ----------
    x : (n,) array
    residual : float
        max |P(x) − x| / scale (the scaled residual).
    monodromy : (n, n) array
        ∂P/∂x at x (the last Newton Jacobian, or recomputed at x).
    iterations : int
    converged : bool
    """

    x: np.ndarray
    residual: float
    monodromy: np.ndarray
    iterations: int
    converged: bool


def newton_fixed_point(
    P: BatchMap,
    x0: np.ndarray,
    scale: np.ndarray,
    step: float = 1e-4,
    tol: float = 1e-8,
    max_iter: int = 12,
) -> FixedPoint:
    """Newton shooting on P(x) − x = 0: x ← x − (J − I)⁻¹ (P(x) − x), J by central differences.

    Parameters
    ----------
    scale : (n,) array
        Component scales: the residual and the steps (``step`` × scale) are scaled by them.
    tol
        Stop when the scaled residual max |P(x) − x| / scale is below this.

    Returns
    -------
    FixedPoint
        ``converged`` False (with the best x found) when Newton did not reach ``tol`` (also
        when a step or a difference rollout left the map's domain: a non-finite value).

    Raises
    ------
    FloquetError
        When the map fails at x0, or near the best state so that no monodromy exists.
    """
    x = np.array(x0, dtype=float)
    n = x.shape[0]
    best = None
    for it in range(max_iter + 1):
        fx = P(x[None, :])[0]
        if not np.all(np.isfinite(fx)):
            if best is None:
                raise FloquetError("the map fails at the first guess x0 (its rollout stopped)")
            break  # Newton stepped out of the map's domain: keep the best state so far
        res = float(np.max(np.abs(fx - x) / scale))
        if best is None or res < best[1]:
            best = (x.copy(), res)
        if res < tol or it == max_iter:
            break
        jac = jacobian(P, x, step * scale)
        if not np.all(np.isfinite(jac)):
            break  # a perturbed rollout failed: no Newton step from here
        # in scaled coordinates: (J_s − I) dx_s = −(P(x) − x)_s
        j_s = jac * scale[None, :] / scale[:, None]
        dx_s = np.linalg.lstsq(j_s - np.eye(n), -(fx - x) / scale, rcond=None)[0]
        # a damped step keeps Newton inside the region where the map is near-linear
        shrink = min(1.0, 0.5 / max(1e-300, float(np.max(np.abs(dx_s)))))
        x = x + shrink * dx_s * scale
    x, res = best
    monodromy = jacobian(P, x, step * scale)
    if not np.all(np.isfinite(monodromy)):
        raise FloquetError(
            f"the map fails within a difference step ({step:g} scaled) of the best state "
            f"(residual {res:.3g}): a perturbed rollout stopped, so there is no monodromy matrix"
        )
    return FixedPoint(
        x=x,
        residual=res,
        monodromy=monodromy,
        iterations=it,
        converged=res < tol,
    )


def multipliers(monodromy: np.ndarray, scale: np.ndarray | None = None):
    """Floquet multipliers and their (scaled, unit-norm) eigenvectors, largest |λ| first.

    Returns
    -------
    values : (n,) complex array
    vectors : (n, n) complex array
        Column k is the eigenvector of values[k], in scaled coordinates.
    """
    m = monodromy
    if scale is not None:
        m = monodromy * scale[None, :] / scale[:, None]
    values, vectors = np.linalg.eig(m)
    order = np.argsort(-np.abs(values), kind="stable")
    vectors = vectors[:, order]
    vectors /= np.linalg.norm(vectors, axis=0, keepdims=True)
    return values[order], vectors
