"""Full attitude from the FDCs alone: the lateral wingbeat map, its controllability from the
per-wing FDC references, the attitude law designed on it, and the flights that test it
(docs/attitude.md).

The frame of the analysis
-------------------------
Nothing in the model depends on the position, and a steady wind enters only through the
relative wind v − v_∞ (seed eq. 14); gravity is along z. So a flight in a steady wind v_∞ is a
flight in still air seen from a frame moving with v_∞, and every heading is alike in still air.
The periodic orbit of the wingbeat map is therefore the same in every steady wind — the
crosswind [−2, 0.5, 0] m/s included — once the velocities are taken relative to the air and in
the heading frame: the map the analysis uses (:func:`air_maps`: the wind set to zero, the
heading dropped as cyclic). In the wind's own coordinates (inertial velocities, yaw kept) the
same orbit has one more multiplier, exactly 1: the heading, neutral by that symmetry, which the
law (it measures the yaw rate, not the heading) leaves alone. What a steady crosswind changes
is the start: a robot at rest over the ground meets a relative wind from its side.

On the mirror-symmetric orbit the full map splits into the longitudinal block (the seed's
problem, issue 19's synthesis) and the lateral block: roll, lateral air speed, roll and yaw rate
and the wings' differences (:meth:`aerobat.wingbeat.WingbeatMap.symmetry_bases`). A law whose
pitch column is alike on both wings and whose roll, roll-rate and yaw-rate columns are opposite
on the two wings keeps that split; its lateral part acts through the *differential* FDC
references δ_j (left l_ref,zp + δ_j, right − δ_j), n_f inputs.

The synthesis (:func:`synthesize_attitude`)
------------------------------------------
1. Longitudinal: K_c and θ_y,ref from :func:`aerobat.pitchlaw.synthesize_kc`, and the
   orbit of that closed loop (continued along the gain from the open-loop orbit).
2. Lateral: the lifted linearisation of the lateral block about that orbit
   (:func:`lateral_lifted`, ``pieces`` per wingbeat, δ held over each piece), the discrete LQR
   of the per-wingbeat model, projected onto the measured structure δ = −G [φ, r]
   (:data:`DEFAULT_MEASURED`; :func:`project_gain`: the gain that minimises the lifted closed
   loop's LQR cost), then refined about the loop with that gain in the kernel (the prediction
   is then made with the law acting at every RK stage inside the pieces' rollouts).
   With ``heading``: the heading column after them, about their loop, on the map that keeps
   the heading, by Bryson's rule (:func:`bryson`), refined the same way.
3. Controllability (:func:`controllability`): for every lateral and longitudinal multiplier
   λ, σ_min([λI − A, B]) of the per-wingbeat model in scaled units (the PBH test: 0 means no
   input moves that mode), and the singular values of the one-wingbeat reachability matrix of
   the lifted model.
4. The check (``check``): the kernel's closed loop with the whole law — its orbit and
   multipliers by :func:`aerobat.stability.stability`, the issue-19 computation.
5. No stabilising gain (predicted or checked max |λ| ≥ 1): :class:`NotStabilisable`, with the
   controllability evidence (:func:`_no_lateral_gain`).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from aerobat import dynamics as dyn
from aerobat import floquet, lawdesign, pitchlaw
from aerobat import sim as S
from aerobat import wingbeat as wb
from aerobat.design import Design, DesignError, as_design
from aerobat.design.settings import Settings
from aerobat.flight import Trajectory, _split
from aerobat.gains import AttitudeGains, design_sha256
from aerobat.outcome import NotStabilisable
from aerobat.sim import ATTITUDE_STATES
from aerobat.so3 import roll_of
from aerobat.stability import mode_label

#: the lateral measurements of the law (its antisymmetric columns), by their names on the
#: wingbeat map, with the gain column of each; the heading ("yaw" on the map) is measured where
#: the map keeps it (:class:`~aerobat.wingbeat.WingbeatMap` ``heading``)
LATERAL_MEASURED = ("roll", "roll rate", "yaw rate", "yaw")
GAIN_COLUMN = {"roll": "roll", "roll rate": "roll rate", "yaw rate": "yaw rate", "yaw": "heading"}
PITCH_COLUMN = ATTITUDE_STATES.index("pitch")
#: the done-when of issue 21: roll and pitch wingbeat means within this of their references
#: from HOLD_FROM_S, the yaw rate's within YAW_RATE_TOL_RAD_S from YAW_FROM_S
ANGLE_TOL_DEG = 3.0
HOLD_FROM_S = 2.0
YAW_RATE_TOL_RAD_S = 0.1
YAW_FROM_S = 3.0
#: issue 27's heading law: the wingbeat-mean heading within this of ψ_ref from HEADING_FROM_S
HEADING_TOL_DEG = 3.0
HEADING_FROM_S = 3.0
#: the flights of docs/attitude.md
CROSSWIND_M_S = (-2.0, 0.5, 0.0)
START_ROLL_DEG = 10.0
START_YAW_RATE_RAD_S = 1.0
GUST = (4.0, 0.3, (0.0, 1.0, 0.0))  # start (s), duration (s), added wind (W, m/s)
REFINE_STEP = 0.5  # of the way to the projection about the last gain's loop (damped)
#: the excursion of each lateral state (SI: rad, rad/s) at which the heading column alone may
#: take an FDC's whole travel (its gain bound, :func:`bryson`): the standard start's roll and
#: yaw rate, and the heading error that start turns the robot through (0.3 rad = 17°; the
#: wingbeat-mean peaks measured: 15–26°, docs/attitude.md)
BAND = {"roll": math.radians(START_ROLL_DEG), "yaw rate": START_YAW_RATE_RAD_S, "yaw": 0.3}
#: the excursion at which each lateral state is weighed in the heading column's LQR (Bryson's
#: weights, :func:`bryson`): the heading at its done-when tolerance (the band it must be back
#: in), roll and yaw rate at the start's excursion (which the column must not add to); measured
#: against weighing all three at their tolerances in docs/attitude.md
TOLERANCE = {**BAND, "yaw": math.radians(HEADING_TOL_DEG)}
#: the lateral measurements of the default law: roll and yaw rate (the heading with
#: ``heading``); not the roll rate: its wingbeat oscillation (hundreds of deg/s when the wings
#: differ) makes its feedback saturate the FDCs and the lifted model mispredict it
#: (docs/attitude.md)
DEFAULT_MEASURED = ("roll", "yaw rate")


# ---------------------------------------------------------------------------------------------
# Settings of the law


def pitch_gain_mm(kc_mm_per_deg, n_f: int) -> np.ndarray:
    """The seed's pitch law as an attitude gain (2 n_f, 5): the pitch column on both wings."""
    k = np.zeros((2 * n_f, len(ATTITUDE_STATES)))
    k[:n_f, PITCH_COLUMN] = kc_mm_per_deg
    k[n_f:, PITCH_COLUMN] = kc_mm_per_deg
    return k


def with_lateral(gain_mm: np.ndarray, g_lat_mm: np.ndarray, measured=LATERAL_MEASURED[:3]):
    """gain_mm with the lateral columns set from g_lat (n_f, k) (the left wing's, mm/deg and
    mm/(deg/s) on the ``measured`` states of the map, :data:`LATERAL_MEASURED`); the right
    wing's the opposite (mirror)."""
    out = np.array(gain_mm, float)
    n_f = out.shape[0] // 2
    for c, name in enumerate(measured):
        col = ATTITUDE_STATES.index(GAIN_COLUMN[name])
        out[:n_f, col] = g_lat_mm[:, c]
        out[n_f:, col] = -g_lat_mm[:, c]
    return out


# ---------------------------------------------------------------------------------------------
# The maps in still air


def air_maps(
    design: Design,
    settings: Settings,
    section: wb.WingbeatMap,
    workers=None,
    heading: bool | None = None,
) -> tuple[wb.WingbeatMap, wb.WingbeatMap]:
    """(symmetric, full) wingbeat maps of the settings in still air (the wind set to 0: the
    heading cyclic unless ``heading`` keeps it, velocities air-relative in the heading frame),
    sharing ``section``'s crank angle and KS warm start (module docstring)."""
    still = settings.with_overrides(aero={"wind_m_s": (0.0, 0.0, 0.0)})
    sym = wb.WingbeatMap(design, still, symmetric=True, workers=workers)
    full = wb.WingbeatMap(design, still, symmetric=False, workers=workers, heading=heading)
    sym.adopt(section)
    full.adopt(section)
    return sym, full


def to_air(wmap: wb.WingbeatMap, x: np.ndarray) -> np.ndarray:
    """A symmetric map's state in its wind as the still-air map's: the speeds minus the wind
    (the orbit heads along x: no yaw on the symmetric map)."""
    wind = wmap.settings.aero.wind_m_s
    if wind[1] != 0.0:
        raise DesignError("to_air takes a symmetric map's state (no side wind)")
    out = np.array(x, float)
    out[wmap.names.index("forward speed")] -= wind[0]
    out[wmap.names.index("vertical speed")] -= wind[2]
    return out


def scaled_residual(wmap: wb.WingbeatMap, x: np.ndarray) -> float:
    """max |P(x) − x| / scale."""
    return float(np.max(np.abs(wmap(x[None])[0] - x) / wmap.scale))


# ---------------------------------------------------------------------------------------------
# The lateral block, lifted


#: the lateral block, lifted: z the antisymmetric motions (scaled, the basis N of
#: :meth:`~aerobat.wingbeat.WingbeatMap.symmetry_bases`), δ the differential FDC references
#: (mm: left + δ, right − δ), held over each piece (:func:`lateral_lifted`)
LateralLifted = lawdesign.Lifted


def measured_names(lifted: lawdesign.Lifted, measured=LATERAL_MEASURED) -> tuple[str, ...]:
    """The states of the lateral block the law measures: those of ``measured``
    (:data:`LATERAL_MEASURED`, in its order) that the map keeps (the heading only where the map
    keeps it)."""
    unknown = sorted(set(measured) - set(LATERAL_MEASURED))
    if unknown:
        raise DesignError(
            f"the attitude law cannot measure {', '.join(unknown)}: choose among "
            + ", ".join(LATERAL_MEASURED)
        )
    return tuple(n for n in LATERAL_MEASURED if n in measured and n in lifted.names)


def _differential_input(model: dyn.Model, j: int, delta_mm: float) -> dyn.Model:
    fdc = model.fdc.copy()
    fdc[dyn.FDC_ZP, j] += 1e-3 * delta_mm
    fdc[dyn.FDC_ZP_R, j] -= 1e-3 * delta_mm
    return model._replace(fdc=fdc)


def lateral_lifted(
    full: wb.WingbeatMap, x: np.ndarray, *, pieces: int = wb.PIECES, step: float | None = None
) -> LateralLifted:
    """:class:`LateralLifted` about the mirror-symmetric orbit through the full map's state x
    (the map's settings name the attitude controller, so that the differential references
    act). Central differences along the antisymmetric basis: P(x + h n) and P(x − h n) are
    mirror images, so their difference is exactly antisymmetric (as
    :func:`aerobat.wingbeat.lateral_block`), all pieces in one batch."""
    if full.packed.model.ints[dyn.F_CLOSED_LOOP] != dyn.CTRL_ATTITUDE:
        raise ValueError("lateral_lifted needs the attitude controller (per-wing references)")
    step = wb.fd_step(full.settings, step)
    _, n_anti, anti_names = full.symmetry_bases()
    sc = full.scale
    m, n_f = n_anti.shape[1], full.n_f
    _, diff = wb.piece_responses(
        full,
        x,
        pieces=pieces,
        step=step,
        state_dirs=sc[:, None] * n_anti,
        models_at=lambda h: [_differential_input(full.packed.model, j, h) for j in range(n_f)],
    )
    proj = diff @ n_anti  # (pieces, m + n_f, m): onto the antisymmetric basis
    a = np.transpose(proj[:, :m], (0, 2, 1))
    b = np.transpose(proj[:, m:], (0, 2, 1))
    return lawdesign.Lifted(
        a=a,
        b=b,
        names=list(anti_names),
        input_names=[f"δ {n} (left +, right −)" for n in full.packed.fdc_names],
        scale=np.abs(n_anti.T) @ sc,
    )


# ---------------------------------------------------------------------------------------------
# Controllability, projection


pbh = lawdesign.pbh
modal_inputs = lawdesign.modal_inputs
_rho = lawdesign.rho


def project_gain(
    lifted: lawdesign.Lifted,
    q: np.ndarray,
    r_fdc: float,
    g0: np.ndarray,
    bound: np.ndarray,
    g_base: np.ndarray | None = None,
    *,
    measured=LATERAL_MEASURED,
    unit_mm: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """The measured-structure gain G (n_f, k) (mm per scaled measurement of
    :func:`measured_names`): :func:`aerobat.lawdesign.project` within ±bound (per column, or
    (n_f, k)). ``unit_mm`` (n_f,): each input's unit for the cost (r_fdc per unit², Bryson's
    rule: its travel), default 1 mm. Returns (G, M)."""
    c = lifted.rows(measured_names(lifted, measured))
    unit = np.ones(lifted.b.shape[2]) if unit_mm is None else np.asarray(unit_mm, float)
    per = unit[:, None]
    g_n, m_cl = lawdesign.project(
        in_units(lifted, unit),
        c,
        q,
        r_fdc,
        g0 / per,
        np.broadcast_to(bound, g0.shape) / per,
        None if g_base is None else g_base / per,
        ftol=1e-10,
        maxfev=6000,
    )
    return g_n * per, m_cl


def in_units(lifted: lawdesign.Lifted, unit_mm: np.ndarray) -> lawdesign.Lifted:
    """The lifted model with input j in units of unit_mm[j] mm (B's columns times it)."""
    return lawdesign.Lifted(
        a=lifted.a,
        b=lifted.b * np.asarray(unit_mm, float)[None, None, :],
        names=lifted.names,
        input_names=lifted.input_names,
        x=lifted.x,
        scale=lifted.scale,
    )


#: of each FDC's room to its bound the pitch law's swing on the orbit takes: at most half (the
#: K_c synthesis's bound, |K_c| (swing + 10°) ≤ room, gives swing / (swing + 10°), 0.49 on
#: mimic's seed gait)
PITCH_SHARE = 0.5


def lateral_travel_mm(design: Design, model: dyn.Model) -> np.ndarray:
    """Each FDC's travel (mm) left to the differential references: the room from l_ref,zp to
    its nearer bound, less the share :data:`PITCH_SHARE` the pitch law's swing may take on
    the orbit, (n_f,)."""
    fdc = model.fdc
    room = 1e3 * np.minimum(fdc[dyn.FDC_ZP] - fdc[dyn.FDC_MIN], fdc[dyn.FDC_MAX] - fdc[dyn.FDC_ZP])
    return (1.0 - PITCH_SHARE) * room


def bryson(
    names, travel_mm: np.ndarray, band=None, tolerance=None
) -> tuple[dict[str, float], np.ndarray, dict[str, np.ndarray]]:
    """Bryson's rule for the heading column: (q, unit_mm, bound).

    q[name] = 1 / (tolerance / scale)² per scaled state (:data:`TOLERANCE`), each input in
    units of its travel (r = 1 per unit², ``unit_mm`` = travel_mm), and the gain bound of each
    column, mm per scaled unit: the gain at which the start's excursion (:data:`BAND`) alone
    takes the whole travel, travel_mm / (band / scale) (n_f,). ``names``: (name, scale) of
    the states."""
    band = BAND if band is None else band
    tolerance = TOLERANCE if tolerance is None else tolerance
    q, bound = {}, {}
    for name, sc in names:
        q[name] = 1.0 / (tolerance[name] / sc) ** 2
        bound[name] = np.asarray(travel_mm, float) / (band[name] / sc)
    return q, np.asarray(travel_mm, float), bound


def _labelled(values, vectors, names) -> list[dict]:
    return [
        {
            "multiplier": [float(v.real), float(v.imag)],
            "abs": float(abs(v)),
            "mode": mode_label(vectors[:, k], names),
        }
        for k, v in enumerate(values)
    ]


# ---------------------------------------------------------------------------------------------
# The synthesis


#: JSON keys of an attitude synthesis -> (units, description)
ATTITUDE_SYNTHESIS = {
    "design": ("", "design name"),
    "model": ("", "the strip model of every number"),
    "frame": ("", "the maps' frame: still air, heading cyclic (module docstring)"),
    "gain_mm": ("mm/deg, mm/(deg/s)", "K (2 n_f × 5): rows inputs, columns states"),
    "states": ("", "the law's measurements (the gain's columns)"),
    "inputs": ("", "the per-wing FDC references (the gain's rows)"),
    "pitch_ref_deg": ("deg", "θ_y,ref"),
    "kc_mm_per_deg": ("mm/deg", "the pitch column (both wings): issue 19's K_c synthesis"),
    "orbit_residual": ("1", "scaled residual of the orbit linearised about (still air)"),
    "open_loop_lateral": ("1", "the open-loop orbit's lateral multipliers, labelled"),
    "open_loop_longitudinal": ("1", "the open-loop orbit's longitudinal multipliers, labelled"),
    "open_loop_residual": (
        "1",
        "scaled residual of the open-loop orbit (above the tolerance: its multipliers are "
        "those at the best state found)",
    ),
    "pitch_law_lateral_max_abs": ("1", "largest lateral |λ| with the pitch law alone"),
    "controllability": ("", "PBH σ_min([λI − A, B]) per mode, reachability singular values"),
    "lqr_lateral_max_abs": ("1", "lateral |λ| with the full-state LQR gain (held model)"),
    "predicted_lateral": ("1", "the lateral multipliers predicted with the gain (lifted)"),
    "predicted_longitudinal": ("1", "the longitudinal ones (issue 19's synthesis, lifted)"),
    "predicted_max_abs": ("1", "the largest predicted |λ|"),
    "uncontrollable": ("", "modes with |λ| ≥ 1 that no input moves (PBH σ below 1e-6)"),
    "closed_loop_check": ("", "the kernel's closed loop with the gain (stability, issue 19)"),
    "agreement": ("1", "|max |λ| predicted − computed|, lateral and longitudinal"),
    "weights": ("", "the LQR weights (scaled states², mm²), the measured columns and bounds"),
    "refinement": ("", "each projection's gain, prediction and its loop's own lifted |λ|"),
    "heading_column": ("", "the heading column's design (its weights, refinement, PBH); None"),
    "pieces": ("1", "sub-sections per wingbeat of the lifted linearisation"),
    "wall_s": ("s", "wall time"),
}


@dataclass
class AttitudeSynthesis:
    """The attitude law designed on the linearised wingbeat map (:data:`ATTITUDE_SYNTHESIS`)."""

    gains: AttitudeGains
    data: dict = field(default_factory=dict)
    #: the orbit (the still-air full map's state) and that map with the synthesised law
    x_full: np.ndarray | None = field(default=None, repr=False)
    full_map: wb.WingbeatMap | None = field(default=None, repr=False)

    def to_json(self) -> dict:
        return {"gain_file": self.gains.to_json(), **self.data}


def synthesize_attitude(
    design: Design | str,
    settings: Settings | None = None,
    *,
    kc_mm_per_deg=None,
    pitch_ref_deg: float | None = None,
    q_roll: float = 1.0,
    q_yaw_rate: float = 1.0,
    q_heading: float | None = None,
    heading: bool = False,
    measured: tuple[str, ...] = DEFAULT_MEASURED,
    band: dict[str, float] | None = None,
    tolerance: dict[str, float] | None = None,
    q_other: float = 1e-4,
    r_fdc: float = 1e-3,
    bound_mm_per_deg: float = 2.0,
    refine: int = 4,
    aero_model: wb.AeroModel | None = wb.ANALYSIS_MODEL,
    pieces: int = wb.PIECES,
    step: float | None = None,
    check: bool = True,
    workers: int | None = None,
    progress=None,
) -> AttitudeSynthesis:
    """The attitude law's gain from the linearised wingbeat map (module docstring).

    Parameters
    ----------
    settings
        The gait (``control.fdc_ref_mm``) and conditions; the wind's side component is
        irrelevant to the orbit (module docstring) and is dropped for the orbit search.
    kc_mm_per_deg, pitch_ref_deg
        The pitch column; None: :func:`aerobat.pitchlaw.synthesize_kc` designs it.
    q_roll, q_yaw_rate, q_other, r_fdc
        LQR weights of the roll and yaw-rate columns on the scaled roll (rad²) and yaw rate
        ((rad/s / 0.1 ω)²), every other lateral state, and each differential reference (mm²).
    heading
        Measure and hold the heading too (the law's heading column, designed after the roll
        and yaw-rate columns, about their loop, on the lateral block that keeps the heading ψ;
        ψ_ref = 0, the heading the flight starts at). False (default): no heading column, the
        heading drifts.
    q_heading, band, tolerance
        The heading column's LQR by Bryson's rule (:func:`bryson`): each state weighed at its
        :data:`TOLERANCE` (SI; ``tolerance`` replaces it), each reference in units of its
        travel left by the pitch law (:func:`lateral_travel_mm`), the column bounded by that
        travel over the start's heading error (:data:`BAND`; ``band`` replaces entries);
        ``q_heading`` replaces the heading's weight 1 / (3°)².
    measured
        The lateral measurements of the columns designed first (of :data:`LATERAL_MEASURED`
        but the heading, which ``heading`` adds), default :data:`DEFAULT_MEASURED`.
    bound_mm_per_deg
        |G| bound of the roll column, mm/deg (the rate columns: the same per deg/s); the
        heading column's is Bryson's.

    Raises
    ------
    NotStabilisable
        Where no lateral gain of the structure within the bound stabilises the orbit, predicted
        or on the kernel's check (max |λ| ≥ 1), with the evidence (:func:`_no_lateral_gain`):
        nothing is returned, so no gain file is written.
    """
    begin = time.perf_counter()
    say = progress or (lambda msg: None)
    design = as_design(design)
    base = wb.with_aero_model(settings or Settings(), aero_model)
    wind = base.aero.wind_m_s
    # the orbit search in the wind's speed along x (the side component only turns the frame)
    search = base.with_overrides(
        aero={"wind_m_s": (-math.hypot(wind[0], wind[1]), 0.0, wind[2])},
        control={"controller": "open"},
    )
    n_f = len(design.fdcs)
    names = tuple(design.fdcs)
    kc_json = None
    if kc_mm_per_deg is None:
        say("longitudinal: synthesize_kc (issue 19)")
        syn = pitchlaw.synthesize_kc(
            design, search, aero_model=None, step=step, check=False, workers=workers, pieces=pieces
        )
        kc = np.array([syn.kc_mm_per_deg[n] for n in names])
        pitch_ref = syn.pitch_ref_deg
        kc_json = syn.to_json()
        # the pitch column about the open-loop orbit's mean pitch on the given gait, not the
        # pitch law's trim (pitchlaw.synthesize_kc, step 6): the trim moves l_ref,zp towards
        # the FDCs' bounds by K_c × its shift, travel the lateral columns need (measured on
        # mimic's nominal gait with the heading column: trimmed, the crosswind flight
        # saturates to 9.8 s and misses the yaw-rate band by 0.8 rad/s; untrimmed it is held,
        # its pitch 1.5° off θ_y,ref, the law's own offset, inside the 3° band)
        pitch_ref = path_ref = pitch_ref - syn.pitch_shift_deg
        law_gait = search
    else:
        kc = np.asarray(kc_mm_per_deg, float)
        if kc.shape != (n_f,):
            raise DesignError(f"K_c needs {n_f} values (one per FDC of {design.name})")
    if pitch_ref_deg is not None or kc_mm_per_deg is not None:  # a reference of the user's
        pitch_ref = 33.0 if pitch_ref_deg is None else float(pitch_ref_deg)
        path_ref, law_gait = pitch_ref, search
    say("the open-loop orbit")
    # near a neutral open loop (oneloop's |λ| 0.999) the shooting may stall short of the
    # tolerance: its multipliers are then those at the best state found (reported), and the
    # pitch law's orbit is followed from there, or found from the pitch law's own flight
    open_solved = wb.solve_orbit(design, search, symmetric=True, step=step, workers=workers)
    pitch_only = pitch_gain_mm(kc, n_f)
    closed = law_gait.attitude_law(pitch_only, pitch_ref)
    say("the pitch law's orbit (continued along the gain)")
    # the seed's pitch law: the attitude law with this gain, bit for bit (tests)
    k_rad = kc * 180.0 / math.pi  # mm/rad
    path = [pitchlaw.law(search, f * k_rad, math.radians(path_ref)) for f in wb.GAIN_PATH]
    solved = wb.continue_orbit(
        design,
        path,
        open_solved.fp.x,
        open_solved.wmap,
        symmetric=True,
        step=step,
        workers=workers,
        label="the open-loop orbit, continued along the gain",
        before=search,
    )
    if solved is None:
        say("the pitch law's orbit (from its own flight)")
        solved = wb.solve_orbit(design, path[-1], symmetric=True, step=step, workers=workers)
    if not solved.fp.converged:
        raise floquet.FloquetError(
            "the pitch law's orbit was found neither along the gain from the open loop's "
            f"(scaled residual {open_solved.fp.residual:.1e}) nor from its own flight (scaled "
            f"residual {solved.fp.residual:.1e}); give the pitch column (--kc-mm-per-deg, "
            "--pitch-ref-deg) or another --pitch-deg to start from"
        )
    sec = solved.wmap
    # still air: the same orbit, heading cyclic
    _sym_open, full_open = air_maps(
        design, search.attitude_law(0 * pitch_only, pitch_ref), open_solved.wmap, workers
    )
    x_open = to_air(open_solved.wmap, open_solved.fp.x)
    # the roll and yaw-rate columns on the map with the heading cyclic (a law that does not
    # measure it leaves it neutral); the heading column after them, on the map that keeps it
    sym_law, full_law = air_maps(design, closed, sec, workers, heading=False)
    x_heading = None  # the heading-kept map's orbit (the heading column's refinement)
    x_sym = to_air(sec, solved.fp.x)
    e, _, _ = full_law.symmetry_bases()
    x_full = e @ x_sym
    residual = scaled_residual(sym_law, x_sym)
    h = wb.fd_step(base, step)
    # the open loop's multipliers, labelled (still air: no heading multiplier)
    say("open-loop multipliers")
    e_open, _, anti_names = full_open.symmetry_bases()  # heading cyclic: no neutral multiplier
    lat_open, _ = wb.lateral_block(full_open, e_open @ x_open, h)
    v_lat, w_lat = floquet.multipliers(lat_open)
    m_long = open_solved.fp.monodromy
    v_long, w_long = floquet.multipliers(m_long, open_solved.wmap.scale)
    a_long, b_long = wb.linearise(open_solved.wmap, open_solved.fp.x, step=step)
    a_long_s = floquet.scaled(a_long, open_solved.wmap.scale)
    b_long_s = b_long / open_solved.wmap.scale[:, None]
    # the lateral block, lifted, about the pitch law's orbit
    say("the lateral block, lifted")
    lifted = lateral_lifted(full_law, x_full, pieces=pieces, step=step)
    a_h, b_h = lifted.held()
    m = len(lifted.names)
    measured = measured_names(lifted, measured)  # the heading cyclic here: not "yaw"
    omega = 2 * math.pi * base.control.flap_hz
    # mm per scaled unit: roll and heading rad (scale 1), rates rad/s (scale 0.1 ω)
    sc_of = {"roll": 1.0, "roll rate": 0.1 * omega, "yaw rate": 0.1 * omega, "yaw": 1.0}
    per_deg = np.array([sc_of[n] for n in measured]) * 180.0 / math.pi
    q = q_other * np.eye(m)
    for name, w in (("roll", q_roll), ("yaw rate", q_yaw_rate)):
        q[lifted.names.index(name), lifted.names.index(name)] += w
    k_full, _ = lawdesign.lqr(a_h, b_h, q, r_fdc * np.eye(n_f))
    c = lifted.rows(measured)
    g0 = k_full @ c.T  # (n_f, k): the full-state gain's measured columns
    bound = np.broadcast_to(bound_mm_per_deg * per_deg, (n_f, len(measured)))
    say(f"projection onto {', '.join(measured)}")
    g, m_cl = project_gain(lifted, q, r_fdc, g0, bound, measured=measured)
    # refined about the loop with the gain in the kernel (its law acting at every RK stage
    # inside the pieces' rollouts): the lifted model with δ held over a piece mispredicts the
    # law on the rates (docs/attitude.md), so each gain visited is linearised with itself in
    # the loop (exact to the differences), the projection from there moves it half way
    # (REFINE_STEP), and the gain reported is the visited one of least exact LQR cost
    from scipy.linalg import solve_discrete_lyapunov

    def law_map(gain, kept: bool) -> wb.WingbeatMap:
        """The full map flying the attitude law of gain (mm), at full_law's section; ``kept``:
        the heading kept as a state."""
        out = wb.WingbeatMap(
            design,
            full_law.settings.with_overrides(control={"attitude_gain": tuple(map(tuple, gain))}),
            symmetric=False,
            workers=workers,
            heading=kept,
        )
        out.adopt(full_law)
        return out

    def refined(base_mm, g, m_cl, cols, q_k, r_k, unit_k, bound_k, kept: bool, about: str):
        """(g, M, history, chosen, converged) of the refinement of the columns ``cols`` of
        base_mm (the law of base_mm in the kernel's loop), from g and its prediction M."""
        per_k = np.array([sc_of[n] for n in cols]) * 180.0 / math.pi
        history, visited, converged = [], [], False
        x_k = x_heading if kept else x_full
        for it in range(max(1, refine)):
            full_g = law_map(with_lateral(base_mm, g / per_k, cols), kept)
            say(f"the lateral block, lifted, with the gain in the loop (refinement {it + 1})")
            lifted_g = lateral_lifted(full_g, x_k, pieces=pieces, step=step)
            c_k = lifted_g.rows(cols)
            m_own = lifted_g.closed_loop(np.zeros((n_f, len(lifted_g.names))))
            cost = float("inf")
            if _rho(m_own) < 1.0:
                gc = (g / unit_k[:, None]) @ c_k
                cost = float(np.trace(solve_discrete_lyapunov(m_own.T, q_k + r_k * gc.T @ gc)))
            visited.append((g, m_own, cost))
            history.append(
                {
                    "columns": list(cols),
                    "gain_mm": (g / per_k).tolist(),
                    "predicted_max_abs": _rho(m_cl),
                    "predicted_from": about,
                    "exact_max_abs": _rho(m_own),
                    "exact_cost": cost,
                }
            )
            proj_k = {"measured": cols, "unit_mm": unit_k}
            g_new, m_cl = project_gain(lifted_g, q_k, r_k, g, bound_k, g_base=g, **proj_k)
            moved = float(np.max(np.abs(g_new - g)) / max(1e-12, np.max(np.abs(g))))
            history[-1]["projection_moves"] = moved
            if moved <= lawdesign.REFINED_GAIN:
                converged = True
                break
            g = g + REFINE_STEP * (g_new - g)
            m_cl = lifted_g.closed_loop((g - visited[-1][0]) @ c_k)
            about = f"the loop of the gain before (refinement {it + 1})"
        chosen = min(range(len(visited)), key=lambda i: (visited[i][2], _rho(visited[i][1])))
        g, m_own, _ = visited[chosen]
        return g, m_own, history, chosen, converged, with_lateral(base_mm, g / per_k, cols)

    g, m_cl, history, best, converged, gain_mm = refined(
        pitch_only,
        g,
        m_cl,
        measured,
        q,
        r_fdc,
        np.ones(n_f),
        bound,
        False,
        "the pitch law's loop (no lateral gain)",
    )
    bound_json = {n: (bound[:, i] / per_deg[i]).tolist() for i, n in enumerate(measured)}
    if _rho(m_cl) >= 1.0:
        raise NotStabilisable(
            _no_lateral_gain(design, a_h, b_h, _rho(a_h - b_h @ k_full), history, bound_json)
        )
    heading_json = None
    if heading:
        # the heading column about the loop of the roll and yaw-rate gain, the heading kept
        # (neutral with that gain: |λ| = 1), its own LQR, projection and refinement
        say("the heading column: the lateral block with the heading, lifted")
        full_heading = law_map(gain_mm, True)
        x_heading = full_heading.symmetry_bases()[0] @ x_sym
        lifted_h = lateral_lifted(full_heading, x_heading, pieces=pieces, step=step)
        # Bryson's rule (:func:`bryson`): each state weighed at its tolerance, each reference
        # per its travel left by the pitch law, the column bounded so that the start's
        # heading error alone takes that travel
        travel = lateral_travel_mm(design, full_law.packed.model)
        names_h = [(n, sc_of[n]) for n in ("roll", "yaw rate", "yaw")]
        q_b, unit, bound_b = bryson(names_h, travel, {**BAND, **(band or {})}, tolerance)
        if q_heading is not None:
            q_b["yaw"] = q_heading
        q_h = q_other * np.eye(len(lifted_h.names))
        for name, w in q_b.items():
            q_h[lifted_h.names.index(name), lifted_h.names.index(name)] += w
        a_hh, b_hh = lifted_h.held()
        k_h, _ = lawdesign.lqr(a_hh, b_hh * unit[None, :], q_h, np.eye(n_f))
        cols_h = ("yaw",)
        g0_h = (k_h @ lifted_h.rows(cols_h).T) * unit[:, None]
        bound_h = bound_b["yaw"][:, None]
        g_h, m_h = project_gain(lifted_h, q_h, 1.0, g0_h, bound_h, measured=cols_h, unit_mm=unit)
        g_h, m_cl, history_h, best_h, converged_h, gain_mm = refined(
            gain_mm, g_h, m_h, cols_h, q_h, 1.0, unit, bound_h, True, "the loop of the gain above"
        )
        if _rho(m_cl) >= 1.0:
            raise NotStabilisable(
                _no_lateral_gain(
                    design, a_hh, b_hh, _rho(a_hh - (b_hh * unit) @ k_h), history_h, bound_json
                )
            )
        lam_h, sig_h = pbh(a_hh, b_hh)
        heading_json = {
            "weights": {"q": q_b, "r_per_travel2": 1.0, "travel_mm": travel.tolist()},
            "history": history_h,
            "chosen": best_h,
            "converged": converged_h,
            "with_roll_yaw_rate_gain_max_abs": _rho(a_hh),
            "pbh": [
                {"abs": float(abs(v)), "pbh_sigma": float(s_)}
                for v, s_ in zip(lam_h, sig_h, strict=True)
                if abs(v) >= 0.9
            ],
        }
        measured = (*measured, *cols_h)
        bound_json["yaw"] = (bound_h[:, 0] * math.pi / 180.0).tolist()
    pred_lat = np.linalg.eigvals(m_cl)
    pred_lat = pred_lat[np.argsort(-np.abs(pred_lat), kind="stable")]
    pred_long = None
    if kc_json is not None:
        pred_long = [complex(*v) for v in kc_json["closed_loop_multipliers"]]
    # controllability of the lateral block (per wingbeat, held δ) and of the longitudinal
    lam, sig = pbh(a_h, b_h)
    lam_l, sig_l = pbh(a_long_s, b_long_s)
    _, vecs, w_in = modal_inputs(a_h, b_h)
    reach = np.linalg.svd(lifted.reachability(), compute_uv=False)
    uncontrollable = [
        {"multiplier": [float(v.real), float(v.imag)], "pbh_sigma": float(s_)}
        for v, s_ in zip(lam, sig, strict=True)
        if abs(v) >= 1.0 and s_ < 1e-6
    ]
    controllability = {
        "lateral_pbh": [
            {
                "multiplier": [float(v.real), float(v.imag)],
                "abs": float(abs(v)),
                "pbh_sigma": float(s_),
                "mode": mode_label(vecs[:, k], lifted.names),
                "input_gain_per_mm": float(w_in[k]),
            }
            for k, (v, s_) in enumerate(zip(lam, sig, strict=True))
        ],
        "longitudinal_pbh": [
            {
                "multiplier": [float(v.real), float(v.imag)],
                "abs": float(abs(v)),
                "pbh_sigma": float(s_),
            }
            for v, s_ in zip(lam_l, sig_l, strict=True)
        ],
        "lateral_min_pbh_sigma_unstable": float(
            min([s_ for v, s_ in zip(lam, sig, strict=True) if abs(v) >= 1.0] or [float("nan")])
        ),
        "lateral_reachability_singular_values": reach.tolist(),
        "units": "scaled states (DESIGN scale) per mm of differential FDC reference",
    }
    data = {
        "design": design.name,
        "model": wb.model_label(base),
        "frame": "still air, heading cyclic (the orbit of every steady wind)",
        "gain_mm": gain_mm.tolist(),
        "states": list(ATTITUDE_STATES),
        "inputs": [f"{n} {s_}" for s_ in ("left", "right") for n in names],
        "pitch_ref_deg": pitch_ref,
        "kc_mm_per_deg": dict(zip(names, kc.tolist(), strict=True)),
        "orbit_residual": residual,
        "open_loop_lateral": _labelled(v_lat, w_lat, anti_names),
        "open_loop_longitudinal": _labelled(v_long, w_long, open_solved.wmap.names),
        "open_loop_residual": open_solved.fp.residual,
        "pitch_law_lateral_max_abs": _rho(lifted.closed_loop(np.zeros((n_f, m)))),
        "controllability": controllability,
        "lqr_lateral_max_abs": _rho(a_h - b_h @ k_full),
        "predicted_lateral": [[float(v.real), float(v.imag)] for v in pred_lat],
        "predicted_longitudinal": None
        if pred_long is None
        else [[float(v.real), float(v.imag)] for v in pred_long],
        "predicted_max_abs": float(
            max([abs(v) for v in pred_lat] + [abs(v) for v in (pred_long or [])])
        ),
        "uncontrollable": uncontrollable,
        "refinement": {"converged": converged, "history": history, "chosen": best},
        "heading_column": heading_json,
        "weights": {
            "q_roll": q_roll,
            "q_yaw_rate": q_yaw_rate,
            "q_heading": None if heading_json is None else heading_json["weights"]["q"]["yaw"],
            "q_other": q_other,
            "r_fdc_mm2": r_fdc,
            "measured": list(measured),
            "heading_column": None if heading_json is None else "Bryson (heading_column)",
            "bound_mm_per_deg": bound_json,
        },
        "pieces": pieces,
        "kc_synthesis": None
        if kc_json is None
        else {
            k: kc_json[k] for k in ("closed_loop_max_abs", "linearised_about", "open_loop_max_abs")
        },
    }
    if check:
        say("the kernel's closed loop (the orbit and multipliers as aerobat.stability)")
        check_json = closed_loop_check(
            design,
            sym_law.settings.attitude_law(gain_mm, pitch_ref),
            x_sym,
            sym_law,
            step=step,
            workers=workers,
        )
        comp_lat = check_json["max_abs_lateral"]
        comp_long = check_json["max_abs_longitudinal"]
        data["closed_loop_check"] = check_json
        data["agreement"] = {
            "lateral": abs(float(np.max(np.abs(pred_lat))) - comp_lat),
            "longitudinal": None
            if pred_long is None
            else abs(float(max(abs(v) for v in pred_long)) - comp_long),
        }
        if max(comp_lat, comp_long) >= 1.0:
            raise NotStabilisable(
                f"design {design.name}: the gain predicted stable (max |λ| "
                f"{data['predicted_max_abs']:.3f}) leaves the kernel's closed loop unstable: "
                f"lateral |λ| {comp_lat:.3f}, longitudinal {comp_long:.3f} (orbit residual "
                f"{check_json['orbit_residual']:.1e}). No gain written."
            )
    data["wall_s"] = time.perf_counter() - begin
    gains = AttitudeGains(
        design.name,
        design_sha256(design),
        names,
        gain_mm,
        pitch_ref_deg=pitch_ref,
        fdc_ref_mm={
            n: 1e3 * v for n, v in zip(names, sym_law.packed.model.fdc[dyn.FDC_ZP], strict=True)
        },
        synthesis={k: data[k] for k in ("model", "predicted_max_abs", "weights", "pieces")},
    )
    return AttitudeSynthesis(gains, data, x_full, law_map(gain_mm, heading))


def _no_lateral_gain(design, a_h, b_h, lqr_rho, history, bound_mm_per_deg) -> str:
    """The one line that says why no lateral gain of the law's structure stabilises the orbit,
    with the evidence: the worst unstable lateral mode and its PBH σ (0: no FDC moves it),
    what full-state LQR reaches, the best |λ| the refinement reached and the gain's bound."""
    values, sig = pbh(a_h, b_h)
    worst = max(range(len(values)), key=lambda i: abs(values[i]))
    best = min(h["exact_max_abs"] for h in history)
    cols = ", ".join(
        f"{n if n != 'yaw' else 'heading'} ≤ {max(v):.3g}" for n, v in bound_mm_per_deg.items()
    )
    if sig[worst] < 1e-6:
        why = "no FDC moves that mode (uncontrollable)"
    elif lqr_rho < 1.0:
        why = (
            f"the mode is controllable (full-state LQR reaches |λ| {lqr_rho:.3f}) but not by "
            "the measured columns within the bound: wider FDC travel or a larger "
            "--bound-mm-per-deg may"
        )
    else:
        why = f"even full-state feedback within the inputs' cost reaches only |λ| {lqr_rho:.3f}"
    return (
        f"design {design.name}: no lateral gain stabilises the orbit (worst lateral mode |λ| "
        f"{abs(values[worst]):.3f}, PBH σ {sig[worst]:.2g} scaled/mm); the best gain reached "
        f"|λ| {best:.3f} with |K| [{cols}] mm/deg, mm/(deg/s); {why}. No gain written."
    )


def closed_loop_check(
    design: Design,
    still: Settings,
    x_sym: np.ndarray,
    section: wb.WingbeatMap,
    *,
    step: float | None = None,
    workers: int | None = None,
) -> dict:
    """The kernel's closed loop of the still-air settings ``still`` (a mirror-symmetric
    attitude law): its orbit shot from x_sym (a state of ``section``'s symmetric map) and its
    multipliers — the longitudinal block by central differences at the orbit, the lateral
    block by differences along the antisymmetric motions — the computation of
    :func:`aerobat.stability.stability` on the full map, from a given orbit instead of a
    settling flight (which in still air would start the robot in calm air)."""
    solved = wb.solve_orbit(
        design,
        still,
        symmetric=True,
        step=step,
        workers=workers,
        start=x_sym,
        start_label="the pitch law's orbit",
        section=section,
        search=False,
    )
    fp, wmap = solved.fp, solved.wmap
    values, vectors = floquet.multipliers(fp.monodromy, wmap.scale)
    full = wb.WingbeatMap(design, still, symmetric=False, workers=workers)
    full.adopt(wmap)
    e, _, anti_names = full.symmetry_bases()
    h = wb.fd_step(still, step)
    lat, _ = wb.lateral_block(full, e @ fp.x, h)
    lat_values, lat_vectors = floquet.multipliers(lat)
    return {
        "converged": bool(fp.converged),
        "orbit_residual": float(fp.residual),
        "method": solved.method,
        "max_abs_longitudinal": float(np.max(np.abs(values))),
        "max_abs_lateral": float(np.max(np.abs(lat_values))),
        "longitudinal": _labelled(values, vectors, wmap.names),
        "lateral": _labelled(lat_values, lat_vectors, anti_names),
        "map": "full (longitudinal and lateral blocks, still air)",
        "model": wb.model_label(still),
    }


# ---------------------------------------------------------------------------------------------
# Flights in a wind with a gust


def fly_with_wind_steps(
    design: Design | str, settings: Settings, steps: list[tuple[float, tuple]] = ()
) -> Trajectory:
    """:func:`aerobat.flight.simulate` of the settings with the true wind changed at given
    times: ``steps`` [(t_s, wind_W_m_s), …] in time order, each from its t on (a gust is two:
    on, off). The same compiled rollout, continued from where the last piece left it with the
    Model's wind replaced (``Model.vec[V_V_INF]``)."""
    design = as_design(design)
    packed = S.pack_model(design, settings)
    dt, k = packed.dt, packed.save_every
    m = packed.model
    bounds = [0]
    winds = [np.asarray(settings.aero.wind_m_s, float)]
    for t, w in steps:
        n = round(t / dt)
        if n % k or not bounds[-1] < n < packed.n_steps:
            raise ValueError(
                f"a wind step at t = {t:g} s must fall inside the flight on a saved sample "
                f"(every {k * dt:g} s)"
            )
        bounds.append(n)
        winds.append(np.asarray(w, float))
    bounds.append(packed.n_steps)
    y, r, q1 = packed.y0, packed.r0, packed.q1_0
    pieces, status, done = [], dyn.STATUS_OK, 0
    begin = time.perf_counter()
    for i, wind in enumerate(winds):
        vec = m.vec.copy()
        vec[dyn.V_V_INF] = wind
        mi = m._replace(vec=vec)
        n = bounds[i + 1] - bounds[i]
        samples, status, n_done, y, r, q1 = S.rollout(mi, y, r, q1, dt, n, k, done * dt, i == 0)
        pieces.append(samples)
        done += n_done
        if status != dyn.STATUS_OK:
            break
    samples = np.concatenate(pieces, axis=0)
    reason, outcome = "", "ok"
    if status != dyn.STATUS_OK:
        outcome = "failed"
        reason = f"stopped at t = {done * dt:.4f} s: {S.failure_reason(packed, status, y, q1)}"
    return Trajectory(
        data=_split(samples, len(packed.fdc_names)),
        design=design.name,
        settings=settings,
        fdc_names=packed.fdc_names,
        status=outcome,
        reason=reason,
        wall_time_s=time.perf_counter() - begin,
        design_json=design.model_dump_json(),
        dt_s=packed.dt,
        extra={"wind_steps": [(float(t), list(map(float, w))) for t, w in steps]},
    )


def wingbeat_means(t: np.ndarray, x: np.ndarray, period: float) -> tuple[np.ndarray, np.ndarray]:
    """(window starts, means) of x over each whole wingbeat from t = 0: the wingbeat mean of
    :mod:`aerobat.metrics` centred on (k + ½) T."""
    from aerobat.metrics import centred_wingbeat_mean

    n = int(np.floor((t[-1] - t[0]) / period + 1e-9))
    starts = t[0] + period * np.arange(max(n, 0))
    return starts, centred_wingbeat_mean(t, x, period, starts + 0.5 * period)


def law_saturation(traj: Trajectory) -> dict | None:
    """Where the attitude law's l_ref,w = l_ref,zp,w + K_w (e_ref − e) (before the kernel's
    clip, :func:`aerobat.control.fdc_references`) lies outside an FDC's bounds along a flight's
    saved samples: the share of samples at which any FDC of either wing does, by FDC (either
    wing), and the last such time (None: never). None for a flight without the attitude law."""
    from aerobat.disturbance import flown_design
    from aerobat.so3 import pitch_of, yaw_of

    s = traj.settings
    if s.control.controller != "attitude" or not traj["t"].size:
        return None
    m = S.pack_model(flown_design(traj), s).model
    fdc, ref = m.fdc, m.s
    r_wb, omega_b = traj["R_WB"], traj["omega_B"]
    e = np.empty((len(r_wb), dyn.N_ATT))  # e_ref − e, as the kernel's
    e[:, dyn.ATT_ROLL] = ref[dyn.S_ROLL_REF] - roll_of(r_wb)
    e[:, dyn.ATT_PITCH] = ref[dyn.S_PITCH_REF] - pitch_of(r_wb)
    e[:, dyn.ATT_ROLL_RATE] = -omega_b[:, 0]
    e[:, dyn.ATT_PITCH_RATE] = -omega_b[:, 1]
    e[:, dyn.ATT_YAW_RATE] = ref[dyn.S_YAW_RATE_REF] - omega_b[:, 2]
    d_psi = ref[dyn.S_HEADING_REF] - yaw_of(r_wb)
    e[:, dyn.ATT_HEADING] = d_psi - 2.0 * np.pi * np.floor((d_psi + np.pi) / (2.0 * np.pi))
    out = np.zeros((len(r_wb), fdc.shape[1]), dtype=bool)
    for side, zp in enumerate((dyn.FDC_ZP, dyn.FDC_ZP_R)):
        k = fdc[dyn.FDC_K + side * dyn.N_ATT : dyn.FDC_K + (side + 1) * dyn.N_ATT]
        l_w = fdc[zp][None, :] + e @ k
        out |= (l_w < fdc[dyn.FDC_MIN][None, :]) | (l_w > fdc[dyn.FDC_MAX][None, :])
    hit = np.any(out, axis=1)
    return {
        "fraction": float(np.mean(hit)),
        "by_fdc": {n: float(v) for n, v in zip(traj.fdc_names, out.mean(axis=0), strict=True)},
        "last_s": float(traj["t"][hit][-1]) if hit.any() else None,
    }


def attitude_metrics(traj: Trajectory, gust_s: float | None = None) -> dict:
    """The done-when's measures on a flight's wingbeat means: the largest |roll − φ_ref| and
    |pitch − θ_y,ref| (deg) from :data:`HOLD_FROM_S` and |yaw rate − r_ref| (rad/s) from
    :data:`YAW_FROM_S`, whether each is within its tolerance, and the heading and lateral
    drift at the end. With a gust at ``gust_s``: each signal's largest error after it and
    ``recovered_after_s``, the time from the gust's onset until the wingbeat means stay within
    the tolerance (None: never). ``saturation``: :func:`law_saturation`."""
    s = traj.settings
    ct = s.control
    period = 1.0 / ct.flap_hz
    t = traj["t"]
    r = traj["R_WB"]
    heading_deg = np.degrees(np.unwrap(np.arctan2(r[:, 1, 0], r[:, 0, 0])))
    out = {"ok": traj.ok, "reason": traj.reason, "t_end_s": float(t[-1]) if t.size else 0.0}
    signals = {
        "roll_deg": (
            np.degrees(roll_of(traj["R_WB"])),
            ct.roll_ref_deg,
            HOLD_FROM_S,
            ANGLE_TOL_DEG,
        ),
        "pitch_deg": (np.degrees(traj["pitch"]), ct.pitch_ref_deg, HOLD_FROM_S, ANGLE_TOL_DEG),
        "yaw_rate_rad_s": (
            traj["omega_B"][:, 2],
            ct.yaw_rate_ref_rad_s,
            YAW_FROM_S,
            YAW_RATE_TOL_RAD_S,
        ),
        "heading_deg": (heading_deg, ct.heading_ref_deg, HEADING_FROM_S, HEADING_TOL_DEG),
    }
    # the heading is held only by a law that measures it (a non-zero heading column)
    gain = ct.attitude_gain if ct.controller == "attitude" else None
    holds_heading = gain is not None and any(row[-1] != 0.0 for row in gain)
    held = True
    for name, (x, ref, t0, tol) in signals.items():
        starts, means = wingbeat_means(t, x, period)
        late = starts >= t0 - 1e-9
        err = float(np.max(np.abs(means[late] - ref))) if late.any() else None
        ok = err is not None and err <= tol and out["t_end_s"] >= t0
        if name != "heading_deg" or holds_heading:
            held = held and ok and traj.ok
        out[name] = {
            "max_error_from": err,
            "from_s": t0,
            "tolerance": tol,
            "within": ok,
            "final_mean": float(means[-1]) if means.size else None,
        }
        if gust_s is not None:
            after = starts >= gust_s - 1e-9
            bad = np.nonzero(after & (np.abs(means - ref) > tol))[0]
            out[name]["max_error_after_gust"] = (
                float(np.max(np.abs(means[after] - ref))) if after.any() else None
            )
            if not bad.size:
                out[name]["recovered_after_s"] = 0.0
            elif bad[-1] == len(means) - 1:
                out[name]["recovered_after_s"] = None
            else:
                out[name]["recovered_after_s"] = float(starts[bad[-1] + 1] - gust_s)
    out["saturation"] = law_saturation(traj)
    out["heading_change_deg"] = float(heading_deg[-1] - heading_deg[0]) if t.size else 0.0
    out["lateral_drift_m"] = float(traj["x_W"][-1, 1] - traj["x_W"][0, 1])
    out["held"] = bool(held)
    return out


def standard_settings(
    gains: AttitudeGains,
    settings: Settings | None = None,
    *,
    t_end_s: float = 10.0,
    wind_m_s=CROSSWIND_M_S,
    roll_deg: float = START_ROLL_DEG,
    yaw_rate_rad_s: float = START_YAW_RATE_RAD_S,
    pitch_deg: float | None = None,
) -> Settings:
    """The settings of the standard test of docs/attitude.md with the gain file's law: its
    gait in the crosswind, from the rolled, yawing start, the start pitch the law's reference
    unless given (:func:`attitude_flights`' closed loop)."""
    start = {
        "t_end_s": t_end_s,
        "roll_deg": roll_deg,
        "yaw_rate_rad_s": yaw_rate_rad_s,
        "pitch_deg": gains.pitch_ref_deg if pitch_deg is None else pitch_deg,
    }
    return gains.apply(settings or Settings()).with_overrides(
        sim=start, aero={"wind_m_s": tuple(wind_m_s)}
    )


def attitude_flights(
    design: Design | str,
    gains: AttitudeGains,
    settings: Settings | None = None,
    *,
    t_end_s: float = 10.0,
    wind_m_s=CROSSWIND_M_S,
    roll_deg: float = START_ROLL_DEG,
    yaw_rate_rad_s: float = START_YAW_RATE_RAD_S,
    pitch_deg: float | None = None,
    gust=GUST,
    workers: int | None = None,
) -> dict:
    """The flights of docs/attitude.md: open loop and the attitude law, each in the crosswind
    from the rolled, yawing start, and each again with the gust; the same gait (the gain
    file's), the start pitch the law's reference unless given.

    Returns
    -------
    dict
        name -> {"trajectory": Trajectory, "metrics": :func:`attitude_metrics`}.
    """
    from concurrent.futures import ThreadPoolExecutor

    design = as_design(design)
    closed = standard_settings(
        gains,
        settings,
        t_end_s=t_end_s,
        wind_m_s=wind_m_s,
        roll_deg=roll_deg,
        yaw_rate_rad_s=yaw_rate_rad_s,
        pitch_deg=pitch_deg,
    )
    opened = closed.open_loop()
    t0, dur, extra = gust
    gust_on = tuple(w + d for w, d in zip(wind_m_s, extra, strict=True))
    gust_steps = [(t0, gust_on), (t0 + dur, tuple(wind_m_s))] if t0 + dur < t_end_s else []
    runs = {
        "open loop": (opened, []),
        "attitude law": (closed, []),
        "open loop, gust": (opened, gust_steps),
        "attitude law, gust": (closed, gust_steps),
    }
    with ThreadPoolExecutor(workers or 2) as pool:
        trajs = list(pool.map(lambda a: fly_with_wind_steps(design, *a), runs.values()))
    return {
        name: {
            "trajectory": tr,
            "metrics": attitude_metrics(tr, t0 if steps else None),
            "wind_steps": steps,
        }
        for (name, (_, steps)), tr in zip(runs.items(), trajs, strict=True)
    }


def gust_table(results: dict) -> str:
    """The gust's recovery (markdown): per flight with a gust, each signal's largest
    wingbeat-mean error after the gust and the time to be back within tolerance for good."""
    rows = [
        "| flight | roll: max error (deg), back within 3° after (s) "
        "| pitch: max error (deg), back after (s) | yaw rate: max error (rad/s), back within "
        "0.1 after (s) |",
        "|---|---|---|---|",
    ]
    for name, res in results.items():
        mt = res["metrics"]
        if "max_error_after_gust" not in mt["roll_deg"]:
            continue
        cells = []
        for key, fmt in (("roll_deg", ".1f"), ("pitch_deg", ".1f"), ("yaw_rate_rad_s", ".2f")):
            m_ = mt[key]
            back = m_["recovered_after_s"]
            cells.append(
                f"{format(m_['max_error_after_gust'], fmt)}, "
                + ("never" if back is None else f"{back:.1f}")
            )
        rows.append(f"| {name} | " + " | ".join(cells) + " |")
    return "\n".join(rows)


def flights_table(results: dict) -> str:
    """The report's table of :func:`attitude_flights` (markdown)."""
    rows = [
        "| flight | status | max roll error from 2 s (deg) | max pitch error from 2 s (deg) "
        "| max yaw-rate error from 3 s (rad/s) | held | heading change (deg) |",
        "|---|---|---|---|---|---|---|",
    ]

    def f(v, fmt):
        return "—" if v is None else format(v, fmt)

    for name, res in results.items():
        mt = res["metrics"]
        status = "ok" if mt["ok"] else f"failed at {mt['t_end_s']:.2f} s"
        rows.append(
            f"| {name} | {status} | {f(mt['roll_deg']['max_error_from'], '.2f')} "
            f"| {f(mt['pitch_deg']['max_error_from'], '.2f')} "
            f"| {f(mt['yaw_rate_rad_s']['max_error_from'], '.3f')} "
            f"| {'yes' if mt['held'] else 'no'} | {mt['heading_change_deg']:.0f} |"
        )
    return "\n".join(rows)
