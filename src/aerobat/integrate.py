"""The full state derivative and fixed-step RK4 on R^n × SO(3) (DESIGN.md §4).

State: ``y`` (see :mod:`aerobat.dynamics` for the layout: x_B, joint angles, v, cranks, FDCs)
and ``R_WB`` beside it. The massless KS of each side is *solved*, not integrated: at every
evaluation Newton closes its loops from the last solution (``q1``, a warm start) at the
integrated crank angle and FDC lengths, and its rates follow from M1 q̇1 = [0; θ̇1; l̇]. So the
loop residual stays at the Newton tolerance (1e-12 m) over any run.

RK4 is the classical tableau; R moves by the Runge–Kutta–Munthe-Kaas form of it: each stage
is ``R0 exp([ξ_i]×)`` and ξ is integrated with ξ̇ = dexp⁻¹_ξ(ω_B), so the step is fourth order
on SO(3) and R stays a rotation to rounding error.

Speed (docs/performance.md): a rollout allocates one :class:`Workspace`, steps in place and
allocates nothing per step; it runs on borrowed views of the Model and the Workspace
(:mod:`aerobat._borrow`: no atomic reference counts). While the state is exactly
mirror-symmetric only the left wing is evaluated and the 5 symmetric equations are solved
(:func:`mirror_symmetric`, docs/model.md). The stage functions are plain compiled functions,
not inlined at numba's IR level (one small exception, the strip force): LLVM inlines what pays,
and numba's own inlining of the stages tripled the compile time and memory without a
measurable gain (measured: docs/performance.md). The kernel modules compile with numba's
numpy error model: a float division has no zero test that raises, so loops can vectorise; a
division by zero gives inf or NaN, which the step reports (STATUS_NAN).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numba as nb
import numpy as np

from aerobat.control import (
    crank_acceleration,
    fdc_acceleration,
    fdc_references,
    pitch_angle,  # noqa: F401  (its old home: sim and others import it here)
)
from aerobat.dynamics import (
    F_CLAMP,
    F_CLOSED_LOOP,
    F_MIRROR,
    I_BODY,
    S_AERO_SMOOTH_W,
    S_KD1,
    S_KD2,
    S_KP2,
    S_KS_DET_SIGN,
    S_OMEGA_REF,
    S_ROD_LIMIT,
    STATUS_BRANCH,
    STATUS_KS,
    STATUS_NAN,
    STATUS_OK,
    STATUS_ROD,
    V_V_INF,
    Y_CRANK,
    Y_CRANK_RATE,
    Y_FDC,
    Y_TH,
    Y_V,
    Y_X,
    Scratch,
    aero_forces,
    joint_forces,
    ks_rod_points,
    mass_matrix_and_bias,
    new_scratch,
    rod_forces,
    segment_trig,
)
from aerobat.linkage import STATUS_OK as KS_OK
from aerobat.linkage import solve_with_rates_into
from aerobat.so3 import dexpinv_body_into, expm_so3_into, matmul3_into

# classical RK4 (Butcher tableau); C is derived from A
RK4_A = np.array([[0.0, 0.0, 0.0], [0.5, 0.0, 0.0], [0.0, 0.5, 0.0], [0.0, 0.0, 1.0]])
RK4_B = np.array([1.0 / 6.0, 1.0 / 3.0, 1.0 / 3.0, 1.0 / 6.0])
RK4_C = RK4_A.sum(axis=1)
RK4_ORDER = 4
# a dependent KS angle that moves by more than this from its warm start within one evaluation
# has jumped to another assembly branch (a step moves the crank by 6 mrad at 10 Hz, dt 1e-4)
KS_MAX_JUMP_RAD = 0.3


@nb.njit(cache=True, error_model="numpy")
def _copy(dst, src):
    """dst[:] = src for (n,) arrays, as a loop: numba's slice assignment checks shapes and
    overlap first, about 10 ns a copy (docs/performance.md), and a step makes dozens."""
    for k in range(dst.shape[0]):
        dst[k] = src[k]


@nb.njit(cache=True, error_model="numpy")
def _copy2(dst, src):
    """dst[:, :] = src for (n, m) arrays, as a loop (see :func:`_copy`)."""
    for i in range(dst.shape[0]):
        for k in range(dst.shape[1]):
            dst[i, k] = src[i, k]


class Workspace(NamedTuple):
    """Every array of one RK4 step and its state evaluations (:func:`new_workspace`): a rollout
    allocates it once, so no stage allocates. State evaluations return views into it."""

    sc: Scratch  # the massed subsystem's work arrays
    q1_new: np.ndarray  # (2, n_q) the KS solution of the last evaluation
    qd1: np.ndarray  # (2, n_q) its rates
    ks_f: np.ndarray  # (2K,)
    ks_jac: np.ndarray  # (2K, n_q)
    ks_jd: np.ndarray  # (2K, 2K) its block in the columns Newton solves for
    ks_pts: np.ndarray  # (2, 2, 2, 3)
    ks_zero: np.ndarray  # (n_q,) zeros
    ks_tmp: np.ndarray  # (3, 2)
    ydot: np.ndarray  # (n_y,)
    omega: np.ndarray  # (3,)
    l_ref: np.ndarray  # (2, n_f) each wing's FDC references
    sym_a: np.ndarray  # (5, 5)
    sym_r: np.ndarray  # (5,)
    vdot: np.ndarray  # (10,)
    k_y: np.ndarray  # (4, n_y) RK4 stage derivatives
    k_xi: np.ndarray  # (4, 3)
    y_i: np.ndarray  # (n_y,)
    xi: np.ndarray  # (3,)
    e_xi: np.ndarray  # (3, 3)
    r_i: np.ndarray  # (3, 3)
    q1_pred: np.ndarray  # (2, n_q) predictor of the later stages
    y_ks: np.ndarray  # (n_y,) stage 1's state, whose KS inputs stage 2 compares
    q1_base: np.ndarray  # (2, n_q) stage 0's assembly
    qd1_base: np.ndarray  # (2, n_q) and its rates


@nb.njit(cache=True, error_model="numpy")
def new_workspace(m, n_y, n_q):
    n_r = m.ks.dep_col.shape[0]
    return Workspace(
        new_scratch(m.strips.shape[2]),
        np.empty((2, n_q)),
        np.empty((2, n_q)),
        np.empty(n_r),
        np.empty((n_r, n_q)),
        np.empty((n_r, n_r)),
        np.empty((2, 2, 2, 3)),
        np.zeros(n_q),
        np.empty((3, 2)),
        np.empty(n_y),
        np.empty(3),
        np.empty((2, m.fdc.shape[1])),
        np.empty((5, 5)),
        np.empty(5),
        np.empty(10),
        np.empty((4, n_y)),
        np.empty((4, 3)),
        np.empty(n_y),
        np.empty(3),
        np.empty((3, 3)),
        np.empty((3, 3)),
        np.empty((2, n_q)),
        np.empty(n_y),
        np.empty((2, n_q)),
        np.empty((2, n_q)),
    )


@nb.njit(cache=True, error_model="numpy")
def solve_ks(m, y, q1, ws=None):
    """Close both sides' KS at the state's cranks and FDCs, warm-started from q1 (2, n_q).

    When both sides have bitwise-equal inputs and guesses (symmetric flapping) the right side
    is a copy of the left: the same arithmetic would give the same numbers.

    The assembly must stay on the design's branch: det(J_d) keeps the sign it has there
    (``S_KS_DET_SIGN``) and no dependent angle moves by more than ``KS_MAX_JUMP_RAD`` from its
    warm start (consecutive evaluations are microseconds of crank motion apart). Otherwise the
    loops were closed past a lock/toggle point, on another branch: ``STATUS_BRANCH``.

    Returns
    -------
    q1_new, qd1 : (2, n_q) arrays
        ``ws.q1_new`` and ``ws.qd1`` when a :class:`Workspace` is given.
    status : int
        STATUS_OK, STATUS_KS (a loop cannot close) or STATUS_BRANCH.
    """
    if ws is None:
        ws = new_workspace(m, y.shape[0], q1.shape[1])
    status = close_ks(m.ks, m.s, y, q1, ws.q1_new, ws.qd1, ws.ks_f, ws.ks_jac, ws.ks_jd)
    return ws.q1_new, ws.qd1, status


@nb.njit(cache=True, error_model="numpy")
def close_ks(ks, s, y, q1, q_new, qd, f, jac, jd):
    """:func:`solve_ks` on the Model's ``ks`` and ``s`` into q_new, qd (2, n_q), with scratch
    f (2K,), jac (2K, n_q) and jd (2K, 2K); returns the status (the state evaluation's call:
    it passes these arrays, not the Model and a Workspace, see :mod:`aerobat.dynamics`)."""
    n_f = (y.shape[0] - Y_FDC) // 4
    for side in range(2):
        lo = Y_FDC + side * n_f
        lo_rate = Y_FDC + (2 + side) * n_f
        if side == 1 and _same_inputs(y, q1, n_f):
            _copy(q_new[1], q_new[0])
            _copy(qd[1], qd[0])
            break
        if not math.isfinite(y[Y_CRANK + side]):
            return STATUS_NAN
        for j in range(n_f):
            if not math.isfinite(y[lo + j]):  # e.g. a NaN FDC reference: not a KS failure
                return STATUS_NAN
        status, det = solve_with_rates_into(
            ks,
            q1[side],
            y[Y_CRANK + side],
            y[lo : lo + n_f],
            y[Y_CRANK_RATE + side],
            y[lo_rate : lo_rate + n_f],
            q_new[side],
            qd[side],
            f,
            jac,
            jd,
        )
        if status != KS_OK:
            return STATUS_KS
        if det * s[S_KS_DET_SIGN] <= 0.0:
            return STATUS_BRANCH
        for c in ks.dep_col:
            if abs(q_new[side, c] - q1[side, c]) > KS_MAX_JUMP_RAD:
                return STATUS_BRANCH
    return STATUS_OK


@nb.njit(cache=True, error_model="numpy")
def _same_inputs(y, q1, n_f):
    if y[Y_CRANK] != y[Y_CRANK + 1] or y[Y_CRANK_RATE] != y[Y_CRANK_RATE + 1]:
        return False
    for j in range(n_f):
        if y[Y_FDC + j] != y[Y_FDC + n_f + j]:
            return False
        if y[Y_FDC + 2 * n_f + j] != y[Y_FDC + 3 * n_f + j]:
            return False
    for k in range(q1.shape[1]):
        if q1[0, k] != q1[1, k]:
            return False
    return True


@nb.njit(cache=True, error_model="numpy")
def _same_ks_inputs(y, y_other):
    """Whether the KS inputs of two states (cranks, crank rates, FDC lengths and rates: y from
    Y_CRANK on) are bitwise equal."""
    for k in range(Y_CRANK, y.shape[0]):
        if y[k] != y_other[k]:
            return False
    return True


@nb.njit(cache=True, error_model="numpy")
def _same_assembly(q1, qd1):
    for k in range(q1.shape[1]):
        if q1[0, k] != q1[1, k] or qd1[0, k] != qd1[1, k]:
            return False
    return True


@nb.njit(cache=True, error_model="numpy")
def mirror_symmetric(m, y, r_wb, q1_new, qd1):
    """Whether the state is exactly (bitwise) mirror-symmetric about the body x–z plane.

    That is: the right wing's angles and rates equal the left's, no lateral velocity, roll or
    yaw rate, R_WB a pure pitch (no roll or yaw), no side wind, a body inertia without xy or
    yz products, and the right KS the left's copy. Then the right wing's forces and inertia
    are the mirror images of the left's, and the motion stays in the symmetric subspace; the
    fast path (Settings.sim.mirror_fast_path) computes the left wing only.
    """
    return _mirror_symmetric(m.ints, m.vec, m.inertia, y, r_wb, q1_new, qd1)


@nb.njit(cache=True, error_model="numpy")
def _mirror_symmetric(ints, vec, inertia, y, r_wb, q1_new, qd1):
    """:func:`mirror_symmetric` from the Model's arrays it reads (the state evaluation's
    call)."""
    if ints[F_MIRROR] == 0:
        return False
    if y[Y_TH] != y[Y_TH + 2] or y[Y_TH + 1] != y[Y_TH + 3]:
        return False
    if y[Y_V] != y[Y_V + 2] or y[Y_V + 1] != y[Y_V + 3]:
        return False
    if y[Y_V + 5] != 0.0 or y[Y_V + 7] != 0.0 or y[Y_V + 9] != 0.0:  # ẏ_B (W), ω_x, ω_z
        return False
    if r_wb[0, 1] != 0.0 or r_wb[1, 0] != 0.0 or r_wb[1, 2] != 0.0 or r_wb[2, 1] != 0.0:
        return False
    if vec[V_V_INF, 1] != 0.0:
        return False
    ib = inertia[I_BODY]
    if ib[0, 1] != 0.0 or ib[1, 0] != 0.0 or ib[1, 2] != 0.0 or ib[2, 1] != 0.0:
        return False
    return _same_assembly(q1_new, qd1)


@nb.njit(cache=True, error_model="numpy")
def cholesky_solve_inplace(a, x):
    """Solve a y = x in place for a symmetric positive definite a (Cholesky, a = L Lᵀ with L
    in a's lower triangle: a is destroyed, x becomes y). Returns det(a), 0.0 when a pivot is
    not positive (a not positive definite).

    M2 is symmetric positive definite (a sum of m J_vᵀ J_v and J_ωᵀ I J_ω of full column
    rank), and so are its projection on the symmetric motions and its wing block, so this
    replaces partial-pivoting LU in the three solves of :func:`state_derivative`: half the
    operations and no pivot search, the same solution to rounding.
    """
    n = x.shape[0]
    det = 1.0
    for j in range(n):
        d = a[j, j]
        for k in range(j):
            d -= a[j, k] * a[j, k]
        if not d > 0.0:
            return 0.0
        det *= d
        ljj = math.sqrt(d)
        a[j, j] = ljj
        inv = 1.0 / ljj
        for i in range(j + 1, n):
            acc = a[i, j]
            for k in range(j):
                acc -= a[i, k] * a[j, k]
            a[i, j] = acc * inv
    for i in range(n):  # L z = x
        acc = x[i]
        for k in range(i):
            acc -= a[i, k] * x[k]
        x[i] = acc / a[i, i]
    for i in range(n - 1, -1, -1):  # Lᵀ y = z
        acc = x[i]
        for k in range(i + 1, n):
            acc -= a[k, i] * x[k]
        x[i] = acc / a[i, i]
    return det


# the symmetric motions: v = P w, w = [θ̇s, θ̇e, ẋ, ż, ω_y]; column i of P has ones at
# rows _SYM_ROWS[i] (and _SYM_ROWS_R[i] when ≥ 0: the right wing's copy)
_SYM_ROWS = np.array([0, 1, 4, 6, 8])
_SYM_ROWS_R = np.array([2, 3, -1, -1, -1])


@nb.njit(cache=True, error_model="numpy")
def _solve_mirrored(mass, rhs, a, r):
    """rhs ← v̇ = P w with (Pᵀ M P) w = Pᵀ rhs (5 × 5; a and r are scratch). Returns det.

    M and rhs here are the body's plus twice the left wing's terms. With Π the mirror map
    (swap the wings' angles, flip ẏ, ω_x, ω_z), the right wing's terms are Π (left) Π and
    Π P = P, so Pᵀ (M_L + M_R) P = 2 Pᵀ M_L P: the projection of the full equations. Their
    solution lies in the symmetric subspace, so this is the full solve, in 5 unknowns.
    """
    a[:, :] = 0.0
    r[:] = 0.0
    for i in range(5):
        for ki in range(2):
            k = _SYM_ROWS[i] if ki == 0 else _SYM_ROWS_R[i]
            if k < 0:
                continue
            r[i] += rhs[k]
            for j in range(5):
                for li in range(2):
                    col = _SYM_ROWS[j] if li == 0 else _SYM_ROWS_R[j]
                    if col >= 0:
                        a[i, j] += mass[k, col]
    det = cholesky_solve_inplace(a, r)  # Pᵀ M P is symmetric positive definite
    rhs[:] = 0.0
    for i in range(5):
        rhs[_SYM_ROWS[i]] = r[i]
        if _SYM_ROWS_R[i] >= 0:
            rhs[_SYM_ROWS_R[i]] = r[i]
    return det


@nb.njit(cache=True, error_model="numpy")
def _solve_clamped(mass, rhs, mirror):
    """rhs ← v̇ of the clamped model (a load cell): the body's six velocities are held at zero,
    so only the wing rows remain, M_θθ θ̈ = (Q − h)_θ, and the body rows of M v̇ + h = Q are the
    clamp's reaction (not needed: the load cell reports the aerodynamic loads). Mirrored, the
    left wing's two rows (body plus twice the left wing, as in :func:`_solve_mirrored`) and the
    right wing their copy. Returns det(M_θθ)."""
    n = 2 if mirror else 4
    det = cholesky_solve_inplace(mass, rhs[0:n])  # the leading n × n block of mass
    if mirror:
        rhs[2] = rhs[0]
        rhs[3] = rhs[1]
    rhs[4:10] = 0.0
    return det


@nb.njit(cache=True, error_model="numpy")
def state_derivative(m, y, r_wb, q1, ws=None, ks_closed=False):
    """ẏ and ω_B of the whole system (seed eqs. 5, 10, 21, 22).

    ks_closed says that ``ws`` already holds the KS closed at y's cranks and FDCs and their
    rates (``q1_new``, ``qd1``, ``ks_pts`` of the last evaluation, whose inputs were bitwise
    y's): then q1 is not used and the KS is not solved again (:func:`rk4_step`, stage 2).

    Returns
    -------
    ydot : (n_y,) array
    omega : (3,) array
        ω_B, rad/s, for the SO(3) part (Ṙ = R [ω]×).
    q1_new, qd1 : (2, n_q) arrays
        The KS solution (the next warm start) and its rates.
    status : int
    aero_w : (3,) array
        Total aerodynamic force, N, W.

    With a :class:`Workspace` the returned arrays are views into it, overwritten by the next
    evaluation; without one they are new.
    """
    if ws is None:
        ws = new_workspace(m, y.shape[0], q1.shape[1])
    sc = ws.sc
    n_f = m.fdc.shape[1]
    ydot = ws.ydot
    theta = y[Y_TH : Y_TH + 4]
    v = y[Y_V : Y_V + 10]
    omega = ws.omega
    for k in range(3):
        omega[k] = v[7 + k]
    q1_new = ws.q1_new
    qd1 = ws.qd1
    ks_pts = ws.ks_pts
    status = STATUS_OK
    if not ks_closed:  # else ws holds the KS and its rod joints already
        status = close_ks(m.ks, m.s, y, q1, q1_new, qd1, ws.ks_f, ws.ks_jac, ws.ks_jd)
        if status != STATUS_OK:
            ydot[:] = 0.0
            sc.total[:] = 0.0
            return ydot, omega, q1, qd1, status, sc.total
        ks_rod_points(m.ks, m.s, m.ints, q1_new[0], qd1[0], 0, ws.ks_zero, ws.ks_tmp, ks_pts[0])
        if _same_assembly(q1_new, qd1):
            # the right KS is the left one's copy (solve_ks): its rod joints are the mirror image
            for rod in range(2):
                for pv in range(2):
                    ks_pts[1, rod, pv, 0] = ks_pts[0, rod, pv, 0]
                    ks_pts[1, rod, pv, 1] = -ks_pts[0, rod, pv, 1]
                    ks_pts[1, rod, pv, 2] = ks_pts[0, rod, pv, 2]
        else:
            ks_rod_points(m.ks, m.s, m.ints, q1_new[1], qd1[1], 1, ws.ks_zero, ws.ks_tmp, ks_pts[1])
    mirror = _mirror_symmetric(m.ints, m.vec, m.inertia, y, r_wb, q1_new, qd1)
    n_sides = 1 if mirror else 2
    segment_trig(theta, sc.trig)
    # mirrored: the body plus twice the left wing, whose projection onto the symmetric
    # motions is that of both wings (see _solve_mirrored)
    mass, bias = mass_matrix_and_bias(
        m.s,
        m.vec,
        m.inertia,
        m.ints,
        v,
        r_wb,
        n_sides,
        2.0 if mirror else 1.0,
        sc.trig,
        sc.work_m,
        sc.mass,
        sc.bias,
    )
    q = joint_forces(m.s, theta, v[0:4], n_sides, sc.q)
    stretch, _ = rod_forces(m.s, m.vec, v, r_wb, ks_pts, q, n_sides, sc.trig, sc.work_r)
    aero_w = aero_forces(
        m.vec,
        m.ints,
        m.strips,
        m.s[S_AERO_SMOOTH_W],
        v,
        r_wb,
        q,
        n_sides,
        sc.trig,
        sc.work_a,
        sc.total,
        sc.strip_f,
    )
    vdot = ws.vdot
    q_scale = 2.0 if mirror else 1.0  # mirrored: q is the left wing's, h already doubled
    for k in range(10):
        vdot[k] = q_scale * q[k] - bias[k]
    if mirror:
        aero_w[0] *= 2.0
        aero_w[1] = 0.0
        aero_w[2] *= 2.0
    if m.ints[F_CLAMP] != 0:
        det = _solve_clamped(mass, vdot, mirror)
    elif mirror:
        det = _solve_mirrored(mass, vdot, ws.sym_a, ws.sym_r)
    else:
        det = cholesky_solve_inplace(mass, vdot)  # mass is this evaluation's own
    for k in range(3):
        ydot[Y_X + k] = v[4 + k]
    for k in range(4):
        ydot[Y_TH + k] = v[k]
    for k in range(10):
        ydot[Y_V + k] = vdot[k]
    # each wing's l_ref (alike in open loop and under the pitch law: one pitch)
    l_ref = fdc_references(m.fdc, m.s, m.ints[F_CLOSED_LOOP], r_wb, omega, ws.l_ref)
    for side in range(2):
        ydot[Y_CRANK + side] = y[Y_CRANK_RATE + side]
        ydot[Y_CRANK_RATE + side] = crank_acceleration(
            m.s[S_KD1], m.s[S_OMEGA_REF], y[Y_CRANK_RATE + side]
        )
        lo = Y_FDC + side * n_f
        lo_rate = Y_FDC + (2 + side) * n_f
        for j in range(n_f):
            ydot[lo + j] = y[lo_rate + j]
            ydot[lo_rate + j] = fdc_acceleration(
                m.s[S_KP2], m.s[S_KD2], l_ref[side, j], y[lo + j], y[lo_rate + j]
            )
    if stretch > m.s[S_ROD_LIMIT]:
        status = STATUS_ROD
    elif det == 0.0 or not math.isfinite(det):
        status = STATUS_NAN
    return ydot, omega, q1_new, qd1, status, aero_w


class Terms(NamedTuple):
    """Every term of one state evaluation, both wings computed (:func:`evaluate_terms`)."""

    ydot: np.ndarray  # (n_y,) the state derivative (as state_derivative gives it)
    mass: np.ndarray  # (10, 10) M2
    bias: np.ndarray  # (10,) h2
    q_joint: np.ndarray  # (10,) joint springs
    q_rod: np.ndarray  # (10,) rods
    q_aero: np.ndarray  # (10,) aerodynamics (rows 4–6: force, W; 7–9: moment about x_B, B)
    aero_force_W: np.ndarray  # (3,) N
    q1: np.ndarray  # (2, n_q) the closed KS of both sides
    qd1: np.ndarray  # (2, n_q) its rates
    ks_pts: np.ndarray  # (2, 2, 2, 3) KS rod joints: side, rod, [p, ṗ] (B)
    status: int


@nb.njit(cache=True, error_model="numpy")
def evaluate_terms(m, y, r_wb, q1):
    """The terms of seed eq. 10 at one state (M2, h2, Q_joint, Q_rod, Q_aero, the aero force)
    and the state derivative, both wings computed: for tests, analysis and notebooks.

    The same compiled stage functions with the same argument types as the rollout's, so this
    entry point adds no compiled copy of them. q1 (2, n_q) warm-starts the KS solve: an
    assembly near the state's crank and FDCs on the design's branch (``Linkage.assemble``),
    else the status is STATUS_BRANCH (:func:`solve_ks`).
    """
    ws = new_workspace(m, y.shape[0], q1.shape[1])
    ydot, _, _, _, status, _ = state_derivative(m, y, r_wb, q1, ws)
    ydot = ydot.copy()
    sc = ws.sc
    theta = y[Y_TH : Y_TH + 4]
    v = y[Y_V : Y_V + 10]
    q1_new, qd1, ks_status = solve_ks(m, y, q1, ws)
    q1_new = q1_new.copy()
    qd1 = qd1.copy()
    ks_pts = ws.ks_pts
    for side in range(2):
        ks_rod_points(
            m.ks, m.s, m.ints, q1_new[side], qd1[side], side, ws.ks_zero, ws.ks_tmp, ks_pts[side]
        )
    segment_trig(theta, sc.trig)
    mass, bias = mass_matrix_and_bias(
        m.s, m.vec, m.inertia, m.ints, v, r_wb, 2, 1.0, sc.trig, sc.work_m, sc.mass, sc.bias
    )
    q_joint = joint_forces(m.s, theta, v[0:4], 2, sc.q).copy()
    q_rod = np.zeros(10)
    rod_forces(m.s, m.vec, v, r_wb, ks_pts, q_rod, 2, sc.trig, sc.work_r)
    q_aero = np.zeros(10)
    aero_w = aero_forces(
        m.vec,
        m.ints,
        m.strips,
        m.s[S_AERO_SMOOTH_W],
        v,
        r_wb,
        q_aero,
        2,
        sc.trig,
        sc.work_a,
        sc.total,
        sc.strip_f,
    )
    return Terms(
        ydot,
        mass.copy(),
        bias.copy(),
        q_joint,
        q_rod,
        q_aero,
        aero_w.copy(),
        q1_new,
        qd1,
        ks_pts.copy(),
        status if ks_status == STATUS_OK else ks_status,
    )


@nb.njit(cache=True, error_model="numpy")
def rk4_step(m, y, r_wb, q1, dt, ws):
    """One RK4 (RKMK4 on SO(3)) step of length dt, in place: y (n_y,), r_wb (3, 3) and q1
    (2, n_q) become the state at t + dt, q1 the warm start for the next step (closed at stage
    3's inputs, not the new y's: see observe()). They are left unchanged when the step fails.

    ws is a :class:`Workspace` (:func:`new_workspace`); nothing is allocated.

    Returns
    -------
    status : int
    """
    n_y = y.shape[0]
    k_y = ws.k_y
    k_xi = ws.k_xi
    y_i = ws.y_i
    xi = ws.xi
    e_xi = ws.e_xi
    r_i = ws.r_i
    for i in range(4):
        q1_in = q1
        if i == 2:
            # stage 1's assembly: the same time, inputs within O(dt²): usually no iteration
            q1_in = ws.q1_pred
            _copy2(q1_in, ws.q1_new)
        elif i > 0:
            # tangent predictor from the closed stage-0 assembly: about one Newton iteration
            q1_in = ws.q1_pred
            h = RK4_C[i] * dt
            for side in range(2):
                for k in range(q1.shape[1]):
                    q1_in[side, k] = ws.q1_base[side, k] + h * ws.qd1_base[side, k]
        _copy(y_i, y)
        xi[:] = 0.0
        for j in range(i):
            a_ij = dt * RK4_A[i, j]
            if a_ij != 0.0:
                for k in range(n_y):
                    y_i[k] += a_ij * k_y[j, k]
                for k in range(3):
                    xi[k] += a_ij * k_xi[j, k]
        expm_so3_into(xi, e_xi)
        matmul3_into(r_wb, e_xi, r_i)
        # stage 2 is at stage 1's time: in steady open-loop flapping its KS inputs (cranks,
        # FDCs and their rates) are bitwise stage 1's, and Newton from stage 1's assembly
        # would return it and its rates unchanged (its first residual is stage 1's last)
        ks_closed = i == 2 and _same_ks_inputs(y_i, ws.y_ks)
        ydot, omega, q1_stage, qd1, status, _ = state_derivative(m, y_i, r_i, q1_in, ws, ks_closed)
        if status != STATUS_OK:
            return status
        if i == 1:
            _copy(ws.y_ks, y_i)
        if i == 0:
            _copy2(ws.q1_base, q1_stage)
            _copy2(ws.qd1_base, qd1)
        _copy(k_y[i], ydot)
        dexpinv_body_into(xi, omega, k_xi[i])
    y_new = y_i  # stage 3's state is no longer needed
    _copy(y_new, y)
    xi[:] = 0.0
    for i in range(4):
        b_i = dt * RK4_B[i]
        for k in range(n_y):
            y_new[k] += b_i * k_y[i, k]
        for k in range(3):
            xi[k] += b_i * k_xi[i, k]
    for k in range(n_y):
        if not math.isfinite(y_new[k]):
            return STATUS_NAN
    expm_so3_into(xi, e_xi)
    matmul3_into(r_wb, e_xi, r_i)
    _copy(y, y_new)
    _copy2(r_wb, r_i)
    # the next warm start: stage 3's assembly, closed at t + dt with inputs within O(dt²) of
    # y_new's (the next step's first stage closes the loops at y_new, usually in no Newton
    # iteration; observe() closes them for every saved sample)
    _copy2(q1, ws.q1_new)
    return STATUS_OK
