"""Compiled rollouts and batches, and the ``simulate`` API for notebooks.

The whole rollout runs inside numba (:func:`rollout`): no Python call per step. It releases
the GIL, so a batch of rollouts runs the same compiled kernel on threads, one per core
(:func:`aerobat.flight.simulate_batch`): one specialization serves single rollouts, batches and
the tests, which keeps the first-call compilation short (docs/performance.md). The steps run
on borrowed views of the Model and the workspace (:mod:`aerobat._borrow`): numba's reference
counts on them are a null test, not an atomic operation, which had been 45 % of a step.
:func:`pack_model` turns a design and settings into the flat arrays of
:class:`aerobat.dynamics.Model`, once; :func:`aerobat.flight.simulate` returns a
:class:`~aerobat.flight.Trajectory` of named arrays (the ``aerobat simulate`` HDF5 layout).
"""

from __future__ import annotations

import itertools
import math
import threading
from dataclasses import dataclass, field

import numba as nb
import numpy as np

from aerobat import dynamics as dyn
from aerobat import limits, steps
from aerobat._borrow import borrowed
from aerobat.design import GROUND, Design, DesignError, digest, tree_order
from aerobat.design.settings import SegmentPlanform, Settings
from aerobat.integrate import new_workspace, pitch_angle, rk4_step, solve_ks
from aerobat.limits import step_count
from aerobat.linkage import (
    Linkage,
    LinkageError,
    all_points,
    build,
    closest_gaps,
    loop_residual,
    solve_with_rates,
    wrap_angle,
)
from aerobat.planform import (
    Outline,
    PlateProperties,
    chordwise_strips,
    plate_properties,
    spanwise_strips,
)
from aerobat.so3 import rot_x, rot_y
from aerobat.steps import MODE_CRANK_POINTS, StepLimit
from aerobat.units import deg_to_rad, mm_to_m

# columns of a saved sample
C_T = 0
C_X = 1  # x_W (3)
C_V = 4  # v_W (3)
C_R = 7  # R_WB (9, row major)
C_W = 16  # omega_B (3)
C_PITCH = 19
C_SHOULDER = 20  # (2) left, right
C_ELBOW = 22  # (2)
C_CRANK = 24  # (2)
C_COM = 26  # (3)
C_P = 29  # momentum (3)
C_PI = 32  # angular momentum about the CoM (3)
C_E = 35
C_RES = 36
C_AERO = 37  # (3)
C_AERO_M = 40  # (3) aero moment about the body origin, B
C_FDC = 43  # (2 × n_f) left then right


def n_columns(n_f: int) -> int:
    return C_FDC + 2 * n_f


STATUS_TEXT = {
    dyn.STATUS_OK: "ok",
    dyn.STATUS_NAN: "the state became NaN/infinite or the mass matrix singular",
    dyn.STATUS_KS: "a KS loop could not close (FDC or crank outside what the geometry allows)",
    dyn.STATUS_ROD: "a rod stretched past the stretch limit: the wing no longer follows the KS",
    dyn.STATUS_BRANCH: "the KS crossed a lock/toggle point: its assembly changed branch",
}


def loop_closures(lk: Linkage, q: np.ndarray) -> np.ndarray:
    """Per loop (K,), the signed sine of the angle between the two links that meet at its
    closing joint, each the vector from the link's parent joint to it: its magnitude is the
    transmission angle's sine, its sign the loop's assembly branch."""
    parent = tree_order(lk.design, lk.system)
    pos = lk.joint_positions(q)
    out = np.empty(len(lk.index.loops))
    for k, joint in enumerate(lk.index.loop_joints):
        a, b = (pos[joint] - pos[parent[link][1]] for link in lk.design.joints[joint][:2])
        out[k] = (a[0] * b[1] - a[1] * b[0]) / (np.linalg.norm(a) * np.linalg.norm(b))
    return out


def _branch_loop(packed: Packed, q: np.ndarray) -> int:
    """The loop that left the design's branch: one whose closure changed sign from the
    initial assembly, else the one nearest its toggle (smallest transmission angle)."""
    lk = packed.ks_linkage
    now, ref = loop_closures(lk, q), loop_closures(lk, packed.q1_0[0])
    flipped = np.nonzero(np.sign(now) != np.sign(ref))[0]
    return int(flipped[0]) if flipped.size else int(np.argmin(np.abs(now)))


def failure_reason(packed: Packed, status: int, y: np.ndarray, q1: np.ndarray) -> str:
    """Why a rollout stopped (:data:`STATUS_TEXT`), with the crank angle and the loop named
    when the KS failed, from the last good state (y, q1) before the failing step."""
    text = STATUS_TEXT[status]
    if status not in (dyn.STATUS_KS, dyn.STATUS_BRANCH):
        return text
    lk = packed.ks_linkage
    n_f = len(packed.fdc_names)
    crank = float(y[dyn.Y_CRANK])
    fdc = np.asarray(y[dyn.Y_FDC : dyn.Y_FDC + n_f], dtype=float)
    if status == dyn.STATUS_BRANCH:
        loop = _branch_loop(packed, q1[0])
    else:
        loop = int(np.argmax(closest_gaps(lk, q1[0], crank, fdc)))
    lengths = ", ".join(
        f"{n} = {1e3 * v:.3f} mm" for n, v in zip(packed.fdc_names, fdc, strict=True)
    )
    return (
        f"{text}: {lk.index.loops[loop]} (closing at {lk.index.loop_joints[loop]}) near crank "
        f"{math.degrees(wrap_angle(crank)):.1f}° with {lengths}"
    )


@nb.njit(cache=True, error_model="numpy")
def _rotate_into(r_wb, a, out):
    """out = R_WB a for (3,) vectors (explicit loops: no BLAS call per product)."""
    for k in range(3):
        out[k] = r_wb[k, 0] * a[0] + r_wb[k, 1] * a[1] + r_wb[k, 2] * a[2]


@nb.njit(cache=True, error_model="numpy")
def observe(m, t, y, r_wb, q1, row, ws):
    """Fill one saved sample (see the C_* columns) from the state (ws: scratch, the rollout's
    :class:`aerobat.integrate.Workspace`, whose contents it overwrites; a sample allocates
    nothing else).

    The angular momentum about the CoM is seed eq. 20 with the standard sign,
    Π = Σ_i (R_WB I_i ω_i + m_i (x_i − x_com) × ẋ_i): the seed prints a minus before the orbital
    term, a typo (with it Π would not be conserved by a free robot; DESIGN.md §1).
    """
    n_f = m.fdc.shape[1]
    theta = y[dyn.Y_TH : dyn.Y_TH + 4]
    v = y[dyn.Y_V : dyn.Y_V + 10]
    x_b = y[dyn.Y_X : dyn.Y_X + 3]
    thetad = v[0:4]
    xd = v[4:7]
    omega = v[7:10]
    row[C_T] = t
    row[C_X : C_X + 3] = x_b
    row[C_V : C_V + 3] = xd
    for i in range(3):
        for j in range(3):
            row[C_R + 3 * i + j] = r_wb[i, j]
    row[C_W : C_W + 3] = omega
    row[C_PITCH] = pitch_angle(r_wb)
    for side in range(2):
        row[C_SHOULDER + side] = theta[2 * side]
        row[C_ELBOW + side] = theta[2 * side + 1]
        row[C_CRANK + side] = y[dyn.Y_CRANK + side]
    row[C_FDC : C_FDC + 2 * n_f] = y[dyn.Y_FDC : dyn.Y_FDC + 2 * n_f]
    sc = ws.sc
    trig = sc.trig
    dyn.segment_trig(theta, trig)
    # bodies (body, then each side's humerus and radius): positions and velocities (W),
    # momenta; work_a is free until aero_forces below
    work = sc.work_a
    kin = work[0:4]
    xs = work[4:9]
    vs = work[9:14]
    spin, w_i, iw, com, mom, ang = work[14], work[15], work[16], work[17], work[18], work[19]
    i_b = sc.work_m[0:3]
    g = m.s[dyn.S_G] if m.ints[dyn.F_GRAVITY] != 0 else 0.0
    mb = m.s[dyn.S_M_BODY]
    ib = m.inertia[dyn.I_BODY]
    for k in range(3):
        iw[k] = ib[k, 0] * omega[0] + ib[k, 1] * omega[1] + ib[k, 2] * omega[2]
    _rotate_into(r_wb, iw, spin)
    xs[0] = x_b
    vs[0] = xd
    total_m = mb
    k = 1
    for side in range(2):
        sigma = 1.0 if side == 0 else -1.0
        for seg in range(2):
            c = dyn.V_C_HUM + seg
            dyn.segment_point_trig(
                m.vec, side, seg, trig, thetad, m.vec[c, 0], m.vec[c, 1], m.vec[c, 2], kin
            )
            _rotate_into(r_wb, kin[0], xs[k])
            for j in range(3):
                xs[k, j] += x_b[j]
            vs[k] = dyn.point_velocity(r_wb, v, side, kin)
            total_m += m.s[dyn.S_M_HUM + seg]
            w_i[:] = omega
            w_i[0] += sigma * (thetad[2 * side] + (thetad[2 * side + 1] if seg else 0.0))
            dyn.segment_inertia_into(m.inertia, side, seg, trig, i_b)
            for j in range(3):
                iw[j] = i_b[j, 0] * w_i[0] + i_b[j, 1] * w_i[1] + i_b[j, 2] * w_i[2]
            _rotate_into(r_wb, iw, w_i)
            for j in range(3):
                spin[j] += w_i[j]
            k += 1
    com[:] = 0.0
    mom[:] = 0.0
    for i in range(5):
        mi = mb if i == 0 else m.s[dyn.S_M_HUM + (i - 1) % 2]
        for j in range(3):
            com[j] += mi * xs[i, j]
            mom[j] += mi * vs[i, j]
    for j in range(3):
        com[j] /= total_m
    ang[:] = spin
    potential = 0.0
    for i in range(5):
        mi = mb if i == 0 else m.s[dyn.S_M_HUM + (i - 1) % 2]
        d0 = xs[i, 0] - com[0]
        d1 = xs[i, 1] - com[1]
        d2 = xs[i, 2] - com[2]
        ang[0] += mi * (d1 * vs[i, 2] - d2 * vs[i, 1])
        ang[1] += mi * (d2 * vs[i, 0] - d0 * vs[i, 2])
        ang[2] += mi * (d0 * vs[i, 1] - d1 * vs[i, 0])
        potential += mi * g * xs[i, 2]
    row[C_COM : C_COM + 3] = com
    row[C_P : C_P + 3] = mom
    row[C_PI : C_PI + 3] = ang
    mass, _ = dyn.mass_matrix_and_bias(
        m.s, m.vec, m.inertia, m.ints, v, r_wb, dyn.BOTH, 1.0, trig, sc.work_m, sc.mass, sc.bias
    )
    kinetic = 0.0
    for i in range(10):
        mv = 0.0
        for j in range(10):
            mv += mass[i, j] * v[j]
        kinetic += 0.5 * v[i] * mv
    springs = 0.0
    for side in range(2):
        springs += 0.5 * m.s[dyn.S_K_S] * (theta[2 * side] - m.s[dyn.S_TH0_S]) ** 2
        springs += 0.5 * m.s[dyn.S_K_E] * (theta[2 * side + 1] - m.s[dyn.S_TH0_E]) ** 2
    q1_new, qd1, _ = solve_ks(m, y, q1, ws)
    ks_pts = ws.ks_pts
    for side in range(2):
        dyn.ks_rod_points(
            m.ks, m.s, m.ints, q1_new[side], qd1[side], side, ws.ks_zero, ws.ks_tmp, ks_pts[side]
        )
    scratch = sc.q
    scratch[:] = 0.0
    _, rod_energy = dyn.rod_forces(m.s, m.vec, v, r_wb, ks_pts, scratch, dyn.BOTH, trig, sc.work_r)
    row[C_E] = kinetic + potential + springs + rod_energy
    row[C_RES] = max(loop_residual(m.ks, q1_new[0]), loop_residual(m.ks, q1_new[1]))
    scratch[:] = 0.0
    row[C_AERO : C_AERO + 3] = dyn.aero_forces(
        m.vec,
        m.ints,
        m.strips,
        m.s[dyn.S_AERO_SMOOTH_W],
        v,
        r_wb,
        scratch,
        dyn.BOTH,
        trig,
        sc.work_a,
        sc.total,
        sc.strip_f,
    )
    # the ω_B rows of Q_aero: Σ r × f about the body origin, in B (aero_forces)
    row[C_AERO_M : C_AERO_M + 3] = scratch[7:10]


@nb.njit(cache=True, nogil=True, error_model="numpy")
def rollout(m, y0, r0, q1_0, dt, n_steps, save_every, t0, observe_first):
    """Integrate n_steps RK4 steps from time t0, saving every save_every-th step (and the
    first state when observe_first).

    Returns
    -------
    samples : (n_saved, n_columns) array
        Filled up to the last good sample.
    status : int
        ``dynamics.STATUS_*``.
    n_done : int
        Steps completed.
    y, r, q1
        The last good state (to continue from).
    """
    if save_every < 1:  # the kernel's integer modulo has no zero check (numpy error model)
        raise ValueError("rollout: save_every must be at least 1")
    ws = new_workspace(m, y0.shape[0], q1_0.shape[1])
    # the steps use borrowed views of the Model and the workspace (no reference counts: see
    # aerobat._borrow); ws, passed as well, keeps the workspace alive until _rollout returns
    # (this is why _rollout is a call, never inlined: inlined, ws could die after borrowed(ws))
    return _rollout(
        borrowed(m), borrowed(ws), ws, y0, r0, q1_0, dt, n_steps, save_every, t0, observe_first
    )


@nb.njit(cache=True, nogil=True, error_model="numpy")
def _rollout(m, ws, ws_owner, y0, r0, q1_0, dt, n_steps, save_every, t0, observe_first):
    """:func:`rollout` on a borrowed Model and Workspace (ws_owner: the workspace's owner)."""
    n_f = m.fdc.shape[1]
    n_save = n_steps // save_every + (1 if observe_first else 0)
    samples = np.full((n_save, C_FDC + 2 * n_f), np.nan)
    y_own = y0.copy()
    r_own = r0.copy()
    q1_own = q1_0.copy()
    # the state the steps update in place, borrowed (the returns below keep the owners alive)
    y, r, q1 = borrowed((y_own, r_own, q1_own))
    k = 0
    if observe_first:
        observe(m, t0, y, r, q1, samples[0], ws)
        k = 1
    for step in range(1, n_steps + 1):
        status = rk4_step(m, y, r, q1, dt, ws)
        if status != dyn.STATUS_OK:
            return samples[:k], status, step - 1, y_own, r_own, q1_own
        if step % save_every == 0:
            observe(m, t0 + step * dt, y, r, q1, samples[k], ws)
            k += 1
    return samples[:k], dyn.STATUS_OK, n_steps, y_own, r_own, q1_own


# ---------------------------------------------------------------------------------------------
# Packing (Python, once)


def _link_point_seg(
    design: Design, link: str, point: str, fdc_mm: dict[str, float] | None = None
) -> np.ndarray:
    """A link-frame point (u, w) of the design as the segment point (0, u, w), m, with the FDC
    lengths ``fdc_mm`` (default nominal)."""
    u = w = 0.0
    lengths = {n: v.value_mm for n, v in design.lengths.items()}
    lengths.update({n: f.nominal_mm for n, f in design.fdcs.items()})
    lengths.update(fdc_mm or {})
    for name, phi_deg in design.links[link].points[point]:
        u += lengths[name] * math.cos(math.radians(phi_deg))
        w += lengths[name] * math.sin(math.radians(phi_deg))
    return np.array([0.0, mm_to_m(u), mm_to_m(w)])


def wing_joints(design: Design) -> tuple[str, str]:
    """(shoulder, elbow): the humerus's stationary joint and the humerus–radius joint."""
    hum, rad = design.wing.humerus, design.wing.radius
    shoulder = [j for j, ms in design.joints.items() if hum in ms and GROUND in ms]
    elbow = [j for j, ms in design.joints.items() if hum in ms and rad in ms]
    if len(shoulder) != 1 or len(elbow) != 1:
        raise DesignError(
            f"design {design.name}: the humerus {hum} needs one stationary joint (the shoulder) "
            f"and one joint with the radius {rad} (the elbow); found {shoulder} and {elbow}"
        )
    return shoulder[0], elbow[0]


def _outline(seg: SegmentPlanform) -> Outline:
    return Outline(
        np.asarray(seg.span_fraction, float),
        mm_to_m(np.asarray(seg.leading_edge_mm, float)),
        mm_to_m(np.asarray(seg.trailing_edge_mm, float)),
    )


def pack_planform(
    settings: Settings, l_elbow: np.ndarray, l_tip: np.ndarray
) -> tuple[np.ndarray, list[PlateProperties], np.ndarray]:
    """The strips (Model.strips), plate properties and segment CoMs of the two segments.

    Returns
    -------
    strips : (3, 4, max(n_span, n_chord)) array
        ``dynamics.STRIPS_*`` × ``dynamics.ST_*`` (see :mod:`aerobat.planform`).
    plates : list of PlateProperties
        Humerus, radius (segment frames).
    coms : (2, 3) array
        Each segment's CoM in its frame, m: on the bone line under the membrane's area
        centroid (``mass_placement = "bone"``) or at the centroid (``"membrane"``).
    """
    ph, pf, ae = settings.physical, settings.planform, settings.aero
    outlines = [_outline(seg) for seg in pf.outlines_mm(1000.0 * ph.chord_m)]
    ends = (l_elbow, l_tip)
    k = 0.5 * ph.rho_kg_m3 * ae.scale
    n = max(ae.n_span, ae.n_chord)
    strips = np.zeros((3, 4, n))
    plates, coms = [], np.zeros((2, 3))
    for seg, (outline, end) in enumerate(zip(outlines, ends, strict=True)):
        span = float(np.hypot(end[1], end[2]))
        sp = spanwise_strips(outline, span, ae.n_span)
        row = strips[dyn.STRIPS_HUM + seg]
        row[dyn.ST_AT, : ae.n_span] = sp.f
        row[dyn.ST_LEAD, : ae.n_span] = sp.x_le_leads
        row[dyn.ST_TRAIL, : ae.n_span] = sp.x_te_leads
        row[dyn.ST_K, : ae.n_span] = k * sp.area
        plate = plate_properties(outline, end)
        plates.append(plate)
        coms[seg] = plate.centroid
        if pf.mass_placement == "bone":
            coms[seg, 0] = 0.0
    ch = chordwise_strips(outlines[1], float(np.hypot(l_tip[1], l_tip[2])), ae.n_chord)
    row = strips[dyn.STRIPS_CHORD]
    row[dyn.ST_AT, : ae.n_chord] = ch.x
    row[dyn.ST_LEAD, : ae.n_chord] = ch.f_tip_leads
    row[dyn.ST_TRAIL, : ae.n_chord] = ch.f_pivot_leads
    row[dyn.ST_K, : ae.n_chord] = k * ch.area
    return strips, plates, coms


@dataclass(frozen=True)
class Packed:
    """A design + settings packed for the kernel, with the initial state.

    ``dt`` is the step the flight takes (``Settings.sim.dt_s``, or the automatic one of
    :func:`resolve_step`) and ``save_every`` the steps between saved samples; ``step_limit``
    what the design's rods allow (:class:`aerobat.steps.StepLimit`).
    """

    model: dyn.Model
    y0: np.ndarray
    r0: np.ndarray
    q1_0: np.ndarray
    dt: float
    n_steps: int
    save_every: int
    fdc_names: tuple[str, ...]
    settings: Settings
    ks_linkage: Linkage
    extra: dict = field(default_factory=dict)
    step_limit: StepLimit | None = None


def _rods_of(design: Design) -> tuple:
    """(humerus rod, radius rod) of a design: one each."""
    hum, rad = design.wing.humerus, design.wing.radius
    rods = {r.massed_link: r for r in design.rods}
    if set(rods) != {hum, rad}:
        raise DesignError(
            f"design {design.name}: [[rods]] must drive the humerus {hum} and the radius {rad} "
            f"(one each); it drives {sorted(rods)}"
        )
    return rods[hum], rods[rad]


def _massed_arrays(
    design: Design, settings: Settings, fdc_mm: dict[str, float]
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, tuple]:
    """The Model's scalars, vectors, inertias and strips for the massed humerus and radius
    shaped at the FDC lengths ``fdc_mm`` (mm): everything but the KS assembly's entries of
    ``s`` (``S_KS_DET_SIGN``, ``S_TH0_S``, ``S_TH0_E``).

    Returns
    -------
    s : (N_S,) array
    vec : (N_V, 3) array
    inertia : (3, 3, 3) array
    strips : array
        :func:`pack_planform`'s.
    rods : (humerus rod, radius rod)
    """
    ph, sp, ae, ct = settings.physical, settings.springs, settings.aero, settings.control
    shoulder, elbow = wing_joints(design)
    hum, rad = design.wing.humerus, design.wing.radius
    st = design.stationary[shoulder]
    p_shoulder = np.array([ph.ks_offset_x_m, mm_to_m(st.y_mm), mm_to_m(st.z_mm)])
    l_elbow = _link_point_seg(design, hum, elbow, fdc_mm)
    l_tip = _link_point_seg(design, rad, design.wing.tip, fdc_mm)
    rod_h, rod_r = _rods_of(design)

    def rod_rest(rod) -> float:
        if rod.link is None:
            return 0.0
        pts = list(design.links[rod.link].points)
        return float(
            np.linalg.norm(
                _link_point_seg(design, rod.link, pts[1])
                - _link_point_seg(design, rod.link, pts[0])
            )
        )

    s = np.zeros(dyn.N_S)
    s[dyn.S_G] = ph.g_m_s2
    s[dyn.S_RHO] = ph.rho_kg_m3
    s[dyn.S_M_BODY] = ph.body_mass_kg
    s[dyn.S_M_HUM] = ph.humerus_mass_kg
    s[dyn.S_M_RAD] = ph.radius_mass_kg
    s[dyn.S_X_KS] = ph.ks_offset_x_m
    s[dyn.S_ROD_L0_H] = rod_rest(rod_h)
    s[dyn.S_ROD_L0_R] = rod_rest(rod_r)
    for rod, k_ix, b_ix in (
        (rod_h, dyn.S_ROD_K_H, dyn.S_ROD_B_H),
        (rod_r, dyn.S_ROD_K_R, dyn.S_ROD_B_R),
    ):
        s[k_ix] = rod.k_n_m if sp.rod_k_n_m is None else sp.rod_k_n_m
        s[b_ix] = rod.b_ns_m if sp.rod_b_ns_m is None else sp.rod_b_ns_m
    s[dyn.S_K_S], s[dyn.S_B_S] = sp.shoulder_k_nm_rad, sp.shoulder_b_nms_rad
    s[dyn.S_K_E], s[dyn.S_B_E] = sp.elbow_k_nm_rad, sp.elbow_b_nms_rad
    s[dyn.S_KD1], s[dyn.S_KP2], s[dyn.S_KD2] = ct.kd1_1_s, ct.kp2_1_s2, ct.kd2_1_s
    s[dyn.S_OMEGA_REF] = 2 * math.pi * ct.flap_hz
    s[dyn.S_PITCH_REF] = deg_to_rad(ct.pitch_ref_deg)
    s[dyn.S_ROLL_REF] = deg_to_rad(ct.roll_ref_deg)
    s[dyn.S_YAW_RATE_REF] = ct.yaw_rate_ref_rad_s
    s[dyn.S_HEADING_REF] = deg_to_rad(ct.heading_ref_deg)
    s[dyn.S_AERO_SCALE] = ae.scale
    s[dyn.S_ROD_LIMIT] = sp.rod_stretch_limit_m
    s[dyn.S_AERO_SMOOTH_W] = ae.smooth_width_m_s if ae.model == "smooth" else 0.0
    strips, plates, coms = pack_planform(settings, l_elbow, l_tip)
    vec = np.zeros((dyn.N_V, 3))
    vec[dyn.V_P_SHOULDER] = p_shoulder
    vec[dyn.V_L_ELBOW] = l_elbow
    vec[dyn.V_L_TIP] = l_tip
    vec[dyn.V_C_HUM] = coms[0]
    vec[dyn.V_C_RAD] = coms[1]
    vec[dyn.V_Q_ROD_H] = _link_point_seg(design, hum, rod_h.massed_point, fdc_mm)
    vec[dyn.V_Q_ROD_R] = _link_point_seg(design, rad, rod_r.massed_point, fdc_mm)
    vec[dyn.V_V_INF] = ae.wind_m_s
    inertia = np.zeros((3, 3, 3))
    inertia[dyn.I_BODY] = np.diag(ph.body_inertia_kgm2)
    # about the CoM, the membrane's central plate inertia (the lab's thin plates), wherever the
    # mass placement puts the CoM
    inertia[dyn.I_HUM] = ph.humerus_mass_kg * plates[0].inertia_per_kg
    inertia[dyn.I_RAD] = ph.radius_mass_kg * plates[1].inertia_per_kg
    return s, vec, inertia, strips, (rod_h, rod_r)


def _massed_fdcs(design: Design) -> set[str]:
    """The FDCs that shape the massed humerus or radius (ks7's L3b, L3c)."""
    return {
        ln
        for link in (design.wing.humerus, design.wing.radius)
        for segs in design.links[link].points.values()
        for ln, _ in segs
        if ln in design.fdcs
    }


#: Settings.control.controller -> the kernel's ints[F_CLOSED_LOOP]
CONTROLLERS = {"open": dyn.CTRL_OPEN, "pitch": dyn.CTRL_PITCH, "attitude": dyn.CTRL_ATTITUDE}
#: the attitude law's measurements (dynamics.ATT_*), their gain units at the edge and the
#: factor from those to SI (m per rad, m per rad/s)
ATTITUDE_STATES = ("roll", "pitch", "roll rate", "pitch rate", "yaw rate", "heading")
ATTITUDE_UNITS = ("mm/deg", "mm/deg", "mm/(deg/s)", "mm/(deg/s)", "mm/(deg/s)", "mm/deg")
#: the columns of a gain written before the heading column existed (read as heading gain 0)
ATTITUDE_STATES_V1 = ATTITUDE_STATES[:5]
MM_PER_DEG_TO_SI = 1e-3 * 180.0 / math.pi


def with_heading_column(gain_mm: np.ndarray) -> np.ndarray:
    """An attitude gain (rows, 5) of :data:`ATTITUDE_STATES_V1` with a zero heading column
    appended (rows, 6); a gain of any other shape is returned as it is."""
    k = np.asarray(gain_mm, float)
    if k.ndim == 2 and k.shape[1] == len(ATTITUDE_STATES_V1):
        return np.hstack([k, np.zeros((k.shape[0], 1))])
    return k


def attitude_gain_si(gain_mm, fdc_names) -> np.ndarray:
    """Settings.control.attitude_gain (2 n_f rows: left FDCs, then right; columns
    :data:`ATTITUDE_STATES` in :data:`ATTITUDE_UNITS`) as Model.fdc's rows FDC_K… (2 N_ATT,
    n_f), m per rad and m per rad/s."""
    n_f = len(fdc_names)
    k = with_heading_column(np.asarray(gain_mm, float))
    if k.shape != (2 * n_f, dyn.N_ATT):
        raise DesignError(
            f"the attitude gain needs {2 * n_f} rows (the FDCs {', '.join(fdc_names)} of the "
            f"left wing, then the right) of {dyn.N_ATT} columns ({', '.join(ATTITUDE_STATES)}); "
            f"got shape {k.shape}"
        )
    k_si = k * MM_PER_DEG_TO_SI
    return np.vstack([k_si[:n_f].T, k_si[n_f:].T])


def held_fdcs(design: Design) -> tuple[str, ...]:
    """The FDCs the pitch stabiliser must hold at l_ref,zp, in the design's order: those that
    shape the massed humerus or radius (ks7's L3b, L3c).

    The massed humerus and radius are rigid bodies whose shape (elbow, tip, rod points,
    planform, inertia) is packed once, at the FDC references (:func:`pack_model`). An FDC
    inside one of them would change that shape in flight, which the model does not do (a
    changing rigid body has no fixed inertia or planform): such an FDC keeps its reference,
    its K_c entry is 0, and the pitch law acts through the others (:func:`free_fdcs`).
    """
    massed = _massed_fdcs(design)
    return tuple(n for n in design.fdcs if n in massed)


def free_fdcs(design: Design) -> tuple[str, ...]:
    """The FDCs the pitch stabiliser may move (every FDC not in :func:`held_fdcs`), in the
    design's order."""
    held = set(held_fdcs(design))
    return tuple(n for n in design.fdcs if n not in held)


def _massed_links_of(design: Design, fdc: str) -> str:
    """'the massed humerus L3' (and/or radius) that the FDC ``fdc`` shapes."""
    on = [
        f"the massed {what} {link}"
        for what, link in (("humerus", design.wing.humerus), ("radius", design.wing.radius))
        if any(ln == fdc for segs in design.links[link].points.values() for ln, _ in segs)
    ]
    return " and ".join(on)


def pitch_inputs(design: Design) -> np.ndarray:
    """Indices (into the design's FDCs) of the FDCs the pitch stabiliser acts through
    (:func:`free_fdcs`).

    Raises
    ------
    DesignError
        When there is none: every FDC shapes the massed humerus or radius, so the closed loop
        has nothing to act through.
    """
    free = set(free_fdcs(design))
    if not free:
        raise DesignError(
            f"design {design.name}: no free FDC for the pitch stabiliser: every FDC "
            f"({', '.join(design.fdcs)}) shapes the massed humerus or radius, which the model "
            "holds rigid at its reference; fly open loop, or put an FDC on a KS link"
        )
    return np.array([i for i, n in enumerate(design.fdcs) if n in free], dtype=np.int64)


def check_gains(design: Design, kc_mm_per_deg) -> None:
    """Refuse a K_c (mm/deg, one per FDC) that moves a held FDC (:func:`held_fdcs`), or any
    closed loop on a design with no free FDC (:func:`pitch_inputs`).

    Raises
    ------
    DesignError
        In one line naming the first held FDC with a non-zero gain and why it is held.
    """
    pitch_inputs(design)
    names = tuple(design.fdcs)
    for n, k in zip(names, kc_mm_per_deg, strict=True):
        if n in held_fdcs(design) and k != 0.0:
            free = ", ".join(free_fdcs(design))
            raise DesignError(
                f"design {design.name}: K_c of {n} = {k:g} mm/deg: {n} shapes "
                f"{_massed_links_of(design, n)}, which the model holds rigid at its l_ref, so "
                f"its K_c must be 0 (the pitch law acts through {free})"
            )


def check_attitude_gains(design: Design, gain_mm, fdc_ref_mm, fdc_ref_right_mm) -> None:
    """Refuse an attitude law that moves a held FDC (:func:`held_fdcs`): a non-zero row of
    the gain (either wing) or a right-wing reference other than the left's.

    Raises
    ------
    DesignError
        In one line naming the held FDC, the wing and why it is held.
    """
    pitch_inputs(design)
    names = tuple(design.fdcs)
    k = None if gain_mm is None else np.asarray(gain_mm, float)
    right = fdc_ref_right_mm or {}
    for i, n in enumerate(names):
        if n not in held_fdcs(design):
            continue
        why = (
            f"{n} shapes {_massed_links_of(design, n)}, which the model holds rigid at its "
            f"l_ref (the attitude law acts through {', '.join(free_fdcs(design))})"
        )
        if k is not None and k.ndim == 2 and k.shape[0] == 2 * len(names):
            for side, row in (("left", i), ("right", len(names) + i)):
                if np.any(k[row] != 0.0):
                    raise DesignError(
                        f"design {design.name}: the attitude gain's {side}-wing row of {n} is "
                        f"not zero: {why}, so its row must be 0"
                    )
        if n in right and right[n] != fdc_ref_mm.get(n, design.fdcs[n].nominal_mm):
            raise DesignError(
                f"design {design.name}: fdc_ref_right_mm of {n} = {right[n]:g} mm differs from "
                f"the left wing's: {why}, so both wings keep one reference"
            )


def pack_model(design: Design, settings: Settings) -> Packed:
    """Pack a design and settings into the kernel's arrays and the initial state (at rest).

    The step is ``settings.sim.dt_s`` or, when it is None, the automatic one the design's rods
    allow (:func:`resolve_step`, :mod:`aerobat.steps`); both are checked against the rods'
    limit before anything runs.

    Raises
    ------
    ValueError
        (LinkageError, DesignError) for FDC references outside the design, a KS that cannot
        assemble at the initial settings, a design that does not revolve at its nominal FDCs or
        at a low/nominal/high corner of its FDC bounds, or a step the rods cannot take.
    """
    ct, sm = settings.control, settings.sim
    ks = build(design, "ks")
    rigid = build(design, "rigid")
    wing_joints(design)
    fdc_names = tuple(design.fdcs)
    l_zp = rigid.fdc_vector(ct.fdc_ref_mm)  # bounds-checked
    # the massed humerus and radius are rigid: their shape is taken at the FDC references
    fdc_mm = {n: 1000.0 * v for n, v in zip(fdc_names, l_zp, strict=True)}
    s, vec, inertia, strips, (rod_h, rod_r) = _massed_arrays(design, settings, fdc_mm)
    n_f = len(fdc_names)
    kc = np.zeros(n_f) if ct.kc_mm_per_deg is None else np.asarray(ct.kc_mm_per_deg, float)
    if kc.shape != (n_f,):
        raise DesignError(
            f"K_c (kc_mm_per_deg) needs {n_f} values, one per FDC ({', '.join(fdc_names)}); "
            f"got {kc.size}"
        )
    # FDCs inside the massed humerus/radius stay at l_ref,zp: the rigid wing's shape is
    # packed once (held_fdcs)
    if ct.controller == "pitch":
        check_gains(design, kc)
    elif ct.controller == "attitude":
        check_attitude_gains(design, ct.attitude_gain, ct.fdc_ref_mm, ct.fdc_ref_right_mm)
    check_revolves(design)
    limit = step_limit(design, settings)
    dt, save_every = steps.resolve_step(limit, sm.dt_s, sm.save_every, design.name)
    kc_si = kc * 1e-3 * (180.0 / math.pi)  # mm/deg -> m/rad
    fdc = np.zeros((dyn.N_FDC_ROWS, n_f))
    fdc[dyn.FDC_ZP] = l_zp
    fdc[dyn.FDC_KC] = kc_si
    fdc[dyn.FDC_MIN] = [mm_to_m(f.min_mm) for f in design.fdcs.values()]
    fdc[dyn.FDC_MAX] = [mm_to_m(f.max_mm) for f in design.fdcs.values()]
    fdc[dyn.FDC_ZP_R] = l_zp
    if ct.fdc_ref_right_mm is not None:
        fdc[dyn.FDC_ZP_R] = rigid.fdc_vector({**ct.fdc_ref_mm, **ct.fdc_ref_right_mm})
    if ct.attitude_gain is not None:
        fdc[dyn.FDC_K :] = attitude_gain_si(ct.attitude_gain, fdc_names)
    crank0 = deg_to_rad(design.assembly.crank_deg)
    q_ks = ks.assemble(crank0, l_zp)
    # the branch's sign of det(J_d), which the kernel keeps (integrate.solve_ks)
    _, _, ks_status, ks_det = solve_with_rates(
        ks.packed, q_ks, crank0, l_zp, 0.0, np.zeros(len(fdc_names))
    )
    if ks_status != 0 or ks_det == 0.0:
        raise DesignError(
            f"design {design.name}: the KS is singular at its initial assembly (crank "
            f"{design.assembly.crank_deg:g}°); start it away from a lock/toggle point"
        )
    q_rigid = rigid.assemble(crank0, l_zp)
    th_s, th_e = rigid.shoulder_elbow(q_rigid)
    s[dyn.S_KS_DET_SIGN] = math.copysign(1.0, ks_det)
    s[dyn.S_TH0_S] = th_s
    s[dyn.S_TH0_E] = th_e
    ints = np.zeros(dyn.N_INT, dtype=np.int64)
    ints[dyn.N_SPAN] = settings.aero.n_span
    ints[dyn.N_CHORD] = settings.aero.n_chord
    ints[dyn.F_AERO] = int(settings.aero.enabled)
    ints[dyn.F_CHORDWISE] = int(settings.aero.chordwise)
    ints[dyn.F_CLOSED_LOOP] = CONTROLLERS[ct.controller]
    ints[dyn.F_GRAVITY] = int(sm.gravity)
    ints[dyn.F_MIRROR] = int(sm.mirror_fast_path)
    ints[dyn.F_CLAMP] = int(sm.clamped)
    ints[dyn.ROD_PT_H] = ks.index.point(rod_h.ks_link, rod_h.ks_point)
    ints[dyn.ROD_PT_R] = ks.index.point(rod_r.ks_link, rod_r.ks_point)
    model = dyn.Model(ks.packed, s, vec, inertia, fdc, ints, strips)
    y0 = np.zeros(dyn.n_state(n_f))
    y0[dyn.Y_TH : dyn.Y_TH + 4] = [th_s, th_e, th_s, th_e]
    y0[dyn.Y_CRANK : dyn.Y_CRANK + 2] = q_ks[ks.packed.crank_link[0]]
    y0[dyn.Y_FDC : dyn.Y_FDC + 2 * n_f] = np.concatenate([l_zp, l_zp])
    y0[dyn.Y_V + 8] = sm.pitch_rate_rad_s  # ω_y (B): 0 at rest, or a kick
    y0[dyn.Y_V + 9] = sm.yaw_rate_rad_s  # ω_z (B)
    y0[dyn.Y_XDOT : dyn.Y_XDOT + 3] = sm.velocity_m_s  # ẋ_B (W): 0 at rest
    r0 = rot_y(deg_to_rad(sm.pitch_deg))  # R_y(θ_y): positive θ_y is nose-down
    if sm.roll_deg != 0.0:  # ZYX: R_y(θ_y) R_x(φ) (no product at φ = 0: the flights stay bitwise)
        r0 = r0 @ rot_x(deg_to_rad(sm.roll_deg))
    n_steps = step_count(sm.t_end_s, dt)  # whole steps covering t_end (limits.py)
    return Packed(
        model=model,
        y0=y0,
        r0=r0,
        q1_0=np.array([q_ks, q_ks]),
        dt=dt,
        n_steps=n_steps,
        save_every=save_every,
        fdc_names=fdc_names,
        settings=settings,
        ks_linkage=ks,
        extra={"rod_rest_m": (s[dyn.S_ROD_L0_H], s[dyn.S_ROD_L0_R])},
        step_limit=limit,
    )


# ---------------------------------------------------------------------------------------------
# The packed Model changed through named functions, the state read through named accessors
# (STYLE.md: like MuJoCo's mj_setState family, no index into Model or y outside sim and
# dynamics). A setter returns a new Model: it copies the one array it changes and shares the
# others, so a Model that a flight, a batch or another environment holds never changes under
# it. The copies keep the arrays' types: the kernel is not compiled again.


def _row_vector(name: str, value, n: int) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    if arr.shape != (n,):
        raise ValueError(f"{name} needs {n} values, one per FDC; got shape {arr.shape}")
    return arr


def with_fdc_ref(model: dyn.Model, l_ref_left, l_ref_right=None) -> dyn.Model:
    """The Model with the FDC references l_ref,zp (m): rows ``FDC_ZP`` (the left wing, and
    both wings in open loop and under the pitch law) and ``FDC_ZP_R`` (the right wing under
    the attitude law).

    Parameters
    ----------
    l_ref_left : (n_f,) array
        m.
    l_ref_right : (n_f,) array, optional
        m; None: the left wing's (both wings alike, as the open loop and the pitch law fly).
    """
    n_f = model.fdc.shape[1]
    left = _row_vector("l_ref_left", l_ref_left, n_f)
    right = left if l_ref_right is None else _row_vector("l_ref_right", l_ref_right, n_f)
    fdc = model.fdc.copy()
    fdc[dyn.FDC_ZP] = left
    fdc[dyn.FDC_ZP_R] = right
    return model._replace(fdc=fdc)


def fdc_ref(model: dyn.Model) -> tuple[np.ndarray, np.ndarray]:
    """The FDC references (left, right), each (n_f,) m (copies; :func:`with_fdc_ref`)."""
    return model.fdc[dyn.FDC_ZP].copy(), model.fdc[dyn.FDC_ZP_R].copy()


def with_wind(model: dyn.Model, wind_W) -> dyn.Model:
    """The Model with the true wind v_∞ (3,) m/s, W (row ``V_V_INF``)."""
    wind = np.asarray(wind_W, dtype=float)
    if wind.shape != (3,):
        raise ValueError(f"wind_W needs 3 values (m/s, W); got shape {wind.shape}")
    vec = model.vec.copy()
    vec[dyn.V_V_INF] = wind
    return model._replace(vec=vec)


def wind_W(model: dyn.Model) -> np.ndarray:
    """The true wind v_∞ (3,) m/s, W (a copy; :func:`with_wind`)."""
    return model.vec[dyn.V_V_INF].copy()


def with_pitch_gain(model: dyn.Model, kc_m_per_rad) -> dyn.Model:
    """The Model with the pitch law's gain K_c (n_f,) m of FDC length per rad of pitch error
    (row ``FDC_KC``, seed eq. 22; a held FDC's is 0, :func:`check_gains`)."""
    fdc = model.fdc.copy()
    fdc[dyn.FDC_KC] = _row_vector("kc_m_per_rad", kc_m_per_rad, model.fdc.shape[1])
    return model._replace(fdc=fdc)


def pitch_gain(model: dyn.Model) -> np.ndarray:
    """K_c (n_f,) m/rad (a copy; :func:`with_pitch_gain`)."""
    return model.fdc[dyn.FDC_KC].copy()


def with_attitude_gain(model: dyn.Model, gain_si) -> dyn.Model:
    """The Model with the attitude law's gain K (rows ``FDC_K`` …).

    Parameters
    ----------
    gain_si : (2 n_f, 5) array
        Rows: the left wing's FDCs, then the right's; columns :data:`ATTITUDE_STATES`; in m
        per rad (roll, pitch) and m per rad/s (the rates): the layout of a gain file, in SI
        (:func:`attitude_gain_si` converts one in mm/deg).
    """
    n_f = model.fdc.shape[1]
    k = np.asarray(gain_si, dtype=float)
    if k.shape != (2 * n_f, dyn.N_ATT):
        raise ValueError(
            f"gain_si needs {2 * n_f} rows (the left wing's FDCs, then the right's) of "
            f"{dyn.N_ATT} columns ({', '.join(ATTITUDE_STATES)}); got shape {k.shape}"
        )
    fdc = model.fdc.copy()
    fdc[dyn.FDC_K :] = np.vstack([k[:n_f].T, k[n_f:].T])
    return model._replace(fdc=fdc)


def attitude_gain(model: dyn.Model) -> np.ndarray:
    """K (2 n_f, 5), SI, in :func:`with_attitude_gain`'s layout (a copy)."""
    k = model.fdc[dyn.FDC_K :]
    return np.vstack([k[: dyn.N_ATT].T, k[dyn.N_ATT :].T])


def with_controller(model: dyn.Model, controller: str) -> dyn.Model:
    """The Model flying the FDC-reference law ``controller``: a key of :data:`CONTROLLERS`
    ("open", "pitch", "attitude"; ``ints[F_CLOSED_LOOP]``)."""
    if controller not in CONTROLLERS:
        raise ValueError(f"controller {controller!r}: use one of {', '.join(CONTROLLERS)}")
    ints = model.ints.copy()
    ints[dyn.F_CLOSED_LOOP] = CONTROLLERS[controller]
    return model._replace(ints=ints)


def controller_of(model: dyn.Model) -> str:
    """The law the Model flies (:func:`with_controller`)."""
    code = int(model.ints[dyn.F_CLOSED_LOOP])
    return next(name for name, c in CONTROLLERS.items() if c == code)


def position_W(y: np.ndarray) -> np.ndarray:
    """x_B (3,) m, W: the body origin (a view of the state y)."""
    return y[dyn.Y_X : dyn.Y_X + 3]


def joint_angles(y: np.ndarray) -> np.ndarray:
    """θsL, θeL, θsR, θeR (4,) rad: shoulders and elbows (a view)."""
    return y[dyn.Y_TH : dyn.Y_TH + 4]


def velocity_W(y: np.ndarray) -> np.ndarray:
    """ẋ_B (3,) m/s, W: the body origin's velocity (a view)."""
    return y[dyn.Y_XDOT : dyn.Y_XDOT + 3]


def omega_B(y: np.ndarray) -> np.ndarray:
    """ω_B = [p, q, r] (3,) rad/s, B: the body rates (a view)."""
    return y[dyn.Y_OMEGA : dyn.Y_OMEGA + 3]


def crank_angle(y: np.ndarray) -> float:
    """The left crank's angle, rad (the right one is geared to it)."""
    return y[dyn.Y_CRANK]


def fdc_lengths(y: np.ndarray, n_f: int) -> np.ndarray:
    """The FDC lengths l (2, n_f) m: row 0 the left wing, 1 the right (a view)."""
    return y[dyn.Y_FDC : dyn.Y_FDC + 2 * n_f].reshape(2, n_f)


# ---------------------------------------------------------------------------------------------
# The step rule (aerobat.steps): every FDC corner's revolution, the rods' modes over them


def fdc_corners(design: Design) -> list[np.ndarray]:
    """All 3^m combinations of low/nominal/high FDC lengths (m), in the order of
    ``itertools.product`` over the design's FDCs (the all-nominal one in the middle).

    Raises
    ------
    LimitError
        Above :data:`aerobat.limits.MAX_FDC_CORNERS` corners.
    """
    limits.refuse_above(
        3 ** len(design.fdcs),
        "MAX_FDC_CORNERS",
        unit="corners",
        what=f"design {design.name}'s {len(design.fdcs)} FDCs at low/nominal/high",
        way_out="give fewer FDCs (hold some as [lengths])",
    )
    levels = [
        [mm_to_m(f.min_mm), mm_to_m(f.nominal_mm), mm_to_m(f.max_mm)] for f in design.fdcs.values()
    ]
    return [np.array(c) for c in itertools.product(*levels)]


@dataclass(frozen=True)
class CornerSweep:
    """One FDC setting's crank revolution in the ``"rigid"`` system (rods rigid).

    Attributes
    ----------
    fdc_m : (m,) array
        FDC lengths, m.
    crank : (N,) array or None
        Crank angles, rad (None when it does not revolve).
    q : (N, n_q) array or None
        The configurations.
    error : str
        Why it does not revolve (the :class:`~aerobat.linkage.LinkageError`), "" when it does.
    """

    fdc_m: np.ndarray
    crank: np.ndarray | None
    q: np.ndarray | None
    error: str = ""

    @property
    def ok(self) -> bool:
        return not self.error


#: per design digest: its nominal revolution and its FDC corners' (a few designs at a time)
_SWEEPS: dict[str, tuple[CornerSweep, tuple[CornerSweep, ...]]] = {}
#: per design digest and the settings the rods' modes depend on: the step limit
_LIMITS: dict[tuple[str, str], StepLimit] = {}
_CACHE_SIZE = 16
#: one computation per key when threads pack at once (flight.simulate_batch, a load-cell sweep):
#: the others wait for it and take the cached result
_SWEEPS_LOCK = threading.Lock()
_LIMITS_LOCK = threading.Lock()


def design_digest(design: Design) -> str:
    """The design's digest (:func:`aerobat.design.digest`): equal designs, equal digests."""
    return digest(design)


def _remember(cache: dict, key, value):
    if len(cache) >= _CACHE_SIZE:
        cache.pop(next(iter(cache)))
    cache[key] = value
    return value


def corner_sweeps(
    design: Design, points: int = MODE_CRANK_POINTS
) -> tuple[CornerSweep, tuple[CornerSweep, ...]]:
    """The nominal FDCs' revolution and every low/nominal/high corner's (:func:`fdc_corners`),
    in the ``"rigid"`` system, cached per design.

    The continuation between samples steps the crank by at most 2°, so a lock anywhere in the
    revolution is found whatever ``points`` is.

    Raises
    ------
    LinkageError
        When the design cannot even assemble at its reference crank (``linkage.build``).
    """
    key = f"{design_digest(design)}:{points}"
    with _SWEEPS_LOCK:
        hit = _SWEEPS.get(key)
        return hit if hit is not None else _remember(_SWEEPS, key, _sweep_corners(design, points))


def _sweep_corners(design: Design, points: int) -> tuple[CornerSweep, tuple[CornerSweep, ...]]:
    rigid = build(design, "rigid")

    def sweep(fdc_m: np.ndarray) -> CornerSweep:
        try:
            crank, q = rigid.sweep(fdc_m, points=points)
        except LinkageError as err:
            return CornerSweep(fdc_m, None, None, str(err))
        return CornerSweep(fdc_m, crank, q)

    nominal = sweep(rigid.fdc_nominal_m)
    corners = tuple(
        nominal if np.array_equal(c, rigid.fdc_nominal_m) else sweep(c) for c in fdc_corners(design)
    )
    return nominal, corners


def _why(design: Design, error: str) -> str:
    """A LinkageError's message without the design's name and the advice after it."""
    text = error.removeprefix(f"design {design.name}: ")
    return text.rsplit("; ", 1)[0] if "; " in text else text


def check_revolves(design: Design) -> None:
    """Refuse, before a flight, a design that does not revolve at its nominal FDCs or at a
    low/nominal/high corner of its FDC bounds: the controller's saturation, the optimisers'
    search and the step rule all range over those bounds.

    Raises
    ------
    DesignError
        One line naming the FDC bounds (``fdcs.NAME``) and the failing corner, pointing at
        ``aerobat design check``.
    """
    nominal, corners = corner_sweeps(design)
    check = f"aerobat design check {design.name}"
    if not nominal.ok:
        raise DesignError(
            f"design {design.name} does not revolve at its nominal FDC lengths: "
            f"{_why(design, nominal.error)}; check the lengths and the [assembly] branch "
            f"({check} reports the design)"
        )
    failed = [c for c in corners if not c.ok]
    if not failed:
        return
    names = list(design.fdcs)
    nominal_m = nominal.fdc_m

    def off(c: CornerSweep) -> list[int]:
        return [j for j in range(len(names)) if c.fdc_m[j] != nominal_m[j]]

    worst = min(failed, key=lambda c: len(off(c)))  # the fewest FDCs away from nominal
    keys = " and ".join(f"fdcs.{names[j]}" for j in off(worst))
    corner = ", ".join(
        f"{names[j]} = {1e3 * worst.fdc_m[j]:g} mm "
        f"({'max' if worst.fdc_m[j] > nominal_m[j] else 'min'})"
        for j in off(worst)
    )
    raise DesignError(
        f"design {design.name}: the bounds {keys} reach a setting that does not revolve: at "
        f"{corner} (others nominal) {_why(design, worst.error)}; narrow the bounds "
        f"({len(failed)} of {len(corners)} low/nominal/high corners fail: {check} lists them)"
    )


def _limit_key(design: Design, settings: Settings) -> tuple[str, str]:
    """What the rods' modes depend on: the design and the masses, planform and springs."""
    return (
        design_digest(design),
        settings.physical.model_dump_json()
        + settings.planform.model_dump_json()
        + settings.springs.model_dump_json(),
    )


def step_limit(
    design: Design, settings: Settings | None = None, fdc_m: list[np.ndarray] | None = None
) -> StepLimit:
    """What the design's rods allow RK4 (:mod:`aerobat.steps`), cached per design and per
    physical, planform and spring settings (an optimisation packs once per rollout).

    The modes are taken at every crank sample (:data:`aerobat.steps.MODE_CRANK_POINTS`) of the
    nominal FDCs and of every low/nominal/high corner that revolves, the massed wing in the
    pose the KS gives it with the rods rigid, shaped at that setting (ks7's FDCs shape its
    humerus). They do not depend on the FDC references, so every rollout of an optimisation
    takes the same step.

    Parameters
    ----------
    fdc_m : list of (m,) arrays, optional
        Analyse these FDC settings (m) instead of the corners, not cached (e.g. one gait's
        limit). Each must revolve.

    Returns
    -------
    StepLimit
        ``max_stable_dt_s`` is inf when no setting revolves (nothing to analyse).
    """
    settings = Settings() if settings is None else settings
    if fdc_m is not None:
        rig = build(design, "rigid")
        sweeps = [CornerSweep(f, *rig.sweep(f, points=MODE_CRANK_POINTS)) for f in fdc_m]
        return _limit_over(design, settings, sweeps)
    key = _limit_key(design, settings)
    with _LIMITS_LOCK:
        hit = _LIMITS.get(key)
        if hit is not None:
            return hit
        nominal, corners = corner_sweeps(design)
        revolving = [c for c in corners if c.ok]
        if nominal.ok and not any(np.array_equal(c.fdc_m, nominal.fdc_m) for c in revolving):
            revolving.append(nominal)
        return _remember(_LIMITS, key, _limit_over(design, settings, revolving))


def _limit_over(design: Design, settings: Settings, revolving: list[CornerSweep]) -> StepLimit:
    """:func:`step_limit` over the revolutions ``revolving``."""
    rigid = build(design, "rigid")
    names = list(design.fdcs)
    rod_h, rod_r = _rods_of(design)
    shoulder, elbow = wing_joints(design)
    ix = rigid.index
    i_joint = [ix.point(design.wing.humerus, shoulder), ix.point(design.wing.humerus, elbow)]
    i_q = [ix.point(r.massed_link, r.massed_point) for r in (rod_h, rod_r)]
    i_p = [ix.point(r.ks_link, r.ks_point) for r in (rod_h, rod_r)]
    i_hum, i_rad = ix.links.index(design.wing.humerus), ix.links.index(design.wing.radius)
    shaped = bool(_massed_fdcs(design))
    arrays = None
    mass_all, k_all, c_all, crank_all, fdc_all = [], [], [], [], []
    work, mass, bias, trig = np.empty((7, 3)), np.empty((10, 10)), np.empty(10), np.empty((2, 2, 2))
    r_wb, v, ints = np.eye(3), np.zeros(10), np.zeros(dyn.N_INT, dtype=np.int64)
    for corner in revolving:
        fdc_mm = {n: 1e3 * x for n, x in zip(names, corner.fdc_m, strict=True)}
        if arrays is None or shaped:
            arrays = _massed_arrays(design, settings, fdc_mm)
        s, vec, inertia = arrays[0], arrays[1], arrays[2]
        th_s = corner.q[:, i_hum]
        th_e = corner.q[:, i_rad] - th_s
        for a, b in zip(th_s, th_e, strict=True):
            dyn.segment_trig(np.array([a, b, a, b]), trig)
            dyn.mass_matrix_and_bias(s, vec, inertia, ints, v, r_wb, 2, 1.0, trig, work, mass, bias)
            mass_all.append(mass.copy())
        zero = np.zeros(corner.q.shape[1])
        pts = np.array([all_points(rigid.packed, q, zero, zero)[0] for q in corner.q])
        k_b = np.array([[s[dyn.S_ROD_K_H], s[dyn.S_ROD_B_H]], [s[dyn.S_ROD_K_R], s[dyn.S_ROD_B_R]]])
        k_rod, c_rod = steps.rod_matrices(
            k_b,
            (s[dyn.S_ROD_L0_H] > 0.0, s[dyn.S_ROD_L0_R] > 0.0),
            pts[:, i_joint[0]],
            pts[:, i_joint[1]],
            pts[:, i_q],
            pts[:, i_p],
        )
        k_all.append(k_rod)
        c_all.append(c_rod)
        crank_all.append(corner.crank)
        fdc_all += [{n: round(x, 6) for n, x in fdc_mm.items()}] * len(corner.crank)
    if not mass_all:
        return StepLimit((), math.inf, math.inf, 0)
    k_joint, c_joint = steps.joint_matrices(s)
    md = steps.modes(
        np.array(mass_all), np.concatenate(k_all), np.concatenate(c_all), k_joint, c_joint
    )
    rods = steps.rod_modes((rod_h.name, rod_r.name), k_b, md, np.concatenate(crank_all), fdc_all)
    return StepLimit(
        rods=rods,
        max_stable_dt_s=float(md.max_dt.min()),
        max_stable_dt_symmetric_s=float(md.max_dt[:, 0].min()),
        configurations=len(mass_all),
    )


def resolve_step(design: Design, settings: Settings) -> tuple[float, int]:
    """The step (s) a flight of ``design`` with ``settings`` takes and its saving interval in
    steps (:func:`aerobat.steps.resolve_step`), without packing the flight.

    Raises
    ------
    DesignError
        A given ``sim.dt_s`` above the rods' limit, naming the rod, its mode and the step it
        needs; an automatic step below the floor.
    """
    return steps.resolve_step(
        step_limit(design, settings), settings.sim.dt_s, settings.sim.save_every, design.name
    )
