"""The massless kinetic-sculpture (KS) solver: seed §III-A, eqs. 2–5, for any planar design.

Coordinates and constraints
---------------------------
Every link k of a system has an absolute angle θ_k in the KS plane (measured from the KS x axis,
body +y). The FDC lengths l join them: ``q1 = [θ_0 … θ_{n-1}, l_0 … l_{m-1}]`` (seed: 8 angles and
4 FDCs for ``mimic``). Each link is reached from the ground by a unique chain of non-closing
joints, so the position of any point P on link k is a sum over that chain (seed eq. 1)::

    p_P = p_g + Σ_t s_t l_t [cos(θ_{k_t} + φ_t), sin(θ_{k_t} + φ_t)]          (linear in l)

with p_g the stationary joint the chain starts from, l_t a sub-length, φ_t its direction in its
link frame and s_t = ±1. A loop closes where two chains meet: C_loop = p_{J,A} − p_{J,B} = 0
(seed eq. 2). Cranks are coupled by θ_{c_k} − θ_{c_0} − Δφ_k = 0 (the 7th row of eq. 2).

The seed's equations of motion M1 q̈1 + h1 = B1 u1 (eq. 5) stack the second derivative of C
(eq. 3, rows M_A, bias h_A) on the input selector M_B (eq. 4: crank and FDC accelerations). This
square matrix M1 is also the Jacobian of the *assembly residual*::

    F(q) = [C(q); Δφ couplings; θ_{c0} − θ*; l − l*]

so one Newton iteration is ``q ← q − M1⁻¹ F(q)``, velocities solve ``M1 q̇ = [0; θ̇*; l̇*]`` and
accelerations ``M1 q̈ = −h1 + B1 u1``. Everything here is plain numba on a :class:`PackedLinkage`
of flat arrays (packed once, :func:`pack`) so the dynamics kernel can call it per RK stage.

Branches
--------
A design names a starting branch (``[assembly]``: crank angle and a guess of every angle). Any
other configuration is reached by continuation from it: FDCs first, then the crank forwards, with
a tangent predictor, Newton corrector and step halving. det(M1) keeps its sign along a regular
path; a sign change means the path crossed a singular (locked or toggle) configuration, where the
assembly could jump branch, and is reported as an error, as is a loop that cannot close.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numba as nb
import numpy as np

from aerobat.design import GROUND, Design, tree_order
from aerobat.units import deg_to_rad, m_to_mm, mm_to_m, rad_to_deg

RESIDUAL_TOL_M = 1e-12  # Newton stops below this loop gap; the bound is 1e-9 m
NEWTON_MAX_ITER = 30
MAX_NEWTON_STEP_RAD = 0.5  # clip per-iteration angle increments so Newton keeps its branch
CONTINUATION_STEP_RAD = math.radians(2.0)
MIN_CONTINUATION_STEP_RAD = math.radians(1e-4)

GAP_REPORT_TOL_M = 1e-6  # a loop whose closest gap exceeds this cannot close (else: it locks)
SINGULAR_WEIGHT_SHARE = 0.01  # singular_loop: a loop's share of the singular vector to count

STATUS_OK = 0
STATUS_NO_CLOSURE = 1  # Newton did not converge: a loop cannot close
STATUS_SINGULAR = 2  # det(M1) changed sign or vanished: a lock or toggle point


class PackedLinkage(NamedTuple):
    """A linkage system packed into flat arrays (SI units) for the compiled kernels.

    Shapes: n links, m FDCs, L sub-lengths, P points, T chain terms, K loops, c cranks;
    n_q = n + m.
    """

    lengths0: np.ndarray  # (L,) m, nominal sub-lengths (FDC entries at nominal)
    fdc_len: np.ndarray  # (m,) int, index of each FDC in lengths0
    point_ground: np.ndarray  # (P, 2) m, KS plane, stationary joint each chain starts from
    term_ptr: np.ndarray  # (P+1,) int, terms of point i are term_ptr[i]:term_ptr[i+1]
    term_link: np.ndarray  # (T,) int, link whose angle rotates the term
    term_len: np.ndarray  # (T,) int, sub-length of the term
    term_phi: np.ndarray  # (T,) rad, direction in the link frame
    term_sign: np.ndarray  # (T,) ±1
    loop_a: np.ndarray  # (K,) int, point index of the closing joint on chain A
    loop_b: np.ndarray  # (K,) int, point index of the closing joint on chain B
    crank_link: np.ndarray  # (c,) int, link index of each crank; crank 0 is the input
    crank_phase: np.ndarray  # (c,) rad, θ_ck = θ_input + phase_k
    len_col: np.ndarray  # (L,) int, the q1 column of each sub-length (its FDC), or −1
    dep_col: np.ndarray  # (2K,) int, the q1 columns Newton solves for: link angles but cranks


@dataclass(frozen=True)
class LinkageIndex:
    """Names that go with a :class:`PackedLinkage`: the Python side of the packing."""

    system: str
    links: tuple[str, ...]
    angles: tuple[str, ...]
    fdcs: tuple[str, ...]
    points: tuple[tuple[str, str], ...]  # (link, point) of each packed point
    joints: dict[str, int]  # joint name -> packed point index (its tree-side point)
    loops: tuple[str, ...]
    loop_joints: tuple[str, ...]

    @property
    def n_q(self) -> int:
        return len(self.links) + len(self.fdcs)

    def point(self, link: str, name: str) -> int:
        return self.points.index((link, name))


# ---------------------------------------------------------------------------------------------
# Packing (Python, once per design)


def pack(design: Design, system: str = "ks") -> tuple[PackedLinkage, LinkageIndex]:
    """Pack a design's ``"ks"`` (massless KS) or ``"rigid"`` (rods rigid) linkage system."""
    links = design.links_of(system)
    link_ix = {n: i for i, n in enumerate(links)}
    length_names = list(design.lengths) + list(design.fdcs)
    len_ix = {n: i for i, n in enumerate(length_names)}
    lengths0 = np.array(
        [mm_to_m(v.value_mm) for v in design.lengths.values()]
        + [mm_to_m(f.nominal_mm) for f in design.fdcs.values()]
    )
    fdc_len = np.array([len_ix[n] for n in design.fdcs], dtype=np.int64)
    parent = tree_order(design, system)

    def local_terms(link: str, point: str, sign: float):
        k = link_ix[link]
        return [
            (k, len_ix[length], deg_to_rad(phi_deg), sign)
            for length, phi_deg in design.links[link].points[point]
        ]

    chain_cache: dict[str, tuple[tuple[float, float], list]] = {}

    def origin_chain(link: str):
        """Ground point and terms of the link frame origin (its attachment chain)."""
        if link in chain_cache:
            return chain_cache[link]
        par, joint = parent[link]
        if par == GROUND:
            st = design.stationary[joint]
            ground, terms = (mm_to_m(st.y_mm), mm_to_m(st.z_mm)), []
        else:
            ground, terms = origin_chain(par)
            terms = terms + local_terms(par, joint, +1.0)
        # origin = p_joint - R(θ_link) r_joint
        out = (ground, terms + local_terms(link, joint, -1.0))
        chain_cache[link] = out
        return out

    points, grounds, ptr = [], [], [0]
    t_link, t_len, t_phi, t_sign = [], [], [], []
    for link in links:
        ground, base = origin_chain(link)
        for pname in design.links[link].points:
            terms = _simplify(base + local_terms(link, pname, +1.0))
            points.append((link, pname))
            grounds.append(ground)
            for k, ln, phi, s in terms:
                t_link.append(k)
                t_len.append(ln)
                t_phi.append(phi)
                t_sign.append(s)
            ptr.append(len(t_link))
    joints = {}
    for jname, members in design.joints.items():
        on = [m for m in members if m in link_ix]
        if not on:
            continue
        # the tree-side point: the member whose parent is reached through this joint, or any
        tree_side = [m for m in on if parent.get(m, (None, None))[1] == jname]
        joints[jname] = points.index(((tree_side or on)[0], jname))
    loops = design.loops_of(system)
    loop_a, loop_b = [], []
    for lp in loops:
        a, b = design.joints[lp.closes_at]
        loop_a.append(points.index((a, lp.closes_at)))
        loop_b.append(points.index((b, lp.closes_at)))
    cranks = [c for c in design.cranks if c.link in link_ix]
    crank_ix = {link_ix[c.link] for c in cranks}
    dep_col = [k for k in range(len(links)) if k not in crank_ix]
    if len(dep_col) != 2 * len(loops):
        raise ValueError(
            f"{system} linkage of {design.name!r}: {len(dep_col)} non-crank link angles but "
            f"{2 * len(loops)} loop equations; the design checks should have refused this"
        )
    packed = PackedLinkage(
        lengths0=lengths0,
        fdc_len=fdc_len,
        point_ground=np.array(grounds, dtype=np.float64).reshape(-1, 2),
        term_ptr=np.array(ptr, dtype=np.int64),
        term_link=np.array(t_link, dtype=np.int64),
        term_len=np.array(t_len, dtype=np.int64),
        term_phi=np.array(t_phi, dtype=np.float64),
        term_sign=np.array(t_sign, dtype=np.float64),
        loop_a=np.array(loop_a, dtype=np.int64),
        loop_b=np.array(loop_b, dtype=np.int64),
        crank_link=np.array([link_ix[c.link] for c in cranks], dtype=np.int64),
        crank_phase=np.array([deg_to_rad(c.phase_deg) for c in cranks], dtype=np.float64),
        len_col=np.array(
            [
                len(links) + list(design.fdcs).index(n) if n in design.fdcs else -1
                for n in length_names
            ],
            dtype=np.int64,
        ),
        dep_col=np.array(dep_col, dtype=np.int64),
    )
    index = LinkageIndex(
        system=system,
        links=tuple(links),
        angles=tuple(design.links[n].angle for n in links),
        fdcs=tuple(design.fdcs),
        points=tuple(points),
        joints=joints,
        loops=tuple(lp.name for lp in loops),
        loop_joints=tuple(lp.closes_at for lp in loops),
    )
    return packed, index


def _simplify(terms):
    """Cancel equal and opposite terms (a joint added and subtracted along a chain)."""
    out = []
    for t in terms:
        for i, u in enumerate(out):
            if u[0] == t[0] and u[1] == t[1] and abs(u[2] - t[2]) < 1e-15 and u[3] == -t[3]:
                out.pop(i)
                break
        else:
            out.append(t)
    return out


# ---------------------------------------------------------------------------------------------
# Compiled kernels


@nb.njit(cache=True, error_model="numpy")
def full_lengths(pk, q):
    """Sub-lengths (L,) m with the FDC entries taken from q1."""
    lengths = pk.lengths0.copy()
    for k in range(lengths.shape[0]):
        if pk.len_col[k] >= 0:
            lengths[k] = q[pk.len_col[k]]
    return lengths


@nb.njit(cache=True, error_model="numpy")
def point_position(pk, q, i, out):
    """Position (2,) of packed point i (seed eq. 1), KS plane, m, written to out."""
    x = pk.point_ground[i, 0]
    y = pk.point_ground[i, 1]
    for t in range(pk.term_ptr[i], pk.term_ptr[i + 1]):
        col = pk.len_col[pk.term_len[t]]
        ln = q[col] if col >= 0 else pk.lengths0[pk.term_len[t]]
        a = q[pk.term_link[t]] + pk.term_phi[t]
        s = pk.term_sign[t] * ln
        x += s * math.cos(a)
        y += s * math.sin(a)
    out[0] = x
    out[1] = y


@nb.njit(cache=True, error_model="numpy")
def point_kinematics(pk, q, qd, qdd, i, out):
    """Position, velocity and acceleration of packed point i (seed eq. 1 and its derivatives).

    Parameters
    ----------
    q, qd, qdd : (n_q,) arrays
        Coordinates q1 (rad, m) and their first and second time derivatives.
    out : (3, 2) array
        Written with p, ṗ, p̈ in the KS plane, m, m/s, m/s².
    """
    out[0, 0] = pk.point_ground[i, 0]
    out[0, 1] = pk.point_ground[i, 1]
    out[1, 0] = out[1, 1] = out[2, 0] = out[2, 1] = 0.0
    for t in range(pk.term_ptr[i], pk.term_ptr[i + 1]):
        k = pk.term_link[t]
        s = pk.term_sign[t]
        col = pk.len_col[pk.term_len[t]]
        if col >= 0:
            ln = q[col]
            ld = qd[col]
            ldd = qdd[col]
        else:
            ln = pk.lengths0[pk.term_len[t]]
            ld = 0.0
            ldd = 0.0
        a = q[k] + pk.term_phi[t]
        c = math.cos(a)
        sn = math.sin(a)
        w = qd[k]
        wd = qdd[k]
        # d/dt (l e) = l' e + l θ' e⊥ ; d²/dt² = l'' e + 2 l' θ' e⊥ + l θ'' e⊥ − l θ'² e
        out[0, 0] += s * ln * c
        out[0, 1] += s * ln * sn
        out[1, 0] += s * (ld * c - ln * w * sn)
        out[1, 1] += s * (ld * sn + ln * w * c)
        out[2, 0] += s * ((ldd - ln * w * w) * c - (2.0 * ld * w + ln * wd) * sn)
        out[2, 1] += s * ((ldd - ln * w * w) * sn + (2.0 * ld * w + ln * wd) * c)


@nb.njit(cache=True, error_model="numpy")
def point_jacobian(pk, q, i, sign, jac, row):
    """Add sign·∂p_i/∂q1 to rows ``row, row+1`` of jac (n_q columns)."""
    for t in range(pk.term_ptr[i], pk.term_ptr[i + 1]):
        k = pk.term_link[t]
        s = sign * pk.term_sign[t]
        col = pk.len_col[pk.term_len[t]]
        ln = q[col] if col >= 0 else pk.lengths0[pk.term_len[t]]
        a = q[k] + pk.term_phi[t]
        c = math.cos(a)
        sn = math.sin(a)
        jac[row, k] += -s * ln * sn
        jac[row + 1, k] += s * ln * c
        if col >= 0:
            jac[row, col] += s * c
            jac[row + 1, col] += s * sn


@nb.njit(cache=True, error_model="numpy")
def constraint_into(pk, q, c_out):
    """C(q1) into c_out: loop gaps (2K,) m then crank couplings (c−1,) rad (seed eq. 2)."""
    n_loops = pk.loop_a.shape[0]
    pa = np.empty(2)
    pb = np.empty(2)
    for i in range(n_loops):
        point_position(pk, q, pk.loop_a[i], pa)
        point_position(pk, q, pk.loop_b[i], pb)
        c_out[2 * i] = pa[0] - pb[0]
        c_out[2 * i + 1] = pa[1] - pb[1]
    c0 = pk.crank_link[0]
    for k in range(1, pk.crank_link.shape[0]):
        c_out[2 * n_loops + k - 1] = q[pk.crank_link[k]] - q[c0] - pk.crank_phase[k]


@nb.njit(cache=True, error_model="numpy")
def constraint(pk, q):
    """C(q1): loop gaps (2K,) m then crank couplings (c−1,) rad (seed eq. 2)."""
    c_out = np.zeros(2 * pk.loop_a.shape[0] + pk.crank_link.shape[0] - 1)
    constraint_into(pk, q, c_out)
    return c_out


@nb.njit(cache=True, error_model="numpy")
def m1_into(pk, q, m1):
    """M1 (n_q, n_q) of seed eq. 5 into m1: [M_A = ∂C/∂q1; M_B input selector]."""
    n_q = q.shape[0]
    n = n_q - pk.fdc_len.shape[0]
    n_loops = pk.loop_a.shape[0]
    n_cr = pk.crank_link.shape[0]
    m1[:, :] = 0.0
    for i in range(n_loops):
        point_jacobian(pk, q, pk.loop_a[i], 1.0, m1, 2 * i)
        point_jacobian(pk, q, pk.loop_b[i], -1.0, m1, 2 * i)
    r = 2 * n_loops
    for k in range(1, n_cr):
        m1[r, pk.crank_link[k]] = 1.0
        m1[r, pk.crank_link[0]] = -1.0
        r += 1
    m1[r, pk.crank_link[0]] = 1.0  # M_B: crank acceleration u_g (seed eq. 4)
    r += 1
    for j in range(n_q - n):
        m1[r + j, n + j] = 1.0  # M_B: FDC accelerations u_p


@nb.njit(cache=True, error_model="numpy")
def m1_matrix(pk, q):
    """M1 (n_q, n_q) of seed eq. 5: [M_A = ∂C/∂q1; M_B input selector]."""
    m1 = np.empty((q.shape[0], q.shape[0]))
    m1_into(pk, q, m1)
    return m1


@nb.njit(cache=True, error_model="numpy")
def h1_vector(pk, q, qd):
    """h1 (n_q,) of seed eq. 5: C̈ at q̈1 = 0 (h_A), zeros for the input rows."""
    n_loops = pk.loop_a.shape[0]
    h = np.zeros(q.shape[0])
    zero = np.zeros_like(q)
    pa = np.empty((3, 2))
    pb = np.empty((3, 2))
    for i in range(n_loops):
        point_kinematics(pk, q, qd, zero, pk.loop_a[i], pa)
        point_kinematics(pk, q, qd, zero, pk.loop_b[i], pb)
        h[2 * i] = pa[2, 0] - pb[2, 0]
        h[2 * i + 1] = pa[2, 1] - pb[2, 1]
    return h


@nb.njit(cache=True, error_model="numpy")
def lu_solve_inplace(m, x):
    """Solve m y = x in place (Gaussian elimination with partial pivoting; m is destroyed,
    x becomes y). Returns det(m), 0.0 when a pivot vanishes."""
    n = x.shape[0]
    det = 1.0
    for col in range(n):
        piv = col
        big = abs(m[col, col])
        for r in range(col + 1, n):
            if abs(m[r, col]) > big:
                big = abs(m[r, col])
                piv = r
        if big == 0.0:
            return 0.0
        if piv != col:
            for c in range(n):
                tmp = m[col, c]
                m[col, c] = m[piv, c]
                m[piv, c] = tmp
            tmp = x[col]
            x[col] = x[piv]
            x[piv] = tmp
            det = -det
        det *= m[col, col]
        inv = 1.0 / m[col, col]
        for r in range(col + 1, n):
            f = m[r, col] * inv
            if f != 0.0:
                for c in range(col + 1, n):
                    m[r, c] -= f * m[col, c]
                x[r] -= f * x[col]
    for r in range(n - 1, -1, -1):
        s = x[r]
        for c in range(r + 1, n):
            s -= m[r, c] * x[c]
        x[r] = s / m[r, r]
    return det


@nb.njit(cache=True, error_model="numpy")
def solve_dense(a, b):
    """Solve a x = b by Gaussian elimination with partial pivoting (small n).

    Returns
    -------
    x : (n,) array
    det : float
        det(a); 0.0 when a pivot vanishes (x is then not meaningful).
    """
    m = a.copy()
    x = b.copy()
    det = lu_solve_inplace(m, x)
    return x, det


@nb.njit(cache=True, error_model="numpy")
def assembly_residual_into(pk, q, crank, fdc, f):
    """F(q1) = [C(q1); θ_c0 − crank; l − fdc] into f (n_q,)."""
    n = q.shape[0] - fdc.shape[0]
    constraint_into(pk, q, f)
    r = 2 * pk.loop_a.shape[0] + pk.crank_link.shape[0] - 1
    f[r] = q[pk.crank_link[0]] - crank
    for j in range(fdc.shape[0]):
        f[r + 1 + j] = q[n + j] - fdc[j]


@nb.njit(cache=True, error_model="numpy")
def assembly_residual(pk, q, crank, fdc):
    """F(q1) = [C(q1); θ_c0 − crank; l − fdc] (n_q,)."""
    f = np.empty(q.shape[0])
    assembly_residual_into(pk, q, crank, fdc, f)
    return f


@nb.njit(cache=True, error_model="numpy")
def _loop_gap(pk, f):
    worst = 0.0
    for i in range(pk.loop_a.shape[0]):
        worst = max(worst, math.hypot(f[2 * i], f[2 * i + 1]))
    return worst


@nb.njit(cache=True, error_model="numpy")
def loop_residual(pk, q):
    """Largest loop gap |p_A − p_B| over the loops, m."""
    return _loop_gap(pk, constraint(pk, q))


@nb.njit(cache=True, error_model="numpy")
def _loop_rows_into(pk, q, f, jac):
    """Loop gaps f (2K,) m and their Jacobian jac (2K, n_q) = ∂f/∂q1, in one pass over the
    chain terms (each term's cos and sin once)."""
    jac[:, :] = 0.0
    for i in range(pk.loop_a.shape[0]):
        r = 2 * i
        f[r] = 0.0
        f[r + 1] = 0.0
        for side in range(2):
            pt = pk.loop_a[i] if side == 0 else pk.loop_b[i]
            sign = 1.0 if side == 0 else -1.0
            f[r] += sign * pk.point_ground[pt, 0]
            f[r + 1] += sign * pk.point_ground[pt, 1]
            for t in range(pk.term_ptr[pt], pk.term_ptr[pt + 1]):
                k = pk.term_link[t]
                s = sign * pk.term_sign[t]
                col = pk.len_col[pk.term_len[t]]
                ln = q[col] if col >= 0 else pk.lengths0[pk.term_len[t]]
                a = q[k] + pk.term_phi[t]
                c = math.cos(a)
                sn = math.sin(a)
                f[r] += s * ln * c
                f[r + 1] += s * ln * sn
                jac[r, k] -= s * ln * sn
                jac[r + 1, k] += s * ln * c
                if col >= 0:
                    jac[r, col] += s * c
                    jac[r + 1, col] += s * sn


@nb.njit(cache=True, error_model="numpy")
def solve_with_rates(pk, q0, crank, fdc, crank_rate, fdc_rate):
    """Newton (steps clipped to keep the branch) from q0 to the assembly at (crank, fdc), then
    q̇1 from M1 q̇1 = [0; θ̇; l̇] with the last factorisation.

    The inputs fix their columns of q1 exactly (the input crank, the cranks geared to it, the
    FDCs), so Newton runs on the 2K loop equations in the 2K other link angles (``dep_col``):
    the Schur complement of M1's input rows, whose determinant is ±det(M1) with a sign fixed
    by the design. The rates solve the same block: J_d q̇_d = −J_k q̇_k.

    Returns
    -------
    q, qd : (n_q,) arrays
    status : int
        STATUS_OK, STATUS_NO_CLOSURE or STATUS_SINGULAR.
    det : float
        det(J_d) = ±det(M1) at q (0.0 unless STATUS_OK): its sign tracks the branch.
    """
    n_q = q0.shape[0]
    n_r = pk.dep_col.shape[0]
    q = np.empty(n_q)
    qd = np.empty(n_q)
    status, det = solve_with_rates_into(
        pk,
        q0,
        crank,
        fdc,
        crank_rate,
        fdc_rate,
        q,
        qd,
        np.empty(n_r),
        np.empty((n_r, n_q)),
        np.empty((n_r, n_r)),
    )
    return q, qd, status, det


@nb.njit(cache=True, error_model="numpy")
def solve_with_rates_into(pk, q0, crank, fdc, crank_rate, fdc_rate, q, qd, f, jac, jd):
    """:func:`solve_with_rates` into q, qd (n_q,) with scratch f (2K,), jac (2K, n_q) and jd
    (2K, 2K); returns (status, det). q0 may be q."""
    n_q = q0.shape[0]
    n = n_q - fdc.shape[0]
    n_r = pk.dep_col.shape[0]
    for c in range(n_q):  # a loop: numba's slice assignment costs more
        q[c] = q0[c]
        qd[c] = 0.0
    c0 = pk.crank_link[0]
    q[c0] = crank
    qd[c0] = crank_rate
    for k in range(1, pk.crank_link.shape[0]):
        q[pk.crank_link[k]] = crank + pk.crank_phase[k]
        qd[pk.crank_link[k]] = crank_rate
    for j in range(fdc.shape[0]):
        q[n + j] = fdc[j]
        qd[n + j] = fdc_rate[j]
    for _ in range(NEWTON_MAX_ITER):
        _loop_rows_into(pk, q, f, jac)
        converged = _loop_gap(pk, f) <= RESIDUAL_TOL_M
        for r in range(n_r):
            for c in range(n_r):
                jd[r, c] = jac[r, pk.dep_col[c]]
        if converged:
            # rhs = −J_k q̇_k over the input columns (q̇ is zero in the others so far)
            for r in range(n_r):
                acc = 0.0
                for c in range(n_q):
                    acc -= jac[r, c] * qd[c]
                f[r] = acc
            det = lu_solve_inplace(jd, f)
            if det == 0.0 or not math.isfinite(det):
                return STATUS_SINGULAR, 0.0
            for c in range(n_r):
                qd[pk.dep_col[c]] = f[c]
            return STATUS_OK, det
        det = lu_solve_inplace(jd, f)
        if det == 0.0 or not math.isfinite(det):
            return STATUS_SINGULAR, 0.0
        biggest = 0.0
        for c in range(n_r):
            biggest = max(biggest, abs(f[c]))
        scale = 1.0 if biggest <= MAX_NEWTON_STEP_RAD else MAX_NEWTON_STEP_RAD / biggest
        for c in range(n_r):
            q[pk.dep_col[c]] -= scale * f[c]
    return STATUS_NO_CLOSURE, 0.0


@nb.njit(cache=True, error_model="numpy")
def newton(pk, q0, crank, fdc):
    """Newton on F(q1) = 0 from q0 (see :func:`solve_with_rates`).

    Returns
    -------
    q : (n_q,) array
    status : int
        STATUS_OK, STATUS_NO_CLOSURE or STATUS_SINGULAR.
    det : float
        det(J_d) = ±det(M1) at q (see :func:`solve_with_rates`).
    """
    q, _, status, det = solve_with_rates(pk, q0, crank, fdc, 0.0, np.zeros(fdc.shape[0]))
    return q, status, det


@nb.njit(cache=True, error_model="numpy")
def velocities(pk, q, crank_rate, fdc_rate):
    """q̇1 from M1 q̇1 = [0; θ̇_c0; l̇] (the first derivative of eq. 2 plus the inputs)."""
    n_q = q.shape[0]
    rhs = np.zeros(n_q)
    r = n_q - fdc_rate.shape[0] - 1
    rhs[r] = crank_rate
    rhs[r + 1 :] = fdc_rate
    qd, _ = solve_dense(m1_matrix(pk, q), rhs)
    return qd


@nb.njit(cache=True, error_model="numpy")
def accelerations(pk, q, qd, u1):
    """q̈1 from seed eq. 5: M1 q̈1 = −h1 + B1 u1, u1 = [u_g, u_p] (rad/s², m/s²)."""
    n_q = q.shape[0]
    rhs = -h1_vector(pk, q, qd)
    r = n_q - u1.shape[0]
    for j in range(u1.shape[0]):
        rhs[r + j] += u1[j]  # B1 = [0; I]
    qdd, _ = solve_dense(m1_matrix(pk, q), rhs)
    return qdd


@nb.njit(cache=True, error_model="numpy")
def continue_to(pk, q0, crank0, fdc0, crank1, fdc1, max_step):
    """Follow the branch of q0 (assembled at crank0, fdc0) to (crank1, fdc1) along a straight
    path in (crank, fdc), with a tangent predictor, Newton corrector and step halving.

    Returns
    -------
    q : (n_q,) array
        The last assembled configuration (at the target when status is STATUS_OK).
    status : int
    s_fail : float
        Path parameter in [0, 1] reached (1.0 on success).
    """
    q = q0.copy()
    n_f = fdc0.shape[0]
    d_crank = crank1 - crank0
    d_fdc = fdc1 - fdc0
    span = abs(d_crank)
    for j in range(n_f):
        # an FDC metre counts like a radian per 10 mm: a fine path through large FDC changes
        span = max(span, abs(d_fdc[j]) * 100.0)
    if span == 0.0:
        q, status, _ = newton(pk, q, crank1, fdc1)
        return q, status, 1.0 if status == STATUS_OK else 0.0
    ds = min(1.0, max_step / span)
    ds_min = MIN_CONTINUATION_STEP_RAD / span
    s = 0.0
    _, _, _, det0 = solve_with_rates(pk, q, crank0, fdc0, 0.0, np.zeros(n_f))
    while s < 1.0:
        step = min(ds, 1.0 - s)
        tangent = velocities(pk, q, d_crank, d_fdc)
        q_pred = q + step * tangent
        target_fdc = fdc0 + (s + step) * d_fdc
        q_new, status, det = newton(pk, q_pred, crank0 + (s + step) * d_crank, target_fdc)
        if status == STATUS_OK and det * det0 > 0.0:
            q = q_new
            s += step
            ds = min(2.0 * ds, max_step / span)
        else:
            ds = 0.5 * step
            if ds < ds_min:
                if status == STATUS_OK:
                    status = STATUS_SINGULAR
                return q, status, s
    return q, STATUS_OK, 1.0


@nb.njit(cache=True, error_model="numpy")
def sweep(pk, q0, crank0, crank_angles, fdc, max_step):
    """Assemble at every crank angle (increasing, rad) starting from q0 at crank0.

    Returns
    -------
    qs : (N, n_q) array
    status : int
    n_done : int
        Number of crank angles assembled.
    """
    n_pts = crank_angles.shape[0]
    qs = np.full((n_pts, q0.shape[0]), np.nan)
    q = q0.copy()
    c = crank0
    for i in range(n_pts):
        q, status, _ = continue_to(pk, q, c, fdc, crank_angles[i], fdc, max_step)
        if status != STATUS_OK:
            return qs, status, i
        qs[i] = q
        c = crank_angles[i]
    return qs, STATUS_OK, n_pts


@nb.njit(cache=True, error_model="numpy")
def newton_many(pk, q0s, cranks, fdcs, qs, status):
    """Newton from each start q0s[b] to the assembly at (cranks[b], fdcs[b]), no continuation.

    For warm starts: each configuration is solved from a nearby solution (the same crank angle
    and FDCs of a slightly different geometry), so Newton converges in a few iterations and no
    path has to be followed. Which branch it lands on is the caller's to check (Newton's clipped
    steps keep the branch of a close start, not of a far one).

    Parameters
    ----------
    q0s : (B, n_q) array
        Starting configurations q1 (rad, m).
    cranks : (B,) array
        Input crank angles, rad.
    fdcs : (B, m) array
        FDC lengths, m.
    qs : (B, n_q) array
        Written with the solutions (the last iterate where Newton failed).
    status : (B,) int array
        Written with STATUS_OK, STATUS_NO_CLOSURE or STATUS_SINGULAR.
    """
    n_b, n_q = q0s.shape
    n_r = pk.dep_col.shape[0]
    f = np.empty(n_r)
    jac = np.empty((n_r, n_q))
    jd = np.empty((n_r, n_r))
    qd = np.empty(n_q)
    q = np.empty(n_q)
    zero = np.zeros(fdcs.shape[1])
    for b in range(n_b):
        st, _ = solve_with_rates_into(pk, q0s[b], cranks[b], fdcs[b], 0.0, zero, q, qd, f, jac, jd)
        for c in range(n_q):
            qs[b, c] = q[c]
        status[b] = st


@nb.njit(cache=True, error_model="numpy")
def positions_many(pk, qs, which, out):
    """Positions of the packed points ``which`` (W,) at each configuration: out (B, W, 2), KS
    plane, m."""
    tmp = np.empty(2)
    for b in range(qs.shape[0]):
        for w in range(which.shape[0]):
            point_position(pk, qs[b], which[w], tmp)
            out[b, w, 0] = tmp[0]
            out[b, w, 1] = tmp[1]


@nb.njit(cache=True, error_model="numpy")
def _point_differential(pk, i, ct, st, lt, dq, d_lengths0, d_phi, d_ground, out):
    """dp_i (2,) into out: the change of packed point i's position (seed eq. 1) for changes dq
    of q1 and, at fixed q1, of the sub-lengths (d_lengths0 (L,), FDC entries excepted: those are
    columns of q1), the directions (d_phi (T,)) and the stationary joints (d_ground (P, 2)).
    ct, st, lt (T,): each chain term's cos, sin and length at the configuration."""
    dx = d_ground[i, 0]
    dy = d_ground[i, 1]
    for t in range(pk.term_ptr[i], pk.term_ptr[i + 1]):
        ln_ix = pk.term_len[t]
        col = pk.len_col[ln_ix]
        dl = dq[col] if col >= 0 else d_lengths0[ln_ix]
        da = dq[pk.term_link[t]] + d_phi[t]
        s = pk.term_sign[t]
        # d(l u(a)) = dl u(a) + l da u⊥(a)
        dx += s * (dl * ct[t] - lt[t] * da * st[t])
        dy += s * (dl * st[t] + lt[t] * da * ct[t])
    out[0] = dx
    out[1] = dy


@nb.njit(cache=True, error_model="numpy")
def sensitivities_many(
    pk, qs, d_lengths0, d_phi, d_ground, d_phase, d_fdc, which, pairs, dq, dpair
):
    """How assembled configurations move with the geometry: implicit differentiation of the
    loop closures C(q1, x) = 0 (seed eq. 2) in parameters x_j.

    For each parameter j the inputs move by their own derivatives (the cranks geared to the
    input by d_phase, the FDC columns by d_fdc); the loop gaps that opens at fixed dependent
    angles, g = ∂C/∂x_j + J_in q̇_in, are closed by the dependent angles: J_d dq_d = −g (J_d the
    Newton block of :func:`solve_with_rates`). Exact to first order, for one factorisation per
    configuration.

    Parameters
    ----------
    qs : (B, n_q) array
        Assembled configurations.
    d_lengths0 : (J, L) array
        Change of ``pk.lengths0`` per unit of each parameter, m (FDC entries unused).
    d_phi : (J, T) array
        Change of ``pk.term_phi``, rad.
    d_ground : (J, P, 2) array
        Change of ``pk.point_ground``, m.
    d_phase : (J, c) array
        Change of ``pk.crank_phase``, rad.
    d_fdc : (B, J, m) array
        Change of each configuration's FDC lengths, m.
    which : (W,) int array
        Packed points of the vector pairs.
    pairs : (K, 4) int array
        Vector pairs u = p_a − p_b, v = p_c − p_d as indices [a, b, c, d] into ``which``.
    dq : (B, J, n_q) array
        Written with dq1/dx_j (rad, m per unit).
    dpair : (B, J, K, 4) array
        Written with the change per unit of x_j of [u × v, u · v, |u|, |v|] of each pair
        (:func:`vector_pairs_many`).
    """
    n_b, n_q = qs.shape
    n_j = d_lengths0.shape[0]
    n_r = pk.dep_col.shape[0]
    n_t = pk.term_link.shape[0]
    n = n_q - pk.fdc_len.shape[0]
    f = np.empty(n_r)
    jac = np.empty((n_r, n_q))
    jd = np.empty((n_r, n_r))
    rhs = np.empty((n_r, n_j))
    ct = np.empty(n_t)
    st = np.empty(n_t)
    lt = np.empty(n_t)
    pa = np.empty(2)
    pb = np.empty(2)
    n_w = which.shape[0]
    pw = np.empty((n_w, 2))
    dpw = np.empty((n_w, 2))
    for b in range(n_b):
        q = qs[b]
        _loop_rows_into(pk, q, f, jac)
        for w in range(n_w):
            point_position(pk, q, which[w], pa)
            pw[w, 0] = pa[0]
            pw[w, 1] = pa[1]
        for t in range(n_t):
            a = q[pk.term_link[t]] + pk.term_phi[t]
            ct[t] = math.cos(a)
            st[t] = math.sin(a)
            col = pk.len_col[pk.term_len[t]]
            lt[t] = q[col] if col >= 0 else pk.lengths0[pk.term_len[t]]
        for j in range(n_j):
            dqj = dq[b, j]
            dqj[:] = 0.0
            for k in range(1, pk.crank_link.shape[0]):
                dqj[pk.crank_link[k]] = d_phase[j, k]
            for m_ in range(n_q - n):
                dqj[n + m_] = d_fdc[b, j, m_]
            for i in range(pk.loop_a.shape[0]):
                _point_differential(
                    pk, pk.loop_a[i], ct, st, lt, dqj, d_lengths0[j], d_phi[j], d_ground[j], pa
                )
                _point_differential(
                    pk, pk.loop_b[i], ct, st, lt, dqj, d_lengths0[j], d_phi[j], d_ground[j], pb
                )
                rhs[2 * i, j] = pb[0] - pa[0]
                rhs[2 * i + 1, j] = pb[1] - pa[1]
        for r in range(n_r):
            for c in range(n_r):
                jd[r, c] = jac[r, pk.dep_col[c]]
        _lu_solve_columns(jd, rhs)
        for j in range(n_j):
            dqj = dq[b, j]
            for c in range(n_r):
                dqj[pk.dep_col[c]] = rhs[c, j]
            for w in range(n_w):
                _point_differential(
                    pk, which[w], ct, st, lt, dqj, d_lengths0[j], d_phi[j], d_ground[j], pa
                )
                dpw[w, 0] = pa[0]
                dpw[w, 1] = pa[1]
            for k in range(pairs.shape[0]):
                a_, b_, c_, d_ = pairs[k, 0], pairs[k, 1], pairs[k, 2], pairs[k, 3]
                ux = pw[a_, 0] - pw[b_, 0]
                uy = pw[a_, 1] - pw[b_, 1]
                vx = pw[c_, 0] - pw[d_, 0]
                vy = pw[c_, 1] - pw[d_, 1]
                dux = dpw[a_, 0] - dpw[b_, 0]
                duy = dpw[a_, 1] - dpw[b_, 1]
                dvx = dpw[c_, 0] - dpw[d_, 0]
                dvy = dpw[c_, 1] - dpw[d_, 1]
                dpair[b, j, k, 0] = dux * vy - duy * vx + ux * dvy - uy * dvx
                dpair[b, j, k, 1] = dux * vx + duy * vy + ux * dvx + uy * dvy
                dpair[b, j, k, 2] = (ux * dux + uy * duy) / math.hypot(ux, uy)
                dpair[b, j, k, 3] = (vx * dvx + vy * dvy) / math.hypot(vx, vy)


@nb.njit(cache=True, error_model="numpy")
def _lu_solve_columns(m, x):
    """Solve m y = x for every column of x (n, J) in place (Gaussian elimination with partial
    pivoting, as :func:`lu_solve_inplace`; m is destroyed). A vanishing pivot leaves NaN."""
    n, n_j = x.shape
    for col in range(n):
        piv = col
        big = abs(m[col, col])
        for r in range(col + 1, n):
            if abs(m[r, col]) > big:
                big = abs(m[r, col])
                piv = r
        if big == 0.0:
            x[:, :] = np.nan
            return
        if piv != col:
            for c in range(n):
                tmp = m[col, c]
                m[col, c] = m[piv, c]
                m[piv, c] = tmp
            for c in range(n_j):
                tmp = x[col, c]
                x[col, c] = x[piv, c]
                x[piv, c] = tmp
        inv = 1.0 / m[col, col]
        for r in range(col + 1, n):
            f = m[r, col] * inv
            if f != 0.0:
                for c in range(col + 1, n):
                    m[r, c] -= f * m[col, c]
                for c in range(n_j):
                    x[r, c] -= f * x[col, c]
    for r in range(n - 1, -1, -1):
        for j in range(n_j):
            s = x[r, j]
            for c in range(r + 1, n):
                s -= m[r, c] * x[c, j]
            x[r, j] = s / m[r, r]


@nb.njit(cache=True, error_model="numpy")
def vector_pairs_many(pk, qs, pairs, out):
    """For each pair of point-to-point vectors u = p_a − p_b, v = p_c − p_d (pairs (K, 4) of
    packed point indices [a, b, c, d]) at each configuration: out (B, K, 4) with
    [u × v, u · v, |u|, |v|] (m², m², m, m) in the KS plane."""
    pa = np.empty(2)
    pb = np.empty(2)
    pc = np.empty(2)
    pd = np.empty(2)
    for b in range(qs.shape[0]):
        for k in range(pairs.shape[0]):
            point_position(pk, qs[b], pairs[k, 0], pa)
            point_position(pk, qs[b], pairs[k, 1], pb)
            point_position(pk, qs[b], pairs[k, 2], pc)
            point_position(pk, qs[b], pairs[k, 3], pd)
            ux = pa[0] - pb[0]
            uy = pa[1] - pb[1]
            vx = pc[0] - pd[0]
            vy = pc[1] - pd[1]
            out[b, k, 0] = ux * vy - uy * vx
            out[b, k, 1] = ux * vx + uy * vy
            out[b, k, 2] = math.hypot(ux, uy)
            out[b, k, 3] = math.hypot(vx, vy)


@nb.njit(cache=True, error_model="numpy")
def all_points(pk, q, qd, qdd):
    """Positions, velocities, accelerations of every packed point: (3, P, 2)."""
    n_pts = pk.term_ptr.shape[0] - 1
    out = np.empty((3, n_pts, 2))
    tmp = np.empty((3, 2))
    for i in range(n_pts):
        point_kinematics(pk, q, qd, qdd, i, tmp)
        out[:, i, :] = tmp
    return out


# ---------------------------------------------------------------------------------------------
# The Python API


class LinkageError(ValueError):
    """A KS that cannot assemble: names the loop, crank angle and gap."""


#: the largest crank angle reduced to one turn to 1e-9 rad: a million turns. Reducing x modulo
#: the double nearest 2π (2.4e-16 short) is off by 2.4e-16 rad per turn, and x itself is only
#: resolved to ulp(x) ≈ 9e-10 rad at 6.3e6 rad; beyond that a pose would be arbitrary
MAX_CRANK_RAD = 2 * math.pi * 1e6


def _check_crank_angle(crank_rad: float) -> None:
    if not abs(crank_rad) <= MAX_CRANK_RAD:  # also refuses NaN
        raise LinkageError(
            f"crank angle {crank_rad:g} rad is not finite or beyond {MAX_CRANK_RAD:.3g} rad (a "
            "million turns), where a double no longer resolves it to 1e-9 rad; reduce it to one "
            "turn first (exactly, in degrees: math.fmod(angle_deg, 360))"
        )


@dataclass(frozen=True)
class Linkage:
    """A design's linkage system, packed and assembled on its named branch.

    Attributes
    ----------
    design : Design
    system : str
        ``"ks"`` (the massless KS, seed §III-A) or ``"rigid"`` (rods taken as rigid links, so the
        humerus and radius take the pose the KS imposes).
    packed, index
        The compiled-kernel form and its names.
    q_ref : (n_q,) array
        The assembly at the design's reference crank angle and nominal FDCs.
    crank_ref : float
        Reference crank angle, rad.
    """

    design: Design
    system: str
    packed: PackedLinkage
    index: LinkageIndex
    q_ref: np.ndarray
    crank_ref: float

    @property
    def fdc_nominal_m(self) -> np.ndarray:
        return np.array([mm_to_m(f.nominal_mm) for f in self.design.fdcs.values()])

    def fdc_vector(self, fdc_mm: dict[str, float] | None = None, check: bool = True) -> np.ndarray:
        """FDC lengths (m,) in m from nominal values overridden by ``{name: mm}``."""
        values = self.fdc_nominal_m.copy()
        for name, mm in (fdc_mm or {}).items():
            if name not in self.design.fdcs:
                raise LinkageError(
                    f"unknown FDC {name!r} for design {self.design.name}; "
                    f"its FDCs are {', '.join(self.design.fdcs)}"
                )
            f = self.design.fdcs[name]
            if check and not (f.min_mm <= mm <= f.max_mm):
                raise LinkageError(
                    f"FDC {name} = {mm:g} mm is outside the bounds of design "
                    f"{self.design.name}: {f.min_mm:g}–{f.max_mm:g} mm (nominal {f.nominal_mm:g})"
                )
            values[self.index.fdcs.index(name)] = mm_to_m(mm)
        return values

    def assemble(self, crank_rad: float, fdc_m: np.ndarray | None = None) -> np.ndarray:
        """q1 (n_q,) at a crank angle, on the design's branch (continuation from the reference).

        Raises
        ------
        LinkageError
            When a loop cannot close or the path crosses a lock/toggle point, or when the
            angle is not finite or beyond :data:`MAX_CRANK_RAD`.
        """
        _check_crank_angle(crank_rad)
        fdc = self.fdc_nominal_m if fdc_m is None else np.asarray(fdc_m, dtype=float)
        q = self._continue(self.q_ref, self.crank_ref, self.fdc_nominal_m, self.crank_ref, fdc)
        target = self.crank_ref + (crank_rad - self.crank_ref) % (2 * math.pi)
        q = self._continue(q, self.crank_ref, fdc, target, fdc)
        return q

    def sweep(
        self, fdc_m: np.ndarray | None = None, points: int = 360, crank0_rad: float | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """One crank revolution: crank angles (N,) rad and q1 (N, n_q), continuous angles.

        The revolution starts at ``crank0_rad`` (default: the reference) and the configuration
        after a full turn is checked against the start (a branch jump would break periodicity).
        """
        if points < 2:
            raise LinkageError(f"a sweep needs at least 2 points, got {points}")
        fdc = self.fdc_nominal_m if fdc_m is None else np.asarray(fdc_m, dtype=float)
        start = self.crank_ref if crank0_rad is None else crank0_rad
        _check_crank_angle(start)
        q_start = self.assemble(start, fdc)
        c_start = q_start[self.packed.crank_link[0]]
        cranks = c_start + np.arange(1, points + 1) * (2 * math.pi / points)
        qs, status, n_done = sweep(
            self.packed, q_start, c_start, cranks, fdc, CONTINUATION_STEP_RAD
        )
        if status != STATUS_OK:
            q_last = q_start if n_done == 0 else qs[n_done - 1]
            c_last = c_start if n_done == 0 else cranks[n_done - 1]
            self._raise(q_last, cranks[n_done], fdc, status, c_last)
        wrap = (qs[-1] - q_start)[: len(self.index.links)]
        turns = np.round(wrap / (2 * math.pi))
        if np.max(np.abs(wrap - 2 * math.pi * turns)) > 1e-6:
            worst = int(np.argmax(np.abs(wrap - 2 * math.pi * turns)))
            raise LinkageError(
                f"design {self.design.name}: after a full crank revolution "
                f"{self.index.angles[worst]} differs by {rad_to_deg(wrap[worst]):.3f}° from its "
                "start: the assembly changed branch; choose FDC settings nearer nominal"
            )
        # roll so the sweep begins at its start angle and ends one step before a full turn
        qs = np.vstack([q_start[None, :], qs[:-1]])
        return np.concatenate([[c_start], cranks[:-1]]), qs

    def points(self, q, qd=None, qdd=None) -> np.ndarray:
        """Positions, velocities and accelerations (3, P, 2) of every point, KS plane, SI."""
        q = np.asarray(q, dtype=float)
        qd = np.zeros_like(q) if qd is None else np.asarray(qd, dtype=float)
        qdd = np.zeros_like(q) if qdd is None else np.asarray(qdd, dtype=float)
        return all_points(self.packed, q, qd, qdd)

    def joint_positions(self, q) -> dict[str, np.ndarray]:
        """Joint name -> position (2,) m in the KS plane (body y, body z)."""
        p = self.points(q)[0]
        return {j: p[i] for j, i in self.index.joints.items()}

    def velocities(self, q, crank_rate: float, fdc_rate=None) -> np.ndarray:
        """q̇1 (n_q,) for a crank rate (rad/s) and FDC rates (m/s)."""
        fdc_rate = np.zeros(len(self.index.fdcs)) if fdc_rate is None else fdc_rate
        return velocities(
            self.packed, np.asarray(q, float), float(crank_rate), np.asarray(fdc_rate, float)
        )

    def accelerations(self, q, qd, crank_acc: float, fdc_acc=None) -> np.ndarray:
        """q̈1 (n_q,) from seed eq. 5 for u1 = [crank_acc, fdc_acc]."""
        fdc_acc = np.zeros(len(self.index.fdcs)) if fdc_acc is None else fdc_acc
        u1 = np.concatenate([[crank_acc], fdc_acc]).astype(float)
        return accelerations(self.packed, np.asarray(q, float), np.asarray(qd, float), u1)

    def residual(self, q) -> float:
        """Largest loop gap, m."""
        return float(loop_residual(self.packed, np.asarray(q, dtype=float)))

    def angle(self, q, link: str) -> float:
        return float(q[self.index.links.index(link)])

    def shoulder_elbow(self, q) -> tuple[float, float]:
        """Shoulder angle (humerus link angle) and elbow angle (radius relative to humerus), rad,
        wrapped to (−π, π]."""
        ts = self.angle(q, self.design.wing.humerus)
        te = self.angle(q, self.design.wing.radius) - ts
        return wrap_angle(ts), wrap_angle(te)

    # -- internals -------------------------------------------------------------------------

    def _continue(self, q, crank0, fdc0, crank1, fdc1):
        q_new, status, s = continue_to(
            self.packed, q, crank0, fdc0, crank1, fdc1, CONTINUATION_STEP_RAD
        )
        if status != STATUS_OK:
            crank_at = crank0 + s * (crank1 - crank0)
            fdc_at = fdc0 + s * (fdc1 - fdc0)
            self._raise(q_new, crank1 if s >= 1.0 else crank_at, fdc1, status, crank_at, fdc_at)
        return q_new

    def _raise(self, q_last, crank_target, fdc, status, crank_last, fdc_last=None):
        """Turn a kernel failure into a LinkageError naming the loop, crank angle and gap."""
        fdc_last = fdc if fdc_last is None else fdc_last
        gaps = closest_gaps(self, q_last, crank_target, fdc)
        worst = first_failing_loop(self, gaps, GAP_REPORT_TOL_M)
        settings = ", ".join(
            f"{n} = {m_to_mm(v):.3f} mm" for n, v in zip(self.index.fdcs, fdc, strict=True)
        )
        bounds = ", ".join(f"{n} {f.min_mm:g}–{f.max_mm:g}" for n, f in self.design.fdcs.items())
        nominal = np.allclose(fdc, self.fdc_nominal_m, rtol=0.0, atol=1e-12)
        advice = (
            "the geometry itself does not revolve: check the design's lengths"
            if nominal
            else f"keep the FDCs inside the design's bounds ({bounds} mm)"
        )
        crank_deg = rad_to_deg(wrap_angle(crank_target))
        if status == STATUS_SINGULAR or worst is None:
            worst = singular_loop(self, q_last)
            raise LinkageError(
                f"design {self.design.name}: {self.index.loops[worst]} (closing at "
                f"{self.index.loop_joints[worst]}) reaches a lock/toggle point near crank "
                f"{rad_to_deg(wrap_angle(crank_last)):.2f}° with {settings}; past it the assembly "
                f"would jump branch; {advice}"
            )
        raise LinkageError(
            f"design {self.design.name}: {self.index.loops[worst]} (closing at "
            f"{self.index.loop_joints[worst]}) cannot close at crank {crank_deg:.2f}°: the gap is "
            f"at least {m_to_mm(gaps[worst]):.3f} mm with {settings}; {advice}"
        )


def assemble_many(
    pk: PackedLinkage, q0s: np.ndarray, cranks: np.ndarray, fdcs: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Newton from warm starts at many (crank, FDC) settings at once (:func:`newton_many`).

    Parameters
    ----------
    pk : PackedLinkage
        The system, possibly with changed lengths, stationary joints, directions or crank
        phases (``pk._replace(...)``; the topology must be the one of ``q0s``).
    q0s : (B, n_q) array
        Starts, rad and m.
    cranks : (B,) array
        Input crank angles, rad.
    fdcs : (B, m) array
        FDC lengths, m.

    Returns
    -------
    qs : (B, n_q) array
    status : (B,) int array
        STATUS_OK where a configuration assembled. The branch is not checked.
    """
    q0s = np.ascontiguousarray(q0s, dtype=float)
    qs = np.empty_like(q0s)
    status = np.empty(q0s.shape[0], dtype=np.int64)
    newton_many(
        pk,
        q0s,
        np.ascontiguousarray(cranks, dtype=float),
        np.ascontiguousarray(fdcs, dtype=float),
        qs,
        status,
    )
    return qs, status


def point_positions(
    pk: PackedLinkage, qs: np.ndarray, which: np.ndarray | None = None
) -> np.ndarray:
    """Positions (B, W, 2) m of packed points at configurations qs (B, n_q), KS plane.

    Parameters
    ----------
    which : (W,) int array, optional
        Packed point indices (default every point, W = P).
    """
    qs = np.ascontiguousarray(np.atleast_2d(qs), dtype=float)
    if which is None:
        which = np.arange(pk.term_ptr.shape[0] - 1)
    which = np.ascontiguousarray(which, dtype=np.int64)
    out = np.empty((qs.shape[0], which.shape[0], 2))
    positions_many(pk, qs, which, out)
    return out


def sensitivities(
    pk: PackedLinkage,
    qs: np.ndarray,
    d_packed: dict[str, np.ndarray],
    d_fdc: np.ndarray,
    pairs: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """How assembled configurations and vector pairs move with J geometry parameters x
    (:func:`sensitivities_many`).

    Parameters
    ----------
    qs : (B, n_q) array
    d_packed : dict
        Per unit of each parameter, the change of the packed arrays ``lengths0`` (J, L),
        ``term_phi`` (J, T), ``point_ground`` (J, P, 2) and ``crank_phase`` (J, c).
    d_fdc : (B, J, m) array
        Change of each configuration's FDC lengths per unit of each parameter, m.
    pairs : (K, 4) int array, optional
        Vector pairs as packed point indices, as :func:`vector_pairs` takes them.

    Returns
    -------
    dq : (B, J, n_q) array
        dq1/dx_j.
    dpair : (B, J, K, 4) array
        d/dx_j of [u × v, u · v, |u|, |v|] of each pair.
    """
    qs = np.ascontiguousarray(np.atleast_2d(qs), dtype=float)
    pairs = np.zeros((0, 4), dtype=np.int64) if pairs is None else np.asarray(pairs)
    which, inverse = np.unique(pairs.astype(np.int64), return_inverse=True)
    n_b, n_j = qs.shape[0], d_packed["lengths0"].shape[0]
    dq = np.empty((n_b, n_j, qs.shape[1]))
    dpair = np.empty((n_b, n_j, pairs.shape[0], 4))
    sensitivities_many(
        pk,
        qs,
        np.ascontiguousarray(d_packed["lengths0"], dtype=float),
        np.ascontiguousarray(d_packed["term_phi"], dtype=float),
        np.ascontiguousarray(d_packed["point_ground"], dtype=float),
        np.ascontiguousarray(d_packed["crank_phase"], dtype=float),
        np.ascontiguousarray(d_fdc, dtype=float),
        np.ascontiguousarray(which, dtype=np.int64),
        np.ascontiguousarray(inverse.reshape(pairs.shape), dtype=np.int64),
        dq,
        dpair,
    )
    return dq, dpair


def vector_pairs(pk: PackedLinkage, qs: np.ndarray, pairs: np.ndarray) -> np.ndarray:
    """Products of point-to-point vector pairs at configurations qs (B, n_q): (B, K, 4) with
    [u × v, u · v, |u|, |v|] for u = p_a − p_b, v = p_c − p_d, pairs (K, 4) = [a, b, c, d]
    packed point indices (:func:`vector_pairs_many`)."""
    qs = np.ascontiguousarray(np.atleast_2d(qs), dtype=float)
    pairs = np.ascontiguousarray(pairs, dtype=np.int64).reshape(-1, 4)
    out = np.empty((qs.shape[0], pairs.shape[0], 4))
    vector_pairs_many(pk, qs, pairs, out)
    return out


def wrap_angle(a):
    """Wrap angles to (−π, π]."""
    return (
        -((-np.asarray(a) + math.pi) % (2 * math.pi) - math.pi)
        if np.ndim(a)
        else float(-((-a + math.pi) % (2 * math.pi) - math.pi))
    )


def loop_order(pk: PackedLinkage) -> list[tuple[int, list[int]]]:
    """The loops in the order they close, each with the link angles it determines.

    A loop's equations involve the angles of the links along its two chains. Starting from the
    cranks, the next loop is the one with the fewest angles not yet determined (two for a dyad,
    as in every loop of ks7 and mimic): those are its own. A loop can only fail to close, or
    lock, given the loops before it; its own angles are where the failure shows.

    Returns
    -------
    list of (loop index, own link columns of q1)
    """
    n_loops = pk.loop_a.shape[0]
    involved = []
    for i in range(n_loops):
        cols = set()
        for pt in (pk.loop_a[i], pk.loop_b[i]):
            cols |= {int(k) for k in pk.term_link[pk.term_ptr[pt] : pk.term_ptr[pt + 1]]}
        involved.append(cols)
    known = {int(k) for k in pk.crank_link}
    order = []
    remaining = list(range(n_loops))
    while remaining:
        nxt = min(remaining, key=lambda i: (len(involved[i] - known), i))
        own = sorted(involved[nxt] - known)
        order.append((nxt, own))
        known |= set(own)
        remaining.remove(nxt)
    return order


def closest_gaps(lk: Linkage, q_start, crank, fdc) -> np.ndarray:
    """Per-loop gaps (K,) m when the loops are closed one at a time (:func:`loop_order`), each by
    least squares over its own angles with the earlier loops' angles held: a loop that cannot
    close keeps its gap instead of spreading it over the loops it hangs from."""
    from scipy.optimize import least_squares

    n = len(lk.index.links)
    q = np.asarray(q_start, dtype=float).copy()
    q[n:] = fdc
    q[lk.packed.crank_link[0]] = crank
    for k in range(1, len(lk.packed.crank_link)):
        q[lk.packed.crank_link[k]] = crank + lk.packed.crank_phase[k]
    gaps = np.zeros(len(lk.index.loops))
    for i, own in loop_order(lk.packed):

        def gap_of(x, i=i, own=own):
            q[own] = x
            c = constraint(lk.packed, q)
            return c[2 * i : 2 * i + 2]

        if own:
            sol = least_squares(gap_of, q[own], xtol=1e-14, ftol=1e-14, gtol=1e-14, max_nfev=2000)
            q[own] = sol.x
        gaps[i] = float(np.hypot(*gap_of(q[own])))
    return gaps


def first_failing_loop(lk: Linkage, gaps: np.ndarray, tol_m: float) -> int | None:
    """The earliest loop in :func:`loop_order` whose gap exceeds tol_m, or None."""
    for i, _ in loop_order(lk.packed):
        if gaps[i] > tol_m:
            return i
    return None


def singular_loop(lk: Linkage, q) -> int:
    """The loop that locks at q: the earliest in :func:`loop_order` whose own angles carry the
    direction in which M1 is (nearly) singular.

    Downstream loops move along with a locking loop, upstream ones do not: M1 is block
    triangular in loop order, so its least singular right vector vanishes on the angles of
    the loops before the locking one.
    """
    m1 = m1_matrix(lk.packed, np.asarray(q, dtype=float))
    _, _, vt = np.linalg.svd(m1)
    weight = vt[-1] ** 2
    order = loop_order(lk.packed)
    owned = [float(weight[own].sum()) for _, own in order]
    biggest = max(owned)
    for (i, _), w in zip(order, owned, strict=True):
        if w >= SINGULAR_WEIGHT_SHARE * biggest:
            return i
    return order[0][0]


def build(design: Design, system: str = "ks") -> Linkage:
    """Pack a design's linkage system and assemble it at the reference crank angle.

    Raises
    ------
    LinkageError
        If Newton cannot close the loops from the design's ``[assembly]`` guess.
    """
    packed, index = pack(design, system)
    crank_ref = deg_to_rad(design.assembly.crank_deg)
    q0 = np.zeros(index.n_q)
    for k, angle in enumerate(index.angles):
        if k == packed.crank_link[0]:
            q0[k] = crank_ref
        else:
            q0[k] = deg_to_rad(design.assembly.guess_deg[angle])
    fdc = np.array([mm_to_m(f.nominal_mm) for f in design.fdcs.values()])
    q0[len(index.links) :] = fdc
    for k in range(1, len(packed.crank_link)):
        q0[packed.crank_link[k]] = crank_ref + packed.crank_phase[k]
    q, status, _ = newton(packed, q0, crank_ref, fdc)
    lk = Linkage(design, system, packed, index, q, crank_ref)
    if status != STATUS_OK:
        gaps = closest_gaps(lk, q0, crank_ref, fdc)
        worst = first_failing_loop(lk, gaps, GAP_REPORT_TOL_M)
        worst = int(np.argmax(gaps)) if worst is None else worst
        raise LinkageError(
            f"design {design.name}: the [assembly] guess does not close {index.loops[worst]} "
            f"(closing at {index.loop_joints[worst]}) at crank {design.assembly.crank_deg:g}° "
            f"(closest gap {_mm_text(m_to_mm(gaps[worst]))} mm); check the lengths or give a guess "
            "nearer the intended branch"
        )
    return lk


def _mm_text(mm: float) -> str:
    """A length as a message shows it: 3 decimals, or 3 digits where it is huge."""
    return f"{mm:.3f}" if abs(mm) < 1e6 else f"{mm:.3g}"
