"""Control laws of the seed (§IV): crank-speed and FDC PD loops, the pitch stabiliser, and
the attitude law (per-wing FDC references from an IMU's attitude; docs/attitude.md).

Pure functions of the state, evaluated inside the compiled loop at every RK stage::

    u_g = K_d1 (ω_ref − θ̇1)                                   (seed eq. 21, crank)
    u_p = K_p2 (l_ref − l) − K_d2 l̇                            (seed eq. 21, FDCs)
    l_ref = clip(l_ref,zp + K_c (θ_y,ref − θ_y), l_min, l_max)   (seed eq. 22, closed loop)
    l_ref,w = clip(l_ref,zp,w + K_w (e_ref − e), l_min, l_max)   (attitude law, wing w = L, R)

u_g and u_p are accelerations (rad/s², m/s²): the inputs u1 of the massless KS (seed eq. 4).
The attitude law's measurements are what an IMU with a heading reference (a magnetometer)
gives: e = [φ, θ_y, p, q, r, ψ], the ZYX roll, pitch and heading of R_WB (φ positive right
wing down, θ_y positive nose-down, ψ positive nose left) and the body rates ω_B = [p, q, r]
(B: x forward, y left, z up), with e_ref = [φ_ref, θ_y,ref, 0, 0, r_ref, ψ_ref]; the heading
error ψ_ref − ψ is wrapped into [−π, π). K_w (n_f × 6) is wing w's block of the (2 n_f × 6)
gain K. The seed's pitch law is the special case K_L = K_R = [0, K_c, 0, 0, 0, 0] with
l_ref,zp alike on both wings: its pitch term is added first, so the two give the same numbers
bit for bit (tests/test_attitude.py); the heading term is added last, so a law without a
heading column flies as it did before the column existed, bit for bit.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from aerobat.dynamics import (
    ATT_HEADING,
    ATT_PITCH,
    ATT_PITCH_RATE,
    ATT_ROLL,
    ATT_ROLL_RATE,
    ATT_YAW_RATE,
    CTRL_ATTITUDE,
    CTRL_OPEN,
    FDC_K,
    FDC_KC,
    FDC_MAX,
    FDC_MIN,
    FDC_ZP,
    FDC_ZP_R,
    N_ATT,
    S_HEADING_REF,
    S_PITCH_REF,
    S_ROLL_REF,
    S_YAW_RATE_REF,
)


@nb.njit(cache=True, error_model="numpy")
def pitch_angle(r_wb):
    """Pitch θ_y (rad), positive nose-down: the rotation about body y (right-handed, z up) of the
    ZYX attitude, θ_y = asin(−R_WB[2, 0]) (the lab's convention, docs/model.md)."""
    return math.asin(min(1.0, max(-1.0, -r_wb[2, 0])))


@nb.njit(cache=True, error_model="numpy")
def roll_angle(r_wb):
    """Roll φ (rad) of the ZYX attitude R_WB = R_z(ψ) R_y(θ) R_x(φ): φ = atan2(R[2, 1], R[2, 2]),
    positive when the right wing is down (a rotation about body x, forward)."""
    return math.atan2(r_wb[2, 1], r_wb[2, 2])


@nb.njit(cache=True, error_model="numpy")
def yaw_angle(r_wb):
    """Heading ψ (rad) of the ZYX attitude R_WB = R_z(ψ) R_y(θ) R_x(φ): ψ = atan2(R[1, 0],
    R[0, 0]), positive nose left (about W z, up)."""
    return math.atan2(r_wb[1, 0], r_wb[0, 0])


@nb.njit(cache=True, error_model="numpy")
def wrap_angle(a):
    """a (rad) wrapped into [−π, π): a heading error takes the short way round."""
    return a - 2.0 * math.pi * math.floor((a + math.pi) / (2.0 * math.pi))


@nb.njit(cache=True, error_model="numpy")
def crank_acceleration(kd1, omega_ref, crank_rate):
    """u_g (rad/s²) driving the crank speed to ω_ref (rad/s)."""
    return kd1 * (omega_ref - crank_rate)


@nb.njit(cache=True, error_model="numpy")
def fdc_reference(l_zp, k_c, l_min, l_max, pitch_ref, pitch, closed_loop, out):
    """l_ref (n_f,) m: constant (open loop) or the saturated pitch stabiliser (seed eq. 22),
    written into out (n_f,) and returned.

    k_c is in m of FDC length per rad of pitch error.
    """
    out[:] = l_zp
    if closed_loop:
        for j in range(out.shape[0]):
            out[j] = min(max(l_zp[j] + k_c[j] * (pitch_ref - pitch), l_min[j]), l_max[j])
    return out


@nb.njit(cache=True, error_model="numpy")
def fdc_references(fdc, s, mode, r_wb, omega_b, out):
    """Each wing's l_ref (m) into out (2, n_f): row 0 the left wing, 1 the right.

    Parameters
    ----------
    fdc : (N_FDC_ROWS, n_f) array
        Model.fdc (:mod:`aerobat.dynamics`: l_ref,zp, K_c, bounds, the right wing's l_ref,zp,
        the attitude gain K in m per rad or per rad/s).
    s : (N_S,) array
        Model.s (the references θ_y,ref, φ_ref, r_ref).
    mode : int
        ``CTRL_OPEN`` (l_ref,zp on both wings), ``CTRL_PITCH`` (seed eq. 22, both wings
        alike) or ``CTRL_ATTITUDE`` (per wing, module docstring).
    r_wb : (3, 3) array
    omega_b : (3,) array
        Body rates, rad/s, B.
    """
    n_f = out.shape[1]
    if mode == CTRL_ATTITUDE:
        e_roll = s[S_ROLL_REF] - roll_angle(r_wb)
        e_pitch = s[S_PITCH_REF] - pitch_angle(r_wb)
        e_p = -omega_b[0]
        e_q = -omega_b[1]
        e_r = s[S_YAW_RATE_REF] - omega_b[2]
        e_psi = wrap_angle(s[S_HEADING_REF] - yaw_angle(r_wb))
        for side in range(2):
            zp = FDC_ZP if side == 0 else FDC_ZP_R
            k = FDC_K + side * N_ATT
            for j in range(n_f):
                # the pitch term first: with the other gains zero this is seed eq. 22 exactly
                l_w = fdc[zp, j] + fdc[k + ATT_PITCH, j] * e_pitch
                l_w += fdc[k + ATT_ROLL, j] * e_roll
                l_w += fdc[k + ATT_ROLL_RATE, j] * e_p
                l_w += fdc[k + ATT_PITCH_RATE, j] * e_q
                l_w += fdc[k + ATT_YAW_RATE, j] * e_r
                l_w += fdc[k + ATT_HEADING, j] * e_psi  # last: 0 gain, the same sum bit for bit
                out[side, j] = min(max(l_w, fdc[FDC_MIN, j]), fdc[FDC_MAX, j])
        return out
    fdc_reference(
        fdc[FDC_ZP],
        fdc[FDC_KC],
        fdc[FDC_MIN],
        fdc[FDC_MAX],
        s[S_PITCH_REF],
        pitch_angle(r_wb),
        mode != CTRL_OPEN,
        out[0],
    )
    for j in range(n_f):  # one pitch: both wings alike
        out[1, j] = out[0, j]
    return out


@nb.njit(cache=True, error_model="numpy")
def fdc_acceleration(kp2, kd2, l_ref, length, rate):
    """u_p (m/s²) tracking l_ref with a PD law: one FDC (floats) or all of them ((n_f,) arrays)."""
    return kp2 * (l_ref - length) - kd2 * rate


def fdc_reference_np(l_zp, k_c, l_min, l_max, pitch_ref, pitch, closed_loop) -> np.ndarray:
    """:func:`fdc_reference` on numpy inputs (tests and notebooks)."""
    return fdc_reference(
        np.asarray(l_zp, float),
        np.asarray(k_c, float),
        np.asarray(l_min, float),
        np.asarray(l_max, float),
        float(pitch_ref),
        float(pitch),
        bool(closed_loop),
        np.empty(len(l_zp)),
    )
