"""Control laws of the seed (§IV): crank-speed and FDC PD loops, and the pitch stabiliser.

Pure functions of the state, evaluated inside the compiled loop at every RK stage::

    u_g = K_d1 (ω_ref − θ̇1)                                   (seed eq. 21, crank)
    u_p = K_p2 (l_ref − l) − K_d2 l̇                            (seed eq. 21, FDCs)
    l_ref = clip(l_ref,zp + K_c (θ_y,ref − θ_y), l_min, l_max)   (seed eq. 22, closed loop)

u_g and u_p are accelerations (rad/s², m/s²): the inputs u1 of the massless KS (seed eq. 4).
"""

from __future__ import annotations

import numba as nb
import numpy as np


@nb.njit(cache=True, error_model="numpy")
def crank_acceleration(kd1, omega_ref, crank_rate):
    """u_g (rad/s²) driving the crank speed to ω_ref (rad/s)."""
    return kd1 * (omega_ref - crank_rate)


@nb.njit(cache=True, error_model="numpy")
def fdc_reference(l_zp, k_c, l_min, l_max, pitch_ref, pitch, closed_loop, out=None):
    """l_ref (n_f,) m: constant (open loop) or the saturated pitch stabiliser (seed eq. 22).

    k_c is in m of FDC length per rad of pitch error. Written into out when given.
    """
    if out is None:
        out = np.empty_like(l_zp)
    out[:] = l_zp
    if closed_loop:
        for j in range(out.shape[0]):
            out[j] = min(max(l_zp[j] + k_c[j] * (pitch_ref - pitch), l_min[j]), l_max[j])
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
    )
