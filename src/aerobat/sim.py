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

import math
from dataclasses import dataclass, field

import numba as nb
import numpy as np

from aerobat import dynamics as dyn
from aerobat._borrow import borrowed
from aerobat.design import GROUND, Design, DesignError, tree_order
from aerobat.design.settings import SegmentPlanform, Settings
from aerobat.integrate import new_workspace, pitch_angle, rk4_step, solve_ks
from aerobat.linkage import (
    Linkage,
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
def observe(m, t, y, r_wb, q1, row, ws=None):
    """Fill one saved sample (see the C_* columns) from the state (ws: scratch, e.g. the
    rollout's :class:`aerobat.integrate.Workspace`, whose contents it overwrites; a sample
    allocates nothing else).

    The angular momentum about the CoM is seed eq. 20 with the standard sign,
    Π = Σ_i (R_WB I_i ω_i + m_i (x_i − x_com) × ẋ_i): the seed prints a minus before the orbital
    term, a typo (with it Π would not be conserved by a free robot; DESIGN.md §1).
    """
    if ws is None:
        ws = new_workspace(m, y.shape[0], q1.shape[1])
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
        m.s, m.vec, m.inertia, m.ints, v, r_wb, 2, 1.0, trig, sc.work_m, sc.mass, sc.bias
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
    _, rod_energy = dyn.rod_forces(m.s, m.vec, v, r_wb, ks_pts, scratch, 2, trig, sc.work_r)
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
        2,
        trig,
        sc.work_a,
        sc.total,
        sc.strip_f,
    )
    # the ω_B rows of Q_aero: Σ r × f about the body origin, in B (aero_forces)
    row[C_AERO_M : C_AERO_M + 3] = scratch[7:10]


@nb.njit(cache=True, nogil=True, error_model="numpy")
def rollout(m, y0, r0, q1_0, dt, n_steps, save_every, t0=0.0, observe_first=True):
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
    """A design + settings packed for the kernel, with the initial state."""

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


#: Settings.control.controller -> the kernel's ints[F_CLOSED_LOOP]
CONTROLLERS = {"open": dyn.CTRL_OPEN, "pitch": dyn.CTRL_PITCH, "attitude": dyn.CTRL_ATTITUDE}
#: the attitude law's measurements (dynamics.ATT_*), their gain units at the edge and the
#: factor from those to SI (m per rad, m per rad/s)
ATTITUDE_STATES = ("roll", "pitch", "roll rate", "pitch rate", "yaw rate")
ATTITUDE_UNITS = ("mm/deg", "mm/deg", "mm/(deg/s)", "mm/(deg/s)", "mm/(deg/s)")
MM_PER_DEG_TO_SI = 1e-3 * 180.0 / math.pi


def attitude_gain_si(gain_mm, fdc_names) -> np.ndarray:
    """Settings.control.attitude_gain (2 n_f rows: left FDCs, then right; columns
    :data:`ATTITUDE_STATES` in :data:`ATTITUDE_UNITS`) as Model.fdc's rows FDC_K… (2 N_ATT,
    n_f), m per rad and m per rad/s."""
    n_f = len(fdc_names)
    k = np.asarray(gain_mm, float)
    if k.shape != (2 * n_f, dyn.N_ATT):
        raise DesignError(
            f"the attitude gain needs {2 * n_f} rows (the FDCs {', '.join(fdc_names)} of the "
            f"left wing, then the right) of {dyn.N_ATT} columns ({', '.join(ATTITUDE_STATES)}); "
            f"got shape {k.shape}"
        )
    k_si = k * MM_PER_DEG_TO_SI
    return np.vstack([k_si[:n_f].T, k_si[n_f:].T])


def pack_model(design: Design, settings: Settings) -> Packed:
    """Pack a design and settings into the kernel's arrays and the initial state (at rest).

    Raises
    ------
    ValueError
        (LinkageError, DesignError) for FDC references outside the design, or a KS that cannot
        assemble at the initial settings.
    """
    ph, sp, ae, ct, sm = (
        settings.physical,
        settings.springs,
        settings.aero,
        settings.control,
        settings.sim,
    )
    ks = build(design, "ks")
    rigid = build(design, "rigid")
    shoulder, elbow = wing_joints(design)
    hum, rad = design.wing.humerus, design.wing.radius
    st = design.stationary[shoulder]
    p_shoulder = np.array([ph.ks_offset_x_m, mm_to_m(st.y_mm), mm_to_m(st.z_mm)])
    fdc_names = tuple(design.fdcs)
    l_zp = rigid.fdc_vector(ct.fdc_ref_mm)  # bounds-checked
    # the massed humerus and radius are rigid: their shape is taken at the FDC references
    fdc_mm = {n: 1000.0 * v for n, v in zip(fdc_names, l_zp, strict=True)}
    massed_fdcs = {
        ln
        for link in (hum, rad)
        for segs in design.links[link].points.values()
        for ln, _ in segs
        if ln in design.fdcs
    }
    if massed_fdcs and ct.controller != "open":
        raise DesignError(
            f"design {design.name}: FDCs {sorted(massed_fdcs)} change the shape of the massed "
            f"humerus/radius ({hum}, {rad}); the closed loop would reshape a rigid body, which "
            "the model does not support yet. Use the open loop for this design"
        )
    l_elbow = _link_point_seg(design, hum, elbow, fdc_mm)
    l_tip = _link_point_seg(design, rad, design.wing.tip, fdc_mm)
    rods = {r.massed_link: r for r in design.rods}
    if set(rods) != {hum, rad}:
        raise DesignError(
            f"design {design.name}: [[rods]] must drive the humerus {hum} and the radius {rad} "
            f"(one each); it drives {sorted(rods)}"
        )
    rod_h, rod_r = rods[hum], rods[rad]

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

    n_f = len(fdc_names)
    kc = np.zeros(n_f) if ct.kc_mm_per_deg is None else np.asarray(ct.kc_mm_per_deg, float)
    if kc.shape != (n_f,):
        raise DesignError(
            f"K_c (kc_mm_per_deg) needs {n_f} values, one per FDC ({', '.join(fdc_names)}); "
            f"got {kc.size}"
        )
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
    s = np.zeros(dyn.N_S)
    s[dyn.S_KS_DET_SIGN] = math.copysign(1.0, ks_det)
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
    s[dyn.S_K_S], s[dyn.S_B_S], s[dyn.S_TH0_S] = sp.shoulder_k_nm_rad, sp.shoulder_b_nms_rad, th_s
    s[dyn.S_K_E], s[dyn.S_B_E], s[dyn.S_TH0_E] = sp.elbow_k_nm_rad, sp.elbow_b_nms_rad, th_e
    s[dyn.S_KD1], s[dyn.S_KP2], s[dyn.S_KD2] = ct.kd1_1_s, ct.kp2_1_s2, ct.kd2_1_s
    s[dyn.S_OMEGA_REF] = 2 * math.pi * ct.flap_hz
    s[dyn.S_PITCH_REF] = deg_to_rad(ct.pitch_ref_deg)
    s[dyn.S_ROLL_REF] = deg_to_rad(ct.roll_ref_deg)
    s[dyn.S_YAW_RATE_REF] = ct.yaw_rate_ref_rad_s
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
    ints = np.zeros(dyn.N_INT, dtype=np.int64)
    ints[dyn.N_SPAN] = ae.n_span
    ints[dyn.N_CHORD] = ae.n_chord
    ints[dyn.F_AERO] = int(ae.enabled)
    ints[dyn.F_CHORDWISE] = int(ae.chordwise)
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
    r0 = rot_y(deg_to_rad(sm.pitch_deg))  # R_y(θ_y): positive θ_y is nose-down
    if sm.roll_deg != 0.0:  # ZYX: R_y(θ_y) R_x(φ) (no product at φ = 0: the flights stay bitwise)
        r0 = r0 @ rot_x(deg_to_rad(sm.roll_deg))
    n_steps = round(sm.t_end_s / sm.dt_s)
    return Packed(
        model=model,
        y0=y0,
        r0=r0,
        q1_0=np.array([q_ks, q_ks]),
        dt=sm.dt_s,
        n_steps=n_steps,
        save_every=sm.save_every,
        fdc_names=fdc_names,
        settings=settings,
        ks_linkage=ks,
        extra={"rod_rest_m": (s[dyn.S_ROD_L0_H], s[dyn.S_ROD_L0_R])},
    )
