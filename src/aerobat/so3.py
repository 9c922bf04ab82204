"""Rotations: SO(3) helpers for the compiled kernels (numba), R ∈ SO(3) as 3×3 arrays.

Conventions: ``R_WB`` maps body-frame vectors to the world frame; ``Ṙ_WB = R_WB [ω_B]×`` with
ω_B in the body frame; the state moves on SO(3) by the exponential map, never by adding
increments (DESIGN.md §4).
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np


@nb.njit(cache=True, error_model="numpy")
def hat(w):
    """[w]× (3, 3): the skew matrix with [w]× x = w × x."""
    out = np.zeros((3, 3))
    out[0, 1] = -w[2]
    out[0, 2] = w[1]
    out[1, 0] = w[2]
    out[1, 2] = -w[0]
    out[2, 0] = -w[1]
    out[2, 1] = w[0]
    return out


@nb.njit(cache=True, error_model="numpy")
def expm_so3(xi):
    """exp([ξ]×) (3, 3) by Rodrigues' formula, with its series near ξ = 0."""
    out = np.empty((3, 3))
    expm_so3_into(xi, out)
    return out


@nb.njit(cache=True, error_model="numpy")
def expm_so3_into(xi, out):
    """:func:`expm_so3` into out (3, 3): I + a [ξ]× + b [ξ]×², [ξ]×² = ξ ξᵀ − |ξ|² I."""
    x, y, z = xi[0], xi[1], xi[2]
    th2 = x * x + y * y + z * z
    if th2 < 1e-12:
        a = 1.0 - th2 / 6.0
        b = 0.5 - th2 / 24.0
    else:
        th = math.sqrt(th2)
        a = math.sin(th) / th
        b = (1.0 - math.cos(th)) / th2
    out[0, 0] = 1.0 + b * (x * x - th2)
    out[1, 1] = 1.0 + b * (y * y - th2)
    out[2, 2] = 1.0 + b * (z * z - th2)
    out[0, 1] = -a * z + b * x * y
    out[1, 0] = a * z + b * x * y
    out[0, 2] = a * y + b * x * z
    out[2, 0] = -a * y + b * x * z
    out[1, 2] = -a * x + b * y * z
    out[2, 1] = a * x + b * y * z


@nb.njit(cache=True, error_model="numpy")
def matmul3_into(a, b, out):
    """out = a b for (3, 3) arrays (out distinct from a and b), without a BLAS call."""
    for i in range(3):
        for j in range(3):
            out[i, j] = a[i, 0] * b[0, j] + a[i, 1] * b[1, j] + a[i, 2] * b[2, j]


@nb.njit(cache=True, error_model="numpy")
def dexpinv_body(xi, omega):
    """ξ̇ for R = R0 exp([ξ]×) moving with body rate ω (Ṙ = R[ω]×), to third order:
    ξ̇ = ω + ½ ξ × ω + (1/12) ξ × (ξ × ω) — enough for a fourth-order RKMK step."""
    out = np.empty(3)
    dexpinv_body_into(xi, omega, out)
    return out


@nb.njit(cache=True, error_model="numpy")
def dexpinv_body_into(xi, omega, out):
    """:func:`dexpinv_body` into out (3,)."""
    c0 = xi[1] * omega[2] - xi[2] * omega[1]
    c1 = xi[2] * omega[0] - xi[0] * omega[2]
    c2 = xi[0] * omega[1] - xi[1] * omega[0]
    out[0] = omega[0] + 0.5 * c0 + (xi[1] * c2 - xi[2] * c1) / 12.0
    out[1] = omega[1] + 0.5 * c1 + (xi[2] * c0 - xi[0] * c2) / 12.0
    out[2] = omega[2] + 0.5 * c2 + (xi[0] * c1 - xi[1] * c0) / 12.0


@nb.njit(cache=True, error_model="numpy")
def rot_x(phi):
    """R_x(φ): rotation by φ about the x axis."""
    c = math.cos(phi)
    s = math.sin(phi)
    out = np.zeros((3, 3))
    out[0, 0] = 1.0
    out[1, 1] = c
    out[1, 2] = -s
    out[2, 1] = s
    out[2, 2] = c
    return out


def rot_y(theta: float) -> np.ndarray:
    """R_y(θ) (numpy)."""
    c, s = math.cos(theta), math.sin(theta)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def pitch_of(r_wb: np.ndarray) -> np.ndarray:
    """Pitch θ_y (rad), positive nose-down: asin(−R_WB[2, 0]), the rotation about body y of the
    ZYX attitude (the lab's convention; research/aerobat-parameters.md §2.1).

    Works on (3, 3) or (N, 3, 3) arrays.
    """
    return np.arcsin(np.clip(-np.asarray(r_wb)[..., 2, 0], -1.0, 1.0))
