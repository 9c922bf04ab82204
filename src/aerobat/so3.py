"""Rotations: SO(3) helpers for the compiled kernels (numba), R ∈ SO(3) as 3×3 arrays.

Conventions: ``R_WB`` maps body-frame vectors to the world frame; ``Ṙ_WB = R_WB [ω_B]×`` with
ω_B in the body frame; the state moves on SO(3) by the exponential map, never by adding
increments (DESIGN.md §4).
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np


@nb.njit(cache=True)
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


@nb.njit(cache=True)
def expm_so3(xi):
    """exp([ξ]×) by Rodrigues' formula, with its series near ξ = 0."""
    th2 = xi[0] * xi[0] + xi[1] * xi[1] + xi[2] * xi[2]
    if th2 < 1e-12:
        a = 1.0 - th2 / 6.0
        b = 0.5 - th2 / 24.0
    else:
        th = math.sqrt(th2)
        a = math.sin(th) / th
        b = (1.0 - math.cos(th)) / th2
    k = hat(xi)
    return np.eye(3) + a * k + b * (k @ k)


@nb.njit(cache=True)
def dexpinv_body(xi, omega):
    """ξ̇ for R = R0 exp([ξ]×) moving with body rate ω (Ṙ = R[ω]×), to third order:
    ξ̇ = ω + ½ ξ × ω + (1/12) ξ × (ξ × ω) — enough for a fourth-order RKMK step."""
    c1 = np.cross(xi, omega)
    return omega + 0.5 * c1 + np.cross(xi, c1) / 12.0


@nb.njit(cache=True)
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
    """Pitch (rad): elevation of the body x axis above the horizontal, positive nose up.

    Works on (3, 3) or (N, 3, 3) arrays.
    """
    return np.arcsin(np.clip(np.asarray(r_wb)[..., 2, 0], -1.0, 1.0))
