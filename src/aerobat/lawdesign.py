"""The steps every control law's synthesis shares, written once: the lifted linear model of the
wingbeat, the discrete LQR, the PBH controllability test, the projection of a full-state gain
onto the structure a law measures, and the search for a stabilising gain of that structure.

A law (the seed's pitch stabiliser in :mod:`aerobat.pitchlaw`, the attitude law in
:mod:`aerobat.attitude`) supplies its lifted model (its inputs), its measurement matrix C and
its weights; the synthesis is then orbit → lift → :func:`lqr` → :func:`project` → refine →
check, with :func:`pbh` as the evidence where no gain of the structure stabilises.

Units: states are the section's scaled states (:class:`aerobat.wingbeat.WingbeatMap`
``scale``), inputs in their own units (mm of FDC reference); a gain G (m, k) maps the k
measured (scaled) states to the m inputs, u = −G C x.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

REFINED_GAIN = 0.01  # a refinement stops when the gain moves less than this share of itself


def rho(m: np.ndarray) -> float:
    """The spectral radius max |λ(M)|: the largest Floquet multiplier of a monodromy."""
    return float(np.max(np.abs(np.linalg.eigvals(m))))


@dataclass(frozen=True)
class Lifted:
    """The wingbeat in ``pieces`` equal crank turns about an orbit: z_{i+1} = A_i z_i + B_i u_i
    (scaled states, inputs in their units, u_i held over piece i) — the lifted (multi-rate)
    linearisation, whose inputs can change within a wingbeat.

    Attributes
    ----------
    a : (N, n, n) array
    b : (N, n, m) array
    names : list of str
        The n states (a basis of the section's states: all of them, or the antisymmetric
        motions of the lateral block).
    input_names : list of str
    x : (N, n_section) array or None
        The orbit at the start of each piece (section units).
    scale : (n,) array or None
        The section scale of each state (its unit state's).
    """

    a: np.ndarray
    b: np.ndarray
    names: list[str]
    input_names: list[str]
    x: np.ndarray | None = None
    scale: np.ndarray | None = None

    @property
    def pieces(self) -> int:
        return self.a.shape[0]

    def monodromy(self) -> np.ndarray:
        """The scaled monodromy A_{N−1} ⋯ A_0."""
        out = np.eye(self.a.shape[1])
        for a in self.a:
            out = a @ out
        return out

    def held(self) -> tuple[np.ndarray, np.ndarray]:
        """(A, B) per wingbeat with the input held over it: A = Π A_i, B = Σ_i Π_{j>i} A_j B_i."""
        n, m = self.b.shape[1:]
        a_tot, b_tot = np.eye(n), np.zeros((n, m))
        for a, b in zip(self.a, self.b, strict=True):
            a_tot, b_tot = a @ a_tot, a @ b_tot + b
        return a_tot, b_tot

    def closed_loop(self, gain: np.ndarray) -> np.ndarray:
        """The scaled monodromy with u_i = −gain z_i at the start of every piece:
        Π (A_i − B_i gain), gain (m, n) in input units per scaled state."""
        out = np.eye(self.a.shape[1])
        for a, b in zip(self.a, self.b, strict=True):
            out = (a - b @ gain) @ out
        return out

    def reachability(self) -> np.ndarray:
        """[Φ_{N−1..1} B_0, …, B_{N−1}] (n, N m): where one wingbeat of piecewise u moves z."""
        cols, phi = [], np.eye(self.a.shape[1])
        for a, b in zip(self.a[::-1], self.b[::-1], strict=True):
            cols.append(phi @ b)
            phi = phi @ a
        return np.hstack(cols[::-1])

    def rows(self, names) -> np.ndarray:
        """C (k, n): the rows of z named (the states a law measures)."""
        c = np.zeros((len(names), len(self.names)))
        for i, name in enumerate(names):
            c[i, self.names.index(name)] = 1.0
        return c


def lqr(a: np.ndarray, b: np.ndarray, q: np.ndarray, r: np.ndarray):
    """The discrete LQR of x⁺ = A x + B u with the cost Σ xᵀ Q x + uᵀ R u: (K, P), u = −K x,
    P the discrete Riccati equation's solution (scipy ``solve_discrete_are``)."""
    from scipy.linalg import solve_discrete_are

    p = solve_discrete_are(a, b, q, r)
    return np.linalg.solve(r + b.T @ p @ b, b.T @ p @ a), p


def pbh(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(λ, σ): for every eigenvalue λ of A (largest |λ| first), σ_min([λI − A, B]) — the PBH
    test's distance: 0 when no input moves the mode (uncontrollable)."""
    values = np.linalg.eigvals(a)
    values = values[np.argsort(-np.abs(values), kind="stable")]
    n = a.shape[0]
    sig = np.array(
        [np.linalg.svd(np.hstack([lam * np.eye(n) - a, b]), compute_uv=False)[-1] for lam in values]
    )
    return values, sig


def modal_inputs(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(λ, v, |w B|): eigenvalues, right eigenvectors (unit) and, per mode, the norm of its
    left eigenvector w (w v = 1) times B: how far a unit input held a wingbeat moves the mode's
    amplitude."""
    values, vectors = np.linalg.eig(a)
    order = np.argsort(-np.abs(values), kind="stable")
    values, vectors = values[order], vectors[:, order]
    vectors = vectors / np.linalg.norm(vectors, axis=0, keepdims=True)
    left = np.linalg.inv(vectors)
    return values, vectors, np.linalg.norm(left @ b, axis=1)


#: the cost of a gain whose loop is unstable: this times its spectral radius, above any
#: stable loop's LQR cost, so that the projection moves towards stability first
UNSTABLE_COST = 1e12


def lqr_cost(m_cl: np.ndarray, q: np.ndarray, gc: np.ndarray, r: float) -> float:
    """trace(X), X = Mᵀ X M + Q + r (G C)ᵀ (G C): the LQR cost of u = −G C z averaged over unit
    initial states, for a stable closed loop M (else :data:`UNSTABLE_COST` × ρ(M))."""
    from scipy.linalg import solve_discrete_lyapunov

    r_m = rho(m_cl)
    if r_m >= 1.0:
        return UNSTABLE_COST * r_m
    try:
        x = solve_discrete_lyapunov(m_cl.T, q + r * gc.T @ gc)
    except (ValueError, np.linalg.LinAlgError):
        return UNSTABLE_COST
    return float(np.trace(x))


def project(
    lifted: Lifted,
    c: np.ndarray,
    q: np.ndarray,
    r: float,
    g0: np.ndarray,
    bound: np.ndarray,
    g_base: np.ndarray | None = None,
    *,
    ftol: float = 1e-10,
    maxfev: int | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """The gain G (m, k) of the measured structure u = −G C z that minimises the lifted closed
    loop's LQR cost (:func:`lqr_cost`), the loop M = Π (A_i − B_i (G − G_base) C) (G_base: the
    gain already in the kernel's loop the linearisation was made about); Powell from g0 within
    ±bound (broadcast to G's shape). Returns (G, M).

    Where Powell from g0 ends on an unstable loop (the LQR gain's measured columns can lie far
    from any stabilising gain of the structure), :func:`stabilising_gain` looks for one and
    Powell starts again from it."""
    from scipy.optimize import minimize

    g_base = np.zeros_like(g0) if g_base is None else g_base
    shape = g0.shape

    def loop(flat):
        return lifted.closed_loop((flat.reshape(shape) - g_base) @ c)

    def cost(flat):
        return lqr_cost(loop(flat), q, flat.reshape(shape) @ c, r)

    lim = np.broadcast_to(np.asarray(bound, float), shape).ravel()
    options = {"xtol": 1e-6, "ftol": ftol}
    if maxfev is not None:
        options["maxfev"] = maxfev

    def powell(start):
        return minimize(
            cost,
            np.clip(start, -lim, lim),
            method="Powell",
            bounds=list(zip(-lim, lim, strict=True)),
            options=options,
        ).x

    best = powell(g0.ravel())
    if rho(loop(best)) >= 1.0:
        stable = stabilising_gain(lambda flat: rho(loop(flat)), lim, [g0.ravel(), best])
        if stable is not None:
            again = powell(stable)
            best = again if cost(again) < cost(best) else best
    return best.reshape(shape), loop(best)


def stabilising_gain(
    radius: Callable[[np.ndarray], float], lim: np.ndarray, starts: list[np.ndarray]
) -> np.ndarray | None:
    """A gain (flat, within ±lim) whose loop's spectral radius ``radius(g)`` is below 1, by
    Powell on the radius itself from each start, from 0 and from each corner of the box's
    free coordinates (those with lim > 0; at most 2⁶ corners), the smallest radius found first;
    None where none is below 1 (the answer of :func:`project`'s caller: the structure cannot
    stabilise the loop within the bound)."""
    from itertools import product

    from scipy.optimize import minimize

    free = np.nonzero(lim > 0)[0]
    candidates = [np.clip(s, -lim, lim) for s in starts] + [np.zeros_like(lim)]
    if 0 < free.size <= 6:
        for signs in product((-1.0, 1.0), repeat=free.size):
            g = np.zeros_like(lim)
            g[free] = 0.5 * lim[free] * np.array(signs)
            candidates.append(g)
    best, best_r = None, np.inf
    for g in candidates:
        res = minimize(
            radius,
            g,
            method="Powell",
            bounds=list(zip(-lim, lim, strict=True)),
            options={"xtol": 1e-6, "ftol": 1e-8, "maxfev": 4000},
        )
        if res.fun < best_r:
            best, best_r = res.x, float(res.fun)
        if best_r < 0.95:
            break
    return best if best_r < 1.0 else None
