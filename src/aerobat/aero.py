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
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

V_EPS = 1e-9  # m/s: below this relative speed the strip carries no force
DEG = math.pi / 180.0
BETA_ROUNDOFF = 1e-12  # rad


@nb.njit(cache=True)
def lift_coefficient_fit(beta_rad):
    """C_L of seed eq. 17 as fitted (β in radians; the fit is in degrees), valid 0 ≤ β ≤ 90°."""
    return 0.225 + 1.58 * math.sin((2.13 * beta_rad / DEG - 7.2) * DEG)


@nb.njit(cache=True)
def drag_coefficient_fit(beta_rad):
    """C_D of seed eq. 17 as fitted (β in radians; the fit is in degrees), valid 0 ≤ β ≤ 90°."""
    return 1.92 - 1.55 * math.cos((2.04 * beta_rad / DEG - 9.82) * DEG)


@nb.njit(cache=True)
def lift_coefficient(beta_rad):
    """C_L(β) for −90° ≤ β ≤ 90°: the fit, extended as an odd function (flat plate).

    |β| below BETA_ROUNDOFF counts as 0 (positive branch), so flow along the plate is not
    flipped by rounding in v_n."""
    c = lift_coefficient_fit(abs(beta_rad))
    return c if beta_rad >= -BETA_ROUNDOFF else -c


@nb.njit(cache=True)
def drag_coefficient(beta_rad):
    """C_D(β) for −90° ≤ β ≤ 90°: the fit, extended as an even function (flat plate)."""
    return drag_coefficient_fit(abs(beta_rad))


@nb.njit(cache=True)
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
    vr2 = vn * vn + vt * vt
    if vr2 < V_EPS * V_EPS:
        return
    vr = math.sqrt(vr2)
    beta = math.atan2(vn, abs(vt))
    q = 0.5 * rho * vr2 * area
    cl = lift_coefficient(beta)
    cd = drag_coefficient(beta)
    s = 1.0 if vt >= 0.0 else -1.0
    for k in range(3):
        e_d = -(vn * n[k] + vt * t[k]) / vr
        e_l = s * (vn * t[k] - vt * n[k]) / vr
        out[k] += q * (cl * e_l + cd * e_d)


def strip_force_np(v_w, n, t, rho, area) -> np.ndarray:
    """:func:`strip_force` returning a new (3,) array (for tests and notebooks)."""
    out = np.zeros(3)
    strip_force(np.asarray(v_w, float), np.asarray(n, float), np.asarray(t, float), rho, area, out)
    return out
