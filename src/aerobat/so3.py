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


def rot_z(psi: float) -> np.ndarray:
    """R_z(ψ) (numpy)."""
    c, s = math.cos(psi), math.sin(psi)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


# ---------------------------------------------------------------------------------------------
# The body's attitude as angles: one home (STYLE.md, "One home per quantity")
#
# ZYX (yaw ψ, pitch θ, roll φ), R_WB = R_z(ψ) R_y(θ) R_x(φ), B: x forward, y left, z up:
#
#     pitch θ = asin(−R_WB[2, 0])                positive nose-down: a right-handed rotation
#                                                about body y (the seed's θ_y, the lab's
#                                                convention; research/aerobat-parameters.md §2.1)
#     roll  φ = atan2(R_WB[2, 1], R_WB[2, 2])    positive right wing down (about body x)
#     yaw   ψ = atan2(R_WB[1, 0], R_WB[0, 0])    positive nose to the left (about world z)
#
# θ ∈ [−π/2, π/2]: asin cannot tell a body pitched past 90° from an upright one (R_WB[2, 2] < 0
# tells). The kernel's control.pitch_angle and control.roll_angle evaluate the same formulas in
# its loop; these are bit for bit equal to them (tests/test_so3.py): both are numba calls of the
# C library's asin and atan2, where numpy's vectorised arcsin and arctan2 differ by an ulp.


@nb.njit(cache=True, error_model="numpy")
def _euler_zyx_into(r, out):
    """(ψ, θ, φ) of r (n, 3, 3) into out (n, 3), the kernel's expressions."""
    for i in range(r.shape[0]):
        out[i, 0] = math.atan2(r[i, 1, 0], r[i, 0, 0])
        out[i, 1] = math.asin(min(1.0, max(-1.0, -r[i, 2, 0])))
        out[i, 2] = math.atan2(r[i, 2, 1], r[i, 2, 2])


def euler_zyx(r_wb) -> tuple:
    """The ZYX angles (yaw ψ, pitch θ, roll φ), rad, with R_WB = R_z(ψ) R_y(θ) R_x(φ) (the
    conventions above).

    Parameters
    ----------
    r_wb : (..., 3, 3) array
        Body-to-world rotations.

    Returns
    -------
    yaw, pitch, roll : (...) arrays, or floats for one (3, 3) rotation
    """
    r = np.asarray(r_wb, dtype=float)
    if r.ndim < 2 or r.shape[-2:] != (3, 3):
        raise ValueError(f"R_WB needs shape (..., 3, 3); got {r.shape}")
    lead = r.shape[:-2]
    out = np.empty((math.prod(lead), 3))
    _euler_zyx_into(np.ascontiguousarray(r.reshape(-1, 3, 3)), out)
    out = out.reshape(*lead, 3)
    # a 0-d result as a float (np.float64), as the kernel's pitch of one rotation
    return tuple(out[..., k][()] for k in range(3))


def yaw_of(r_wb):
    """Yaw ψ (rad) of R_WB (..., 3, 3): atan2(R[1, 0], R[0, 0]) (:func:`euler_zyx`)."""
    return euler_zyx(r_wb)[0]


def pitch_of(r_wb):
    """Pitch θ_y (rad) of R_WB (..., 3, 3), positive nose-down: asin(−R_WB[2, 0]), the rotation
    about body y of the ZYX attitude (:func:`euler_zyx`; the kernel's control.pitch_angle)."""
    return euler_zyx(r_wb)[1]


def roll_of(r_wb):
    """Roll φ (rad) of R_WB (..., 3, 3), ZYX, positive right wing down: atan2(R[2, 1],
    R[2, 2]) (:func:`euler_zyx`; the kernel's control.roll_angle)."""
    return euler_zyx(r_wb)[2]


def rotation_zyx(yaw: float, pitch: float, roll: float) -> np.ndarray:
    """R_WB = R_z(ψ) R_y(θ) R_x(φ) (3, 3) of the ZYX angles (the inverse of :func:`euler_zyx`
    for |θ| < π/2)."""
    return rot_z(yaw) @ rot_y(pitch) @ rot_x(roll)
