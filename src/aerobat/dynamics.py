"""The massed subsystem (seed §III-B, III-C): body, humeri and radii, rods, springs, aero.

docs/model.md states the model precisely; this module is its compiled form. In short::

    M2(q2) v̇ + h2(q2, v) = Q_joint + Q_rod + Q_aero                            (seed eq. 10)
    v = [θ̇sL, θ̇eL, θ̇sR, θ̇eR, ẋ_B (W), ω_B (B)],   Ṙ_WB = R_WB [ω_B]×

            z_B                 left wing (σ = +1), the right one mirrored y → −y
            |     shoulder  elbow
            |        o--------o--------------o tip       humerus H, radius R: flat plates
      CoM   +--- y_B  (KS plane at x = x_ks)          whose membranes straddle the bones
                                                      (aerobat.planform)

M2 and h2 are Kane's form of the seed's Lagrangian (the SO(3) body equation, eq. 8): for every
body i, M2 = Σ m J_vᵀ J_v + J_ωᵀ I^B J_ω and h2 = Σ m J_vᵀ (a⁰ − g) + J_ωᵀ (I^B α⁰ + ω × I^B ω),
with a⁰, α⁰ the accelerations at v̇ = 0. Everything is numba on a :class:`Model` of flat arrays.

The stage functions called at every state evaluation take the Model's arrays they read
(``s``, ``vec``, ``inertia``, ``ints``, ``strips``) and their work arrays, not the Model and a
:class:`Scratch`, and hold 3-vectors in tuples, not rows of a work array: numba counts a
reference to every array of a call's arguments and every view it makes. The rollout runs them
on borrowed views (:mod:`aerobat._borrow`), whose counts are a null test instead of an atomic
operation; fewer arrays still means fewer calls (docs/performance.md).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numba as nb
import numpy as np

from aerobat.aero import smooth_sign, strip_force_components, strip_force_components_smooth
from aerobat.linkage import PackedLinkage, point_kinematics

# scalar parameters: indices into Model.s
S_G, S_RHO, S_M_BODY, S_M_HUM, S_M_RAD = 0, 1, 2, 3, 4
S_KS_DET_SIGN = 5  # sign of det(J_d) on the design's branch (integrate.solve_ks)
S_X_KS = 6
S_ROD_L0_H, S_ROD_L0_R, S_ROD_K_H, S_ROD_K_R, S_ROD_B_H, S_ROD_B_R = 7, 8, 9, 10, 11, 12
S_K_S, S_B_S, S_TH0_S, S_K_E, S_B_E, S_TH0_E = 13, 14, 15, 16, 17, 18
S_KD1, S_KP2, S_KD2, S_OMEGA_REF, S_PITCH_REF = 19, 20, 21, 22, 23
S_AERO_SCALE, S_ROD_LIMIT = 24, 25
S_AERO_SMOOTH_W = 26  # m/s: the smooth strip model's width; 0 the seed's model (aerobat.aero)
S_ROLL_REF, S_YAW_RATE_REF = 27, 28  # the attitude law's φ_ref (rad) and r_ref (rad/s)
S_HEADING_REF = 29  # the attitude law's ψ_ref (rad): the heading it holds
N_S = 30
# vector parameters: rows of Model.vec (left side, segment frames unless noted)
V_P_SHOULDER = 0  # shoulder in B
V_L_ELBOW = 1  # elbow in the humerus frame
V_L_TIP = 2  # tip in the radius frame
V_C_HUM = 3  # humerus CoM in the humerus frame
V_C_RAD = 4  # radius CoM in the radius frame
V_Q_ROD_H = 5  # massed rod point on the humerus
V_Q_ROD_R = 6  # massed rod point on the radius
V_V_INF = 7  # true wind, W
N_V = 8
# inertia matrices: Model.inertia[k]
I_BODY, I_HUM, I_RAD = 0, 1, 2
# integer parameters: Model.ints
N_SPAN, N_CHORD, F_AERO, F_CHORDWISE, F_CLOSED_LOOP, F_GRAVITY = 0, 1, 2, 3, 4, 5
ROD_PT_H, ROD_PT_R = 6, 7  # packed KS point indices of the rod joints
F_MIRROR = 8  # allow the mirror-symmetric fast path (integrate.state_derivative)
F_CLAMP = 9  # the body clamped (a load cell): its six degrees of freedom removed
N_INT = 10
# values of ints[F_CLOSED_LOOP]: the FDC-reference law (aerobat.control.fdc_references)
CTRL_OPEN, CTRL_PITCH, CTRL_ATTITUDE = 0, 1, 2
# the attitude law's measurements e (an IMU's attitude and body rates), in this order
ATT_ROLL, ATT_PITCH, ATT_ROLL_RATE, ATT_PITCH_RATE, ATT_YAW_RATE = 0, 1, 2, 3, 4
ATT_HEADING = 5  # the heading ψ (ZYX yaw), last: a zero heading gain leaves the sum bit for bit
N_ATT = 6
# rows of Model.fdc (columns: the FDCs): l_ref,zp (both wings in open loop and the pitch law;
# the left wing's in the attitude law), K_c (m/rad), the bounds, the right wing's l_ref,zp (the
# attitude law), then the attitude gain K: N_ATT rows for the left wing's FDCs (row FDC_K + i:
# m per unit of measurement i), N_ATT for the right's (FDC_K + N_ATT + i)
FDC_ZP, FDC_KC, FDC_MIN, FDC_MAX, FDC_ZP_R = 0, 1, 2, 3, 4
FDC_K = 5
N_FDC_ROWS = FDC_K + 2 * N_ATT
# Model.strips[family, field, i] (aerobat.planform): families: the humerus's and the radius's
# spanwise strips, the radius's chordwise strips; fields of a spanwise strip: its span fraction,
# its chord offset x (m) when the leading edge leads (v_t ≥ 0) and when the trailing edge leads,
# ½ ρ dS (kg/m, times the aero scale); of a chordwise strip: its chord offset x (m), its span
# fraction when the tip leads (v_s ≥ 0) and when the pivot end leads, ½ ρ dS
STRIPS_HUM, STRIPS_RAD, STRIPS_CHORD = 0, 1, 2
ST_AT, ST_LEAD, ST_TRAIL, ST_K = 0, 1, 2, 3

# state vector y (R_WB is carried beside it): n_f FDCs per side
Y_X = 0  # x_B (3)
Y_TH = 3  # θsL, θeL, θsR, θeR
Y_V = 7  # v (10): θ̇ (4), ẋ_B (3), ω_B (3)
Y_CRANK = 17  # crank angle, left and right
Y_CRANK_RATE = 19
Y_FDC = 21  # l (2 × n_f), then l̇ (2 × n_f)
# the blocks of v inside y, for Python code that reads the state (aerobat.sim's accessors);
# the kernel indexes v itself
Y_THETA_DOT = Y_V  # θ̇sL, θ̇eL, θ̇sR, θ̇eR (4), rad/s
Y_XDOT = Y_V + 4  # ẋ_B (3), m/s, W
Y_OMEGA = Y_V + 7  # ω_B (3), rad/s, B


def n_state(n_f: int) -> int:
    """Length of the state vector y for n_f FDCs per side."""
    return Y_FDC + 4 * n_f


class Model(NamedTuple):
    """Packed model parameters for the compiled kernel (SI units)."""

    ks: PackedLinkage  # the massless KS of one (left) wing
    s: np.ndarray  # (N_S,) scalars
    vec: np.ndarray  # (N_V, 3)
    inertia: np.ndarray  # (3, 3, 3) body (B), humerus and radius (segment frames)
    fdc: np.ndarray  # (N_FDC_ROWS, n_f): l_ref,zp, K_c (m/rad), l_min, l_max, l_ref,zp right, K
    ints: np.ndarray  # (N_INT,)
    strips: np.ndarray  # (3, 4, max(n_span, n_chord)): STRIPS_*, ST_*


class Scratch(NamedTuple):
    """Work arrays of one state evaluation (:func:`new_scratch`): the compiled loop allocates
    them once per rollout, not at every RK stage. ``trig`` is the caller's: the stage functions
    read the segment angles' cos and sin from it (:func:`segment_trig`)."""

    trig: np.ndarray  # (2, 2, 2)
    mass: np.ndarray  # (10, 10)
    bias: np.ndarray  # (10,)
    q: np.ndarray  # (10,) generalised forces
    work_m: np.ndarray  # (7, 3) mass matrix
    work_r: np.ndarray  # (4, 3) rods
    work_a: np.ndarray  # (22, 3) strips (8 rows), sim.observe (20)
    total: np.ndarray  # (3,) aero force, W
    strip_f: np.ndarray  # (3, n_strips): one segment's strip forces a, b and offsets (aero_forces)


@nb.njit(cache=True, error_model="numpy")
def new_scratch(n_strips):
    """The work arrays for a Model whose ``strips`` hold up to n_strips strips per family."""
    return Scratch(
        np.empty((2, 2, 2)),
        np.empty((10, 10)),
        np.empty(10),
        np.empty(10),
        np.empty((7, 3)),
        np.empty((4, 3)),
        np.empty((22, 3)),
        np.empty(3),
        np.empty((3, n_strips)),
    )


# the wing sides and the count of both as numpy scalars, for passing to compiled functions: a
# plain constant (0, 1, 2) is typed Literal[int] and numba compiles a second copy of the callee
# (and of everything it calls) beside the int64 one the kernel's variables use
LEFT = np.int64(0)
RIGHT = np.int64(1)
BOTH = np.int64(2)

STATUS_OK = 0
STATUS_NAN = 1
STATUS_KS = 2
STATUS_ROD = 3
STATUS_BRANCH = 4  # the KS assembly changed branch (crossed a lock/toggle point)


@nb.njit(cache=True, error_model="numpy")
def segment_trig(theta, out):
    """cos and sin of every segment's rotation about x into out (2 sides, 2 segments, 2):
    φ_H = σ θs and φ_R = σ (θs + θe), σ = +1 left, −1 right. Computed once per evaluation and
    shared by the mass matrix, rods and strips."""
    for side in range(2):
        sigma = 1.0 if side == 0 else -1.0
        phi_h = sigma * theta[2 * side]
        phi_r = sigma * (theta[2 * side] + theta[2 * side + 1])
        out[side, 0, 0] = math.cos(phi_h)
        out[side, 0, 1] = math.sin(phi_h)
        out[side, 1, 0] = math.cos(phi_r)
        out[side, 1, 1] = math.sin(phi_r)


@nb.njit(cache=True, error_model="numpy")
def segment_point_trig(vec, side, seg, trig, thetad, c0, c1, c2, kin):
    """A point fixed on a segment: its place in B and derivatives by the side's joint angles.

    Parameters
    ----------
    vec : (N_V, 3) array
        Model.vec (the shoulder and the elbow).
    side : int
        0 left (σ = +1), 1 right (σ = −1).
    seg : int
        0 humerus, 1 radius.
    trig : (2, 2, 2) array
        :func:`segment_trig` of the joint angles [θsL, θeL, θsR, θeR].
    thetad : (4,) array
        The joint rates, rad/s.
    c0, c1, c2 : float
        The point in its (left) segment frame, m (scalars, not a row view: see the module
        docstring).
    kin : (4, 3) array
        Written with r (B), ∂r/∂θs, ∂r/∂θe (B) and r̈ at θ̈ = 0 (B, relative to the body).

    Notes
    -----
    With M_σ = diag(1, σ, 1): r = M_σ p_S + R_x(σθs) M_σ a + R_x(σ(θs+θe)) M_σ b, where
    (a, b) = (c, 0) on the humerus and (l_E, c) on the radius. All rotations are about parallel
    x axes, so ∂/∂φ R_x(φ)v = e_x × R_x(φ)v and d²/dt² R_x(φ)v = −φ̇² (0, v_y, v_z) at φ̈ = 0.
    """
    sigma = 1.0 if side == 0 else -1.0
    tsd = thetad[2 * side]
    ted = thetad[2 * side + 1]
    if seg == 0:
        a1 = sigma * c1
        a2 = c2
        b1 = 0.0
        b2 = 0.0
        a0 = c0
    else:
        a1 = sigma * vec[V_L_ELBOW, 1]
        a2 = vec[V_L_ELBOW, 2]
        a0 = vec[V_L_ELBOW, 0] + c0
        b1 = sigma * c1
        b2 = c2
    ch = trig[side, 0, 0]
    sh = trig[side, 0, 1]
    cr = trig[side, 1, 0]
    sr = trig[side, 1, 1]
    ay = ch * a1 - sh * a2
    az = sh * a1 + ch * a2
    by = cr * b1 - sr * b2
    bz = sr * b1 + cr * b2
    kin[0, 0] = vec[V_P_SHOULDER, 0] + a0
    kin[0, 1] = sigma * vec[V_P_SHOULDER, 1] + ay + by
    kin[0, 2] = vec[V_P_SHOULDER, 2] + az + bz
    # e_x × v = (0, −v_z, v_y)
    kin[1, 0] = 0.0
    kin[1, 1] = -sigma * (az + bz)
    kin[1, 2] = sigma * (ay + by)
    kin[2, 0] = 0.0
    kin[2, 1] = -sigma * bz
    kin[2, 2] = sigma * by
    w_b = tsd + ted
    kin[3, 0] = 0.0
    kin[3, 1] = -tsd * tsd * ay - w_b * w_b * by
    kin[3, 2] = -tsd * tsd * az - w_b * w_b * bz


@nb.njit(cache=True, error_model="numpy")
def _cross(a, b):
    """a × b for 3-tuples, as a 3-tuple."""
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


@nb.njit(cache=True, error_model="numpy")
def point_velocity(r_wb, v, side, kin):
    """W velocity of a segment point, ẋ_B + R (ω × r + ṙ), as a 3-tuple: v (10,) the state's
    velocities, kin from :func:`segment_point_trig`."""
    tsd = v[2 * side]
    ted = v[2 * side + 1]
    r0, r1, r2 = kin[0, 0], kin[0, 1], kin[0, 2]
    # ω_B = v[7:10]
    u0 = v[8] * r2 - v[9] * r1 + kin[1, 0] * tsd + kin[2, 0] * ted
    u1 = v[9] * r0 - v[7] * r2 + kin[1, 1] * tsd + kin[2, 1] * ted
    u2 = v[7] * r1 - v[8] * r0 + kin[1, 2] * tsd + kin[2, 2] * ted
    return (
        v[4] + r_wb[0, 0] * u0 + r_wb[0, 1] * u1 + r_wb[0, 2] * u2,
        v[5] + r_wb[1, 0] * u0 + r_wb[1, 1] * u1 + r_wb[1, 2] * u2,
        v[6] + r_wb[2, 0] * u0 + r_wb[2, 1] * u1 + r_wb[2, 2] * u2,
    )


@nb.njit(cache=True, error_model="numpy")
def segment_inertia_into(inertia, side, seg, trig, out):
    """A segment's inertia about its CoM in B, R_x(φ) M_σ I M_σ R_x(φ)ᵀ, into out (3, 3), from
    Model.inertia and :func:`segment_trig`."""
    sigma = 1.0 if side == 0 else -1.0
    i_s = inertia[I_HUM + seg]
    c = trig[side, seg, 0]
    s = trig[side, seg, 1]
    # M_σ I M_σ flips the sign of the xy and yz products
    i00 = i_s[0, 0]
    i01 = sigma * i_s[0, 1]
    i02 = i_s[0, 2]
    i11 = i_s[1, 1]
    i12 = sigma * i_s[1, 2]
    i22 = i_s[2, 2]
    out[0, 0] = i00
    out[0, 1] = out[1, 0] = c * i01 - s * i02
    out[0, 2] = out[2, 0] = s * i01 + c * i02
    out[1, 1] = c * c * i11 - 2 * c * s * i12 + s * s * i22
    out[2, 2] = s * s * i11 + 2 * c * s * i12 + c * c * i22
    out[1, 2] = out[2, 1] = c * s * (i11 - i22) + (c * c - s * s) * i12


@nb.njit(cache=True, error_model="numpy")
def mass_matrix_and_bias(
    s, vec, inertia, ints, v, r_wb, n_sides, side_weight, trig, work, mass, bias
):
    """M2 (10, 10) and h2 (10,) of seed eq. 10 (docs/model.md), written into (and returned as)
    mass and bias.

    s, vec, inertia and ints are the Model's; trig is :func:`segment_trig` of the joint angles
    and work (7, 3) scratch (a :class:`Scratch`'s ``trig``, ``work_m``, ``mass``, ``bias``).
    The velocities v (10,) are the state's (rad/s, m/s in W, rad/s in B). n_sides = 1 with
    side_weight = 2 gives the body plus twice the left wing: what the mirror-symmetric
    fast path projects (integrate.state_derivative)."""
    mass[:, :] = 0.0
    bias[:] = 0.0
    thetad = v[0:4]
    # 3-vectors as tuples, not rows of work: a row view costs an incref and a decref
    omega = (v[7], v[8], v[9])
    g_z = -s[S_G] if ints[F_GRAVITY] != 0 else 0.0
    # the body: J_v = [0 | I | 0], J_ω = [0 | 0 | I]
    mb = s[S_M_BODY]
    for k in range(3):
        mass[4 + k, 4 + k] += mb
    bias[6] += -mb * g_z
    kin = work[0:4]
    i_b = work[4:7]
    iw = (
        inertia[I_BODY, 0, 0] * omega[0]
        + inertia[I_BODY, 0, 1] * omega[1]
        + inertia[I_BODY, 0, 2] * omega[2],
        inertia[I_BODY, 1, 0] * omega[0]
        + inertia[I_BODY, 1, 1] * omega[1]
        + inertia[I_BODY, 1, 2] * omega[2],
        inertia[I_BODY, 2, 0] * omega[0]
        + inertia[I_BODY, 2, 1] * omega[1]
        + inertia[I_BODY, 2, 2] * omega[2],
    )
    gyro = _cross(omega, iw)
    for a in range(3):
        for b in range(3):
            mass[7 + a, 7 + b] += inertia[I_BODY, a, b]
        bias[7 + a] += gyro[a]
    for side in range(n_sides):
        sigma = 1.0 if side == 0 else -1.0
        for seg in range(2):
            mass_i = side_weight * s[S_M_HUM + seg]
            c = V_C_HUM + seg
            segment_point_trig(vec, side, seg, trig, thetad, vec[c, 0], vec[c, 1], vec[c, 2], kin)
            r = (kin[0, 0], kin[0, 1], kin[0, 2])
            rd = (
                kin[1, 0] * thetad[2 * side] + kin[2, 0] * thetad[2 * side + 1],
                kin[1, 1] * thetad[2 * side] + kin[2, 1] * thetad[2 * side + 1],
                kin[1, 2] * thetad[2 * side] + kin[2, 2] * thetad[2 * side + 1],
            )
            # a⁰ − g in B: ω × (ω × r) + 2 ω × ṙ + r̈⁰ − Rᵀ g
            t2 = _cross(omega, _cross(omega, r))
            t1 = _cross(omega, rd)
            acc_b = (
                t2[0] + 2.0 * t1[0] + kin[3, 0] - r_wb[2, 0] * g_z,
                t2[1] + 2.0 * t1[1] + kin[3, 1] - r_wb[2, 1] * g_z,
                t2[2] + 2.0 * t1[2] + kin[3, 2] - r_wb[2, 2] * g_z,
            )
            # J_v = [R d_s, R d_e | I | −R [r]×] (d = ∂r/∂θ in B), so m J_vᵀ J_v and
            # m J_vᵀ (a⁰ − g) by blocks: θθ d_a·d_b, θx R d_a, θω r × d_a, xx I, xω −R [r]×,
            # ωω |r|² I − r rᵀ; bias θ d_a·a_B, x R a_B, ω r × a_B
            for ja in range(2):
                ca = 2 * side + ja
                d_a = (kin[1 + ja, 0], kin[1 + ja, 1], kin[1 + ja, 2])
                bias[ca] += mass_i * (d_a[0] * acc_b[0] + d_a[1] * acc_b[1] + d_a[2] * acc_b[2])
                for jb in range(2):
                    mass[ca, 2 * side + jb] += mass_i * (
                        d_a[0] * kin[1 + jb, 0] + d_a[1] * kin[1 + jb, 1] + d_a[2] * kin[1 + jb, 2]
                    )
                for k in range(3):
                    rda = r_wb[k, 0] * d_a[0] + r_wb[k, 1] * d_a[1] + r_wb[k, 2] * d_a[2]
                    mass[ca, 4 + k] += mass_i * rda
                    mass[4 + k, ca] += mass_i * rda
                a0 = _cross(r, d_a)
                for k in range(3):
                    mass[ca, 7 + k] += mass_i * a0[k]
                    mass[7 + k, ca] += mass_i * a0[k]
            for k in range(3):
                mass[4 + k, 4 + k] += mass_i
                bias[4 + k] += mass_i * (
                    r_wb[k, 0] * acc_b[0] + r_wb[k, 1] * acc_b[1] + r_wb[k, 2] * acc_b[2]
                )
                # column j of −R [r]× is R (e_j × r)
                x0 = -r_wb[k, 1] * r[2] + r_wb[k, 2] * r[1]
                x1 = r_wb[k, 0] * r[2] - r_wb[k, 2] * r[0]
                x2 = -r_wb[k, 0] * r[1] + r_wb[k, 1] * r[0]
                mass[4 + k, 7] += mass_i * x0
                mass[7, 4 + k] += mass_i * x0
                mass[4 + k, 8] += mass_i * x1
                mass[8, 4 + k] += mass_i * x1
                mass[4 + k, 9] += mass_i * x2
                mass[9, 4 + k] += mass_i * x2
            r2 = r[0] * r[0] + r[1] * r[1] + r[2] * r[2]
            a0 = _cross(r, acc_b)
            for a in range(3):
                bias[7 + a] += mass_i * a0[a]
                for b in range(3):
                    mass[7 + a, 7 + b] += mass_i * ((r2 if a == b else 0.0) - r[a] * r[b])
            # angular: ω_i = ω_B + Ω e_x, J_ω = [σ e_x in θ columns | 0 | I]
            big_omega = sigma * (thetad[2 * side] + (thetad[2 * side + 1] if seg == 1 else 0.0))
            segment_inertia_into(inertia, side, seg, trig, i_b)
            for a in range(3):
                for b in range(3):
                    i_b[a, b] *= side_weight
            w_i = (omega[0] + big_omega, omega[1], omega[2])
            iw = (
                i_b[0, 0] * w_i[0] + i_b[0, 1] * omega[1] + i_b[0, 2] * omega[2],
                i_b[1, 0] * w_i[0] + i_b[1, 1] * omega[1] + i_b[1, 2] * omega[2],
                i_b[2, 0] * w_i[0] + i_b[2, 1] * omega[1] + i_b[2, 2] * omega[2],
            )
            t1 = _cross(w_i, iw)
            # α⁰ = ω_B × (Ω e_x) = (0, ω_z Ω, −ω_y Ω)
            al1 = omega[2] * big_omega
            al2 = -omega[1] * big_omega
            tau = (
                i_b[0, 1] * al1 + i_b[0, 2] * al2 + t1[0],
                i_b[1, 1] * al1 + i_b[1, 2] * al2 + t1[1],
                i_b[2, 1] * al1 + i_b[2, 2] * al2 + t1[2],
            )
            n_th = 2 if seg == 1 else 1
            for a in range(3):
                bias[7 + a] += tau[a]
                for b in range(3):
                    mass[7 + a, 7 + b] += i_b[a, b]
            for ja in range(n_th):
                ca = 2 * side + ja
                bias[ca] += sigma * tau[0]
                for b in range(3):
                    mass[ca, 7 + b] += sigma * i_b[0, b]
                    mass[7 + b, ca] += sigma * i_b[b, 0]
                for jb in range(n_th):
                    mass[ca, 2 * side + jb] += i_b[0, 0]
    return mass, bias


@nb.njit(cache=True, error_model="numpy")
def joint_forces(s, theta, thetad, n_sides, q):
    """Q_joint (10,) into (and returned as) q: shoulder and elbow torsion spring-dampers (seed
    u_i) of the first n_sides sides; s is Model.s."""
    q[:] = 0.0
    for side in range(n_sides):
        q[2 * side] = -(s[S_K_S] * (theta[2 * side] - s[S_TH0_S]) + s[S_B_S] * thetad[2 * side])
        q[2 * side + 1] = -(
            s[S_K_E] * (theta[2 * side + 1] - s[S_TH0_E]) + s[S_B_E] * thetad[2 * side + 1]
        )
    return q


@nb.njit(cache=True, error_model="numpy")
def ks_rod_points(ks, s, ints, q1, qd1, side, zero, tmp, out):
    """The KS rod joints of one side in B: positions and velocities relative to B (2, 2, 3),
    written into out.

    ks, s and ints are the Model's; zero (n_q,) holds zeros (q̈1, not needed) and tmp (3, 2) is
    scratch."""
    sigma = 1.0 if side == 0 else -1.0
    out[:, :, :] = 0.0
    for rod in range(2):
        point_kinematics(ks, q1, qd1, zero, ints[ROD_PT_H + rod], tmp)
        out[rod, 0, 0] = s[S_X_KS]
        out[rod, 0, 1] = sigma * tmp[0, 0]
        out[rod, 0, 2] = tmp[0, 1]
        out[rod, 1, 1] = sigma * tmp[1, 0]
        out[rod, 1, 2] = tmp[1, 1]
    return out


@nb.njit(cache=True, error_model="numpy")
def rod_forces(s, vec, v, r_wb, ks_pts, q_out, n_sides, trig, work):
    """Add Q_rod (seed eqs. 11–13) of the first n_sides sides to q_out; return the largest rod
    stretch (m) and the rod spring energy (J).

    s and vec are the Model's; ks_pts (2 sides, 2 rods, 2 [p, ṗ], 3): the KS rod joints in B;
    trig: :func:`segment_trig` of the joint angles; work (4, 3): scratch."""
    thetad = v[0:4]
    kin = work[0:4]
    worst = 0.0
    energy = 0.0
    for side in range(n_sides):
        for rod in range(2):
            c = V_Q_ROD_H + rod
            segment_point_trig(vec, side, rod, trig, thetad, vec[c, 0], vec[c, 1], vec[c, 2], kin)
            v_q = point_velocity(r_wb, v, side, kin)
            # the KS joint P in B and its velocity relative to B (tuples, not row views)
            r_p = (ks_pts[side, rod, 0, 0], ks_pts[side, rod, 0, 1], ks_pts[side, rod, 0, 2])
            rd_p = (ks_pts[side, rod, 1, 0], ks_pts[side, rod, 1, 1], ks_pts[side, rod, 1, 2])
            # d = p_P − p_Q = R (r_P − r_Q); ḋ = v_P − v_Q with v_P = ẋ_B + R (ω × r_P + ṙ_P)
            u0 = v[8] * r_p[2] - v[9] * r_p[1] + rd_p[0]
            u1 = v[9] * r_p[0] - v[7] * r_p[2] + rd_p[1]
            u2 = v[7] * r_p[1] - v[8] * r_p[0] + rd_p[2]
            e0 = r_p[0] - kin[0, 0]
            e1 = r_p[1] - kin[0, 1]
            e2 = r_p[2] - kin[0, 2]
            d = (
                r_wb[0, 0] * e0 + r_wb[0, 1] * e1 + r_wb[0, 2] * e2,
                r_wb[1, 0] * e0 + r_wb[1, 1] * e1 + r_wb[1, 2] * e2,
                r_wb[2, 0] * e0 + r_wb[2, 1] * e1 + r_wb[2, 2] * e2,
            )
            dd = (
                v[4] + r_wb[0, 0] * u0 + r_wb[0, 1] * u1 + r_wb[0, 2] * u2 - v_q[0],
                v[5] + r_wb[1, 0] * u0 + r_wb[1, 1] * u1 + r_wb[1, 2] * u2 - v_q[1],
                v[6] + r_wb[2, 0] * u0 + r_wb[2, 1] * u1 + r_wb[2, 2] * u2 - v_q[2],
            )
            k_g = s[S_ROD_K_H + rod]
            b_g = s[S_ROD_B_H + rod]
            l0 = s[S_ROD_L0_H + rod]
            dist = math.sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2])
            if l0 > 0.0:
                inv = 1.0 / dist
                rate = (dd[0] * d[0] + dd[1] * d[1] + dd[2] * d[2]) * inv
                mag = (k_g * (dist - l0) + b_g * rate) * inv
                f = (mag * d[0], mag * d[1], mag * d[2])
                stretch = abs(dist - l0)
            else:
                # a zero-length bushing (ks7)
                f = (k_g * d[0] + b_g * dd[0], k_g * d[1] + b_g * dd[1], k_g * d[2] + b_g * dd[2])
                stretch = dist
            energy += 0.5 * k_g * stretch * stretch
            worst = max(worst, stretch)
            # internal: +f on the segment point, −f on the body at the same point, so only the
            # θ columns of J_Q − J_body remain: (R ∂r/∂θ)ᵀ f = (∂r/∂θ)·(Rᵀ f)
            fb = _rotate_t(r_wb, f)
            q_out[2 * side] += kin[1, 0] * fb[0] + kin[1, 1] * fb[1] + kin[1, 2] * fb[2]
            q_out[2 * side + 1] += kin[2, 0] * fb[0] + kin[2, 1] * fb[1] + kin[2, 2] * fb[2]
    return worst, energy


@nb.njit(cache=True, error_model="numpy")
def aero_forces(vec, ints, strips, smooth_w, v, r_wb, q_out, n_sides, trig, work, total, strip_f):
    """Add Q_aero (seed eqs. 14–19) of the first n_sides sides to q_out and return their total
    aero force (3,) in W, written into total.

    vec, ints and strips are the Model's, smooth_w its ``s[S_AERO_SMOOTH_W]`` (0: the seed's
    strip model; > 0: the smooth one of that width, m/s); trig: :func:`segment_trig` of the
    joint angles;
    work (8, 3) or longer and strip_f (3, strips.shape[2]): scratch (Scratch.work_a, .strip_f).
    Each segment's strips are summed by :func:`_strip_family`.

    A segment is rigid and every strip point is ``pivot + f·span + x·e_x`` (f the span
    fraction, x the chord offset), so strip velocities, point Jacobians and moments are affine
    in (f, x): they are evaluated once per segment at the pivot and the end, and each strip's
    force is summed as Σ df, Σ f·df and Σ x·df before one projection per segment. Exact, not an
    approximation: it is the strip-by-strip J_pᵀ df regrouped.
    """
    total[:] = 0.0
    if ints[F_AERO] == 0:
        return total
    thetad = v[0:4]
    kin0 = work[0:4]
    kin1 = work[4:8]
    # 3-vectors as tuples, not rows of work: a row view costs an incref and a decref
    v_inf = (vec[V_V_INF, 0], vec[V_V_INF, 1], vec[V_V_INF, 2])
    e_c_w = (r_wb[0, 0], r_wb[1, 0], r_wb[2, 0])
    # velocity of a chord offset x: R (ω × x e_x) = x R (0, ω_z, −ω_y)
    w_c = (
        r_wb[0, 1] * v[9] - r_wb[0, 2] * v[8],
        r_wb[1, 1] * v[9] - r_wb[1, 2] * v[8],
        r_wb[2, 1] * v[9] - r_wb[2, 2] * v[8],
    )
    n_span = ints[N_SPAN]
    n_chord = ints[N_CHORD]
    for side in range(n_sides):
        sigma = 1.0 if side == 0 else -1.0
        for seg in range(2):
            # the segment's end in its frame (the elbow or the tip)
            end = V_L_ELBOW + seg
            e0, e1, e2 = vec[end, 0], vec[end, 1], vec[end, 2]
            span = math.sqrt(e1**2 + e2**2)
            segment_point_trig(vec, side, seg, trig, thetad, 0.0, 0.0, 0.0, kin0)
            segment_point_trig(vec, side, seg, trig, thetad, e0, e1, e2, kin1)
            p0 = point_velocity(r_wb, v, side, kin0)
            p1 = point_velocity(r_wb, v, side, kin1)
            v0 = (p0[0] - v_inf[0], p0[1] - v_inf[1], p0[2] - v_inf[2])
            dv = (p1[0] - v_inf[0] - v0[0], p1[1] - v_inf[1] - v0[1], p1[2] - v_inf[2] - v0[2])
            # span and normal (e_x × e_s) in W: the mirrored segment vectors rotated by R_x(φ)
            cp = trig[side, seg, 0]
            sp = trig[side, seg, 1]
            es1 = sigma * e1 / span
            es2 = e2 / span
            n1 = -sigma * e2 / span
            n2 = e1 / span
            esb1 = cp * es1 - sp * es2
            esb2 = sp * es1 + cp * es2
            nb1 = cp * n1 - sp * n2
            nb2 = sp * n1 + cp * n2
            e_s_w = (
                r_wb[0, 1] * esb1 + r_wb[0, 2] * esb2,
                r_wb[1, 1] * esb1 + r_wb[1, 2] * esb2,
                r_wb[2, 1] * esb1 + r_wb[2, 2] * esb2,
            )
            n_w = (
                r_wb[0, 1] * nb1 + r_wb[0, 2] * nb2,
                r_wb[1, 1] * nb1 + r_wb[1, 2] * nb2,
                r_wb[2, 1] * nb1 + r_wb[2, 2] * nb2,
            )
            # a strip point's air-relative velocity is v0 + f dv + x w_c (f the span fraction,
            # x the chord offset), so its components along n, e_c and e_s are affine in (f, x);
            # w_c ⊥ e_c, so v_t of a spanwise strip is the same all along the chord
            vn0 = _dot(v0, n_w)
            dvn = _dot(dv, n_w)
            wn = _dot(w_c, n_w)
            vt0 = _dot(v0, e_c_w)
            dvt = _dot(dv, e_c_w)
            # a strip's force is a t + b n: sums of a, b and of their f- and x-moments
            sa, sb, sfa, sfb, sxa, sxb = _strip_family(
                strips, STRIPS_HUM + seg, n_span, vt0, dvt, vn0, dvn, wn, True, smooth_w, strip_f
            )
            # Σ df, Σ f df, Σ x df
            s_f = _combine(sa, e_c_w, sb, n_w)
            s_ff = _combine(sfa, e_c_w, sfb, n_w)
            s_fx = _combine(sxa, e_c_w, sxb, n_w)
            if seg == 1 and ints[F_CHORDWISE] != 0:
                # v_s: a rigid segment does not stretch, so dv·e_s = 0 and v_s varies with x only
                vs0 = _dot(v0, e_s_w)
                ws = _dot(w_c, e_s_w)
                sa, sb, sxa, sxb, sfa, sfb = _strip_family(
                    strips, STRIPS_CHORD, n_chord, vs0, ws, vn0, dvn, wn, False, smooth_w, strip_f
                )
                s_f = _add(s_f, _combine(sa, e_s_w, sb, n_w))
                s_ff = _add(s_ff, _combine(sfa, e_s_w, sfb, n_w))
                s_fx = _add(s_fx, _combine(sxa, e_s_w, sxb, n_w))
            # project: J_p is affine in (f, x); kin0 at the pivot, kin1 at the end (x = 0)
            _project_affine(r_wb, side, kin0, kin1, s_f, s_ff, s_fx, q_out)
            for k in range(3):
                total[k] += s_f[k]
    return total


@nb.njit(cache=True, error_model="numpy")
def _strip_family(strips, fam, n, v_in0, dv_in, vn0, dvn, wn, spanwise, smooth_w, strip_f):
    """One segment's strips of family ``fam``: Σ a, Σ b, Σ o·a, Σ o·b, Σ p·a, Σ p·b over its n
    strips, the force of each being a t + b n (t the family's in-plane axis, n the normal).

    o is the strip's place along the family's axis (``ST_AT``: the span fraction f of a spanwise
    strip, the chord offset x of a chordwise one), v_in0 + o dv_in its velocity along t
    (m/s), and p its offset across, the leading or the trailing choice by the sign of that
    velocity (the quarter chord, or the quarter of the local span, behind the leading edge:
    aerobat.planform); its normal velocity is vn0 + f dvn + x wn.

    Two passes: the forces strip by strip into strip_f (3, ≥ n), with no dependence between
    strips, so LLVM vectorises it (selects, no conditional load, no division check under the
    numpy error model); then the sums in strip order.

    smooth_w > 0 is the smooth model (:func:`aerobat.aero.strip_force_components_smooth`): its
    force acts at the blend ½ (lead + trail) + ½ (lead − trail) S(v_in) of the two points
    instead of the select. The model is chosen once per family, outside the strip loops, so
    the seed's loop is the same code as without the smooth one.
    """
    if smooth_w > 0.0:
        for i in range(n):
            o = strips[fam, ST_AT, i]
            lead = strips[fam, ST_LEAD, i]
            trail = strips[fam, ST_TRAIL, i]
            v_in = v_in0 + o * dv_in
            p = 0.5 * (lead + trail) + 0.5 * (lead - trail) * smooth_sign(v_in, smooth_w)
            f = o if spanwise else p
            x = p if spanwise else o
            a, b = strip_force_components_smooth(
                vn0 + f * dvn + x * wn, v_in, strips[fam, ST_K, i], smooth_w
            )
            strip_f[0, i] = a
            strip_f[1, i] = b
            strip_f[2, i] = p
    else:
        for i in range(n):
            o = strips[fam, ST_AT, i]
            lead = strips[fam, ST_LEAD, i]
            trail = strips[fam, ST_TRAIL, i]
            v_in = v_in0 + o * dv_in
            p = lead if v_in >= 0.0 else trail
            f = o if spanwise else p
            x = p if spanwise else o
            a, b = strip_force_components(vn0 + f * dvn + x * wn, v_in, strips[fam, ST_K, i])
            strip_f[0, i] = a
            strip_f[1, i] = b
            strip_f[2, i] = p
    sa = sb = soa = sob = spa = spb = 0.0
    for i in range(n):
        a = strip_f[0, i]
        b = strip_f[1, i]
        o = strips[fam, ST_AT, i]
        p = strip_f[2, i]
        sa += a
        sb += b
        soa += o * a
        sob += o * b
        spa += p * a
        spb += p * b
    return sa, sb, soa, sob, spa, spb


@nb.njit(cache=True, error_model="numpy")
def _combine(a, t, b, n):
    """a t + b n for 3-tuples t, n."""
    return (a * t[0] + b * n[0], a * t[1] + b * n[1], a * t[2] + b * n[2])


@nb.njit(cache=True, error_model="numpy")
def _add(a, b):
    return (a[0] + b[0], a[1] + b[1], a[2] + b[2])


@nb.njit(cache=True, error_model="numpy")
def _dot(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


@nb.njit(cache=True, error_model="numpy")
def _project_affine(r_wb, side, kin0, kin1, s_f, s_ff, s_fx, q_out):
    """q_out += Σ_k J_p(f_k, x_k)ᵀ df_k from the sums Σ df, Σ f df, Σ x df (W, 3-tuples)."""
    fb = _rotate_t(r_wb, s_f)
    fbf = _rotate_t(r_wb, s_ff)
    fbx = _rotate_t(r_wb, s_fx)
    for j in range(2):
        dd0 = kin1[1 + j, 0] - kin0[1 + j, 0]
        dd1 = kin1[1 + j, 1] - kin0[1 + j, 1]
        dd2 = kin1[1 + j, 2] - kin0[1 + j, 2]
        q_out[2 * side + j] += (
            kin0[1 + j, 0] * fb[0]
            + kin0[1 + j, 1] * fb[1]
            + kin0[1 + j, 2] * fb[2]
            + dd0 * fbf[0]
            + dd1 * fbf[1]
            + dd2 * fbf[2]
        )
    for k in range(3):
        q_out[4 + k] += s_f[k]
    r0, r1, r2 = kin0[0, 0], kin0[0, 1], kin0[0, 2]
    ds0 = kin1[0, 0] - r0
    ds1 = kin1[0, 1] - r1
    ds2 = kin1[0, 2] - r2
    # Σ r_k × fb_k with r_k = r0 + f_k Δr + x_k e_x
    q_out[7] += r1 * fb[2] - r2 * fb[1] + ds1 * fbf[2] - ds2 * fbf[1]
    q_out[8] += r2 * fb[0] - r0 * fb[2] + ds2 * fbf[0] - ds0 * fbf[2] - fbx[2]
    q_out[9] += r0 * fb[1] - r1 * fb[0] + ds0 * fbf[1] - ds1 * fbf[0] + fbx[1]


@nb.njit(cache=True, error_model="numpy")
def _rotate_t(r_wb, a):
    """R_WBᵀ a for a 3-tuple a (W to B), as a 3-tuple."""
    return (
        r_wb[0, 0] * a[0] + r_wb[1, 0] * a[1] + r_wb[2, 0] * a[2],
        r_wb[0, 1] * a[0] + r_wb[1, 1] * a[1] + r_wb[2, 1] * a[2],
        r_wb[0, 2] * a[0] + r_wb[1, 2] * a[1] + r_wb[2, 2] * a[2],
    )
