"""Quasi-steady strip aerodynamics (seed eqs. 14–19): the force on one flat-plate strip.

Each strip is a flat plate element with unit normal ``n`` and an in-plane axis ``t`` (the chord
for spanwise strips, the span for chordwise strips). With ``v_w = v_a − v_∞`` the strip's
velocity relative to the air (W)::

    v_n = v_w·n,  v_t = v_w·t,  v_r² = v_n² + v_t²                         (seed eq. 16)
    β = atan2(v_n, |v_t|)      (the lab's form; degrees in the fits)
    C_L(β) = sgn(β) C_L,fit(|β|),  C_D(β) = C_D,fit(|β|)                     (eq. 17, extended)
    C_L,fit = 0.225 + 1.58 sin(2.13 β − 7.2°),  C_D,fit = 1.92 − 1.55 cos(2.04 β − 9.82°)
    e_D = −(v_n n + v_t t)/v_r,  e_L = sgn(v_t)(v̂_n t − v̂_t n)   (sgn 0 = +1)
    df = ½ ρ v_r² dS (C_L e_L + C_D e_D)                                     (eq. 14)

so drag opposes the strip's motion through the air and lift is perpendicular to it, on the side
that resists the normal motion. The fits (Dickinson, Lehmann & Sane 1999) were measured for
β ≈ 0…90° and are neither odd nor even (research/aerobat-parameters.md §3): used as they stand at
negative β they would make a plate's force depend on which face we call its normal, and the
mirrored right wing would feel a side force in symmetric flapping. A flat plate has no preferred
face, so the fits are extended to negative β as a flat plate's are, C_L odd and C_D even: the
force is the same whichever way n points, and every β used lies in the measured 0…90°. The force
goes to zero with v_r² smoothly: below ``V_EPS`` it is exactly zero (no direction is defined).

The compiled code evaluates the fits as piecewise polynomials in tan(|β|/2) = |v_n|/(v_r + |v_t|),
equal to the formulas above to 1e-14 (:func:`coefficients_of_half_tan`), not by atan2, sin, cos.

The smooth model (``aero.model = "smooth"``, :func:`strip_force_components_smooth`)
-------------------------------------------------------------------------------------
The seed's force jumps where a strip's v_t or v_n changes sign: C_L(0) = 0.027 and
C_L(90°) = 0.101 under sgn(v_n) and sgn(v_t), and the point of action jumps by half a chord
from one quarter-chord point to the other (:mod:`aerobat.dynamics`). A map through a jump has
no derivative, so the wingbeat map's Newton and Floquet analysis need a differentiable variant.
With a width w (m/s) and the regularised |x| and sgn x

    A(x) = √(x² + w²),   S(x) = x / A(x),

the smooth model takes β_w = atan2(A(v_n), A(v_t)) in the fits, C_L = S(v_n) S(v_t) C_L,fit(β_w)
(the lift of e_L's sgn(v_t) and the odd extension's sgn(β) together), C_D = C_D,fit(β_w), and
puts the force at ½ (p_lead + p_trail) + ½ (p_lead − p_trail) S(v_t) along the strip's axis.
It is C^∞ away from v_r = 0 (C¹ there, as the seed), equal to the seed's wherever |v_n| and
|v_t| are large against w, and → the seed's as w → 0. Where the seed switches, it does what a
flat plate does (docs/stability.md): no lift in flow normal to the plate (90°) or along it (0°),
and the centre of pressure at mid-chord in normal flow, where Dickinson, Lehmann & Sane (1999)
measured it, moving towards the leading edge's quarter chord as the flow turns.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np
from numpy.polynomial import chebyshev

V_EPS = 1e-9  # m/s: below this relative speed the strip carries no force
DEG = math.pi / 180.0
BETA_ROUNDOFF = 1e-12  # rad


def _fit_lift(beta_rad):
    return 0.225 + 1.58 * np.sin((2.13 * beta_rad / DEG - 7.2) * DEG)


def _fit_drag(beta_rad):
    return 1.92 - 1.55 * np.cos((2.04 * beta_rad / DEG - 9.82) * DEG)


def lift_coefficient_fit(beta_rad: float) -> float:
    """C_L of seed eq. 17 as fitted (β in radians; the fit is in degrees), valid 0 ≤ β ≤ 90°."""
    return float(_fit_lift(beta_rad))


def drag_coefficient_fit(beta_rad: float) -> float:
    """C_D of seed eq. 17 as fitted (β in radians; the fit is in degrees), valid 0 ≤ β ≤ 90°."""
    return float(_fit_drag(beta_rad))


N_PIECES = 16
PIECE_DEGREE = 8  # coefficients_of_half_tan evaluates exactly this degree


def _piecewise_fit_table() -> np.ndarray:
    """Polynomials (N_PIECES, PIECE_DEGREE + 1, 2) of [C_L,fit, C_D,fit] in u = tan(β/2).

    0 ≤ β ≤ 90° is 0 ≤ u ≤ 1, cut into N_PIECES equal pieces; on piece j each fit is the
    Chebyshev interpolant of degree PIECE_DEGREE in x = 2 N_PIECES (u − u_j) ∈ [−1, 1] (u_j the
    piece's centre), stored as monomial coefficients in x (lowest first).
    β(u) = 2 atan(u) is analytic on [0, 1], and these reproduce both fits to 1e-14
    (tests/test_dynamics.py checks it on a dense grid).
    """
    table = np.empty((N_PIECES, PIECE_DEGREE + 1, 2))
    half = 0.5 / N_PIECES
    for j in range(N_PIECES):
        centre = (j + 0.5) / N_PIECES
        for col, fit in enumerate((_fit_lift, _fit_drag)):
            series = chebyshev.chebinterpolate(
                lambda x, fit=fit, centre=centre: fit(2.0 * np.arctan(centre + half * x)),
                PIECE_DEGREE,
            )
            table[j, :, col] = chebyshev.cheb2poly(series)
    return table


# a constant of the compiled code (numba freezes global arrays when it compiles)
_FIT_TABLE = _piecewise_fit_table()


@nb.njit(cache=True, error_model="numpy")
def coefficients_of_half_tan(u):
    """(C_L,fit, C_D,fit) at β = 2 atan(u), 0 ≤ u ≤ 1 (0 ≤ β ≤ 90°), from _FIT_TABLE.

    No atan, sin or cos: they were most of a strip's cost (docs/performance.md). The degree-8
    polynomials are evaluated by Estrin's scheme (pairs, then x², x⁴, x⁸), a shorter chain of
    dependent operations than Horner's.
    """
    j = int(u * N_PIECES)
    j = min(max(j, 0), N_PIECES - 1)
    x = (u - (j + 0.5) / N_PIECES) * (2.0 * N_PIECES)
    x2 = x * x
    x4 = x2 * x2
    c = _FIT_TABLE[j]
    out_l = 0.0
    out_d = 0.0
    for col in range(2):
        p01 = c[0, col] + x * c[1, col]
        p23 = c[2, col] + x * c[3, col]
        p45 = c[4, col] + x * c[5, col]
        p67 = c[6, col] + x * c[7, col]
        value = (p01 + x2 * p23) + x4 * ((p45 + x2 * p67) + x4 * c[8, col])
        if col == 0:
            out_l = value
        else:
            out_d = value
    return out_l, out_d


@nb.njit(cache=True, error_model="numpy")
def lift_coefficient(beta_rad):
    """C_L(β) for −90° ≤ β ≤ 90°: the fit, extended as an odd function (flat plate).

    |β| below BETA_ROUNDOFF counts as 0 (positive branch), so flow along the plate is not
    flipped by rounding in v_n."""
    c, _ = coefficients_of_half_tan(math.tan(0.5 * abs(beta_rad)))
    return c if beta_rad >= -BETA_ROUNDOFF else -c


@nb.njit(cache=True, error_model="numpy")
def drag_coefficient(beta_rad):
    """C_D(β) for −90° ≤ β ≤ 90°: the fit, extended as an even function (flat plate)."""
    _, c = coefficients_of_half_tan(math.tan(0.5 * abs(beta_rad)))
    return c


@nb.njit(cache=True, inline="always", error_model="numpy")
def strip_force_components(vn, vt, k_area):
    """The strip force as ``a t + b n`` from the relative velocity's components.

    Parameters
    ----------
    vn, vt : float
        v_w·n and v_w·t, m/s.
    k_area : float
        ½ ρ dS, kg/m.

    Returns
    -------
    a, b : float
        N: the force is a t + b n. With e_D = −(v_n n + v_t t)/v_r and
        e_L = sgn(v_t)(v_n t − v_t n)/v_r, q (C_L e_L + C_D e_D) is
        ½ ρ dS v_r (C_L sgn(v_t) (v_n t − v_t n) − C_D (v_n n + v_t t)).
    """
    vr2 = vn * vn + vt * vt
    still = vr2 < V_EPS * V_EPS
    vr = math.sqrt(vr2)
    avt = abs(vt)
    # tan(|β|/2) = |v_n| / (v_r + |v_t|), β = atan2(v_n, |v_t|); selects, not branches, so a
    # loop over strips vectorises (a still strip's quotient, maybe 0/0, is not used)
    u = 0.0 if still else abs(vn) / (vr + avt)
    cl, cd = coefficients_of_half_tan(u)
    if vn < -BETA_ROUNDOFF * avt:  # β < −BETA_ROUNDOFF: C_L is odd (tan β ≈ β there)
        cl = -cl
    if vt < 0.0:
        cl = -cl  # sgn(v_t) of e_L
    k_q = 0.0 if still else k_area * vr
    return k_q * (cl * vn - cd * vt), -k_q * (cl * vt + cd * vn)


@nb.njit(cache=True, inline="always", error_model="numpy")
def smooth_sign(x, w):
    """S(x) = x / √(x² + w²): sgn x regularised over the width w > 0 (module docstring)."""
    return x / math.sqrt(x * x + w * w)


@nb.njit(cache=True, inline="always", error_model="numpy")
def strip_force_components_smooth(vn, vt, k_area, w):
    """The smooth model's strip force as ``a t + b n`` (module docstring), width w > 0 (m/s).

    Parameters
    ----------
    vn, vt : float
        v_w·n and v_w·t, m/s.
    k_area : float
        ½ ρ dS, kg/m.
    w : float
        The switches' width, m/s (> 0).

    Returns
    -------
    a, b : float
        N, as :func:`strip_force_components`, with tan(β_w/2) = A_n / (√(A_n² + A_t²) + A_t)
        and C_L = S(v_n) S(v_t) C_L,fit(β_w). No selects: A ≥ w > 0, and a still strip's force
        is k v_r (…) = 0.
    """
    w2 = w * w
    a_n = math.sqrt(vn * vn + w2)
    a_t = math.sqrt(vt * vt + w2)
    u = a_n / (math.sqrt(a_n * a_n + a_t * a_t) + a_t)
    cl, cd = coefficients_of_half_tan(u)
    cl = cl * (vn / a_n) * (vt / a_t)
    k_q = k_area * math.sqrt(vn * vn + vt * vt)
    return k_q * (cl * vn - cd * vt), -k_q * (cl * vt + cd * vn)


@nb.njit(cache=True, error_model="numpy")
def strip_force(v_w, n, t, rho, area, out):
    """Add the lift and drag on one strip to ``out`` (3,), N, in the frame of the inputs.

    Parameters
    ----------
    v_w : (3,) array
        Strip velocity relative to the air, m/s.
    n, t : (3,) arrays
        Unit plate normal and unit in-plane axis (orthogonal).
    rho : float
        Air density, kg/m³.
    area : float
        Strip area dS, m².
    """
    vn = v_w[0] * n[0] + v_w[1] * n[1] + v_w[2] * n[2]
    vt = v_w[0] * t[0] + v_w[1] * t[1] + v_w[2] * t[2]
    a, b = strip_force_components(vn, vt, 0.5 * rho * area)
    for k in range(3):
        out[k] += a * t[k] + b * n[k]


def strip_force_np(v_w, n, t, rho, area) -> np.ndarray:
    """:func:`strip_force` returning a new (3,) array (for tests and notebooks)."""
    out = np.zeros(3)
    strip_force(np.asarray(v_w, float), np.asarray(n, float), np.asarray(t, float), rho, area, out)
    return out
