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

from aerobat.outcome import AnswerIsNo

BatchMap = Callable[[np.ndarray], np.ndarray]


def scaled(m: np.ndarray, scale: np.ndarray) -> np.ndarray:
    """A map's Jacobian or monodromy M (n, n) in scaled states, D⁻¹ M D with D = diag(scale):
    every state in units of its scale (the form every multiplier and gain is computed in)."""
    return m * scale[None, :] / scale[:, None]


def unscaled(m_s: np.ndarray, scale: np.ndarray) -> np.ndarray:
    """The inverse of :func:`scaled`: D M_s D⁻¹ in the section's own units."""
    return m_s * scale[:, None] / scale[None, :]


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
    # row j of the difference is column j of ∂P/∂x: divided by its own step h_j
    return ((out[:n] - out[n:]) / (2.0 * step)[:, None]).T


def forward_jacobian(P: BatchMap, x: np.ndarray, step: np.ndarray, fx: np.ndarray) -> np.ndarray:
    """∂P/∂x (n, n) at x by forward differences from fx = P(x), n evaluations in one batch:
    half the cost of :func:`jacobian`, with an O(h) error that a Newton step tolerates."""
    out = P(x + np.diag(step))
    return ((out - fx[None, :]) / step[:, None]).T


class FloquetError(AnswerIsNo):
    """The map failed (a non-finite value) where the analysis needs it: at the first guess,
    or within a difference step of the best state, so no monodromy matrix exists there; or no
    orbit was found. An answer (exit 3 from the CLI, :mod:`aerobat.outcome`), not bad input."""


#: how a periodic-orbit solve ended (FixedPoint.status)
STATUS = {
    "converged": "the scaled residual reached the tolerance",
    "stalled": (
        "|P(x) − x| has a local minimum above the tolerance (no step reduces it): no fixed "
        "point nearby, or none the map's smoothness lets Newton reach"
    ),
    "iterations": "the Jacobian budget ran out before the tolerance",
    "domain": "a difference rollout failed near the best state: no Jacobian there",
}


@dataclass(frozen=True)
class FixedPoint:
    """A fixed point x* of P found by Newton shooting (:func:`newton_fixed_point`).

    Attributes
    ----------
    x : (n,) array
    residual : float
        max |P(x) − x| / scale (the scaled residual).
    monodromy : (n, n) array
        ∂P/∂x at x by central differences (or the solve's last Jacobian: ``monodromy=False``).
    iterations : int
        Jacobians by differences used by the solve (the monodromy not counted).
    converged : bool
    status : str
        A key of :data:`STATUS`.
    evaluations : int
        Map evaluations in all (each is one period of the system).
    sigma_min : float
        The smallest singular value of the scaled P' − I at x: near 0, a multiplier near 1
        (P − I nearly singular: a fold, or a neutral mode).
    history : tuple of float
        The scaled residual after each accepted step, the first guess's first.
    method : str
    """

    x: np.ndarray
    residual: float
    monodromy: np.ndarray
    iterations: int
    converged: bool
    status: str = "converged"
    evaluations: int = 0
    sigma_min: float = float("nan")
    history: tuple = ()
    method: str = "levenberg-marquardt"


METHOD = "levenberg-marquardt"
LM_TAU = 1e-8  # the first damping μ = τ σ_max²: almost a Newton step (Nielsen 1999)
ACCEPT = 1e-4  # a step is taken when it achieves this share of the predicted decrease
BROYDEN_KEEP = 0.5  # after a step this good, the next one reuses a Broyden update


def newton_fixed_point(
    P: BatchMap,
    x0: np.ndarray,
    scale: np.ndarray,
    step: float = 1e-5,
    tol: float = 1e-8,
    max_iter: int = 12,
    radius: float = 0.5,
    broyden: bool = True,
    monodromy: bool = True,
) -> FixedPoint:
    """Newton shooting on F(x) = P(x) − x = 0, globalised as Levenberg–Marquardt.

    In scaled coordinates (x / scale) with A = P' − I by differences, each step solves
    min |F + A δ|² + μ |δ|² by the SVD of A, capped at ``radius``: μ → 0 is the Newton step
    (−A⁻¹ F), a large μ a short step down the gradient of |F|², so a nearly singular A (a
    multiplier near 1: a slow mode or a fold) gives a bounded step rather than a jump along
    its null direction. A step is taken when |F|² decreases by at least ACCEPT of what the
    linear model predicts; μ follows Nielsen's rule. After a step that the model predicted
    well, the next reuses A updated by Broyden's rank-one secant (one map evaluation instead
    of 2n); a Broyden step that fails triggers a fresh difference Jacobian.

    Parameters
    ----------
    P
        The batch map (B, n) -> (B, n); NaN rows where it fails.
    x0 : (n,) array
    scale : (n,) array
        Component scales: the residual, the steps (``step`` × scale) and ``radius``.
    step
        Central-difference step, scaled.
    tol
        Converged when the scaled residual max |P(x) − x| / scale is below this.
    max_iter
        The most difference Jacobians the solve may use.
    radius
        The largest step (max norm, scaled); halved after a rejected step.
    broyden
        Reuse updated Jacobians between difference ones.
    monodromy
        Compute the monodromy at the solution by central differences (2n evaluations); False:
        the solve's last Jacobian instead (forward differences, Broyden-updated: good to
        O(step), for a continuation that only needs the orbit).

    The Jacobians of the iterations are forward differences (n evaluations): Newton's
    convergence needs a good direction, not an exact matrix.

    Returns
    -------
    FixedPoint
        At the best state found; ``status`` says how the solve ended (:data:`STATUS`).

    Raises
    ------
    FloquetError
        When the map fails at x0, or near the best state so that no monodromy exists.
    """
    x = np.array(x0, dtype=float)
    n = x.shape[0]
    h = step * scale
    evaluations = 0

    def residual_of(xs):
        nonlocal evaluations
        out = P(np.atleast_2d(xs))
        evaluations += len(out)
        return (out - np.atleast_2d(xs)) / scale

    def jac(x, r):
        nonlocal evaluations
        out = forward_jacobian(P, x, h, x + r * scale)
        evaluations += n
        return out

    r = residual_of(x)[0]
    if not np.all(np.isfinite(r)):
        raise FloquetError("the map fails at the first guess x0 (its rollout stopped)")
    history = [float(np.max(np.abs(r)))]
    a = None  # the scaled P' − I in use
    fresh = False  # a is a difference Jacobian at x (not a Broyden update)
    mu = None
    nu = 2.0
    jacobians = 0
    status = "iterations"
    while True:
        if np.max(np.abs(r)) < tol:
            status = "converged"
            break
        if a is None:
            if jacobians >= max_iter:
                status = "iterations"
                break
            jac_x = jac(x, r)
            jacobians += 1
            if not np.all(np.isfinite(jac_x)):
                status = "domain"
                break
            a = scaled(jac_x, scale) - np.eye(n)
            fresh = True
        u, sv, vt = np.linalg.svd(a)
        if mu is None:
            mu = LM_TAU * sv[0] ** 2
        g = u.T @ r
        # a local minimum of |F|²: its gradient Aᵀ F vanishes against |F| |A|
        if fresh and np.linalg.norm(sv * g) <= 1e-10 * np.linalg.norm(r) * sv[0]:
            status = "stalled"
            break
        accepted = False
        for _ in range(40):
            d = -vt.T @ (sv * g / (sv**2 + mu))
            big = float(np.max(np.abs(d)))
            if big > radius:
                d *= radius / big
                big = radius
            r_t = residual_of(x + d * scale)[0]
            rho = -1.0
            if np.all(np.isfinite(r_t)):
                lin = r + a @ d
                predicted = float(r @ r - lin @ lin)
                if predicted > 0.0:
                    rho = float(r @ r - r_t @ r_t) / predicted
            if rho > ACCEPT:
                x = x + d * scale
                mu *= max(1.0 / 3.0, 1.0 - (2.0 * rho - 1.0) ** 3)
                nu = 2.0
                if rho > 0.75:
                    radius = max(radius, 2.0 * big)
                if broyden and rho > BROYDEN_KEEP:  # the secant update: A δ = ΔF
                    a = a + np.outer((r_t - r) - a @ d, d) / float(d @ d)
                    fresh = False
                else:
                    a = None
                r = r_t
                history.append(float(np.max(np.abs(r))))
                accepted = True
                break
            if not fresh:
                a = None  # an updated Jacobian failed: a fresh one before shrinking the step
                break
            mu *= nu
            nu *= 2.0
            radius = 0.5 * big
        if not accepted and fresh:
            status = "stalled"
            break
    res = float(np.max(np.abs(r)))
    if monodromy or a is None:
        mono = jacobian(P, x, h)
        evaluations += 2 * n
    else:
        mono = unscaled(a + np.eye(n), scale)
    if not np.all(np.isfinite(mono)):
        raise FloquetError(
            f"the map fails within a difference step ({step:g} scaled) of the best state "
            f"(residual {res:.3g}): a perturbed rollout stopped, so there is no monodromy matrix"
        )
    a_end = scaled(mono, scale) - np.eye(n)
    return FixedPoint(
        x=x,
        residual=res,
        monodromy=mono,
        iterations=jacobians,
        converged=res < tol,
        status=status if res >= tol else "converged",
        evaluations=evaluations,
        sigma_min=float(np.linalg.svd(a_end, compute_uv=False)[-1]),
        history=tuple(history),
        method=METHOD,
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
        m = scaled(monodromy, scale)
    values, vectors = np.linalg.eig(m)
    order = np.argsort(-np.abs(values), kind="stable")
    vectors = vectors[:, order]
    vectors /= np.linalg.norm(vectors, axis=0, keepdims=True)
    return values[order], vectors
