"""The seed's pitch stabiliser designed: K_c of l_ref = l_ref,zp + K_c (θ_y,ref − θ_y) (seed
eq. 22) from the lifted linearisation of the longitudinal wingbeat map, refined about its own
closed loop and checked against the kernel's (docs/stability.md, K_c synthesis). A law on the
core of :mod:`aerobat.wingbeat` and :mod:`aerobat.lawdesign`.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from types import SimpleNamespace

import numpy as np

from aerobat import dynamics as dyn
from aerobat import floquet, lawdesign
from aerobat import sim as S
from aerobat.design import Design, as_design
from aerobat.design.settings import Settings
from aerobat.disturbance import T_END_S, disturbed_settings
from aerobat.flight import simulate_batch
from aerobat.outcome import NotStabilisable
from aerobat.stability import stability
from aerobat.wingbeat import (
    ANALYSIS_MODEL,
    GAIN_PATH,
    PIECES,
    SEARCH_BEATS,
    SETTLE_BEATS,
    AeroModel,
    WingbeatMap,
    central_monodromy,
    continue_orbit,
    lifted_linearisation,
    model_label,
    orbit_pitch,
    solve_orbit,
    with_aero_model,
)

#: the pitch deviation the law is built to correct (its band: ±10° starts back within 3° from
#: 3 s, issue 27): the law's swing on the orbit plus this much within each FDC's travel
BAND_DEG = 10.0
BACKOFF = 2  # times the bound is scaled down where the band's flights ask too much of an FDC
BACKOFF_MARGIN = 0.95  # the bound scaled to this share of what the flights allowed

# ---------------------------------------------------------------------------------------------
# K_c from the linearised wingbeat map


#: JSON keys of a synthesis result -> (units, description)
SYNTHESIS = {
    "kc_mm_per_deg": ("mm/deg", "K_c of l_ref = l_ref,zp + K_c (θ_y,ref − θ_y), by FDC"),
    "pitch_ref_deg": (
        "deg",
        "θ_y,ref: the closed-loop orbit's wingbeat-mean pitch, the pitch held",
    ),
    "fdc_ref_mm": (
        "mm",
        "l_ref,zp the gain is flown with: the FDCs' wingbeat-mean references on its orbit",
    ),
    "band_flights": (
        "",
        "the ±band_deg starts from rest flown with the gain: fdc_demand, the most asked of an "
        "FDC's travel (≤ 1: none at its bound), asked_by_design (each design's, the bound scaled "
        "by 0.95/asked between them), bound_scale, the kc limit's scaling, backed_off (why "
        "a smaller bound was not taken: it left no stabilising gain; else null)",
    ),
    "pitch_shift_deg": (
        "deg",
        "θ_y,ref − the open-loop orbit's mean pitch: how far the law's own swing moves the orbit",
    ),
    "model": ("", "the strip model of every number"),
    "map": ("", "longitudinal: the synthesis and its predictions are on the symmetric map"),
    "closed_loop_max_abs": (
        "1",
        "predicted largest |λ| with K_c: the kernel's closed loop linearised about the gain's "
        "own orbit (symmetric map), else the lifted model's",
    ),
    "closed_loop_multipliers": ("1", "predicted multipliers with K_c [re, im], largest first"),
    "held_max_abs": ("1", "the prediction of the per-wingbeat model (l_ref held a wingbeat)"),
    "lifted_max_abs": ("1", "the lifted model's prediction (l_ref held over each piece)"),
    "open_loop_max_abs": ("1", "largest |λ| of the open-loop map"),
    "lqr_max_abs": ("1", "largest |λ| with the full-state LQR gain (per-wingbeat model)"),
    "open_loop_residual": ("1", "scaled residual of the open-loop orbit linearised about"),
    "linearised_about": ("", "the orbit of the last linearisation: open loop, or closed loop"),
    "closed_loop_check": ("", "the kernel's closed loop with K_c: its orbit and multipliers"),
    "kc_limit_mm_per_deg": (
        "mm/deg",
        "the |K_c| bound by FDC: the given one, or less where "
        "the law's swing on the orbit and a band_deg deviation would reach the FDC's bounds",
    ),
    "pitch_swing_deg": ("deg", "max |θ_y − θ_y,ref| within the open-loop orbit's wingbeat"),
    "projected": ("", "the last projection's gain and prediction, where K_c is not it"),
    "pieces": ("1", "sub-sections per wingbeat of the lifted linearisation"),
    "q_pitch": ("1", "LQR weight on pitch (rad²)"),
    "r_fdc": ("1", "LQR weight on each FDC reference (mm²)"),
    "dt_s": ("s", "RK4 step of the wingbeat map: sim.dt_s, or the automatic one"),
    "wall_s": ("s", "wall time"),
}


@dataclass(frozen=True)
class Synthesis:
    """K_c designed on the linearised wingbeat map (:data:`SYNTHESIS`)."""

    kc_mm_per_deg: dict[str, float]
    closed_loop_max_abs: float
    open_loop_max_abs: float
    lqr_max_abs: float
    pitch_ref_deg: float
    q_pitch: float
    r_fdc: float
    wall_s: float
    full_state_gain: np.ndarray = field(repr=False)
    model: str = "seed"
    map: str = "longitudinal"
    closed_loop_multipliers: list = field(default_factory=list)
    held_max_abs: float = float("nan")
    lifted_max_abs: float = float("nan")
    open_loop_residual: float = float("nan")
    linearised_about: str = "open loop"
    closed_loop_check: dict | None = None
    pieces: int = PIECES
    kc_limit_mm_per_deg: dict = field(default_factory=dict)
    pitch_swing_deg: float = float("nan")
    projected: dict | None = None
    fdc_ref_mm: dict = field(default_factory=dict)
    band_flights: dict = field(default_factory=dict)
    pitch_shift_deg: float = 0.0
    dt_s: float = math.nan

    def to_json(self) -> dict:
        return {k: getattr(self, k) for k in SYNTHESIS}


_rho = lawdesign.rho


def project_pitch_gain(
    lifted: lawdesign.Lifted,
    q: np.ndarray,
    r_fdc: float,
    i_pitch: int,
    k0: np.ndarray,
    bound,
    k_base: np.ndarray | None = None,
):
    """The pitch-only gain k (input units per rad): :func:`aerobat.lawdesign.project` with the
    pitch as the one measurement (C = e_θᵀ), u_i = −(k − k_base) θ_i at every piece on top of
    the k_base the linearisation already closes; Powell from k0 within ±bound (scalar or per
    input). Returns (k, M)."""
    n = lifted.a.shape[1]
    c = np.eye(n)[i_pitch][None, :]
    bound = np.broadcast_to(np.asarray(bound, float), np.shape(k0))[:, None]
    base = None if k_base is None else np.asarray(k_base, float)[:, None]
    g, m_cl = lawdesign.project(
        lifted, c, q, r_fdc, np.asarray(k0, float)[:, None], bound, base, ftol=1e-12
    )
    return g[:, 0], m_cl


def synthesize_kc(
    design: Design | str,
    settings: Settings | None = None,
    *,
    q_pitch: float = 1.0,
    r_fdc: float = 1e-3,
    q_other: float = 1e-4,
    kc_bound_mm_per_deg: float = 2.0,
    band_deg: float = BAND_DEG,
    aero_model: AeroModel | None = ANALYSIS_MODEL,
    settle_beats: int = SETTLE_BEATS,
    search_beats: int = SEARCH_BEATS,
    step: float | None = None,
    pieces: int = PIECES,
    refine: int = 3,
    check: bool = True,
    workers: int | None = None,
) -> Synthesis:
    """K_c for the seed's pitch stabiliser from the linearised wingbeat map (longitudinal).

    1. The open-loop orbit (:func:`solve_orbit` on the symmetric map) and its lifted
       linearisation (:func:`lifted_linearisation`, ``pieces`` per wingbeat), u = Δl_ref in mm.
    2. The discrete LQR gain K (scipy ``solve_discrete_are``) of the per-wingbeat model
       (l_ref held over a wingbeat) for the cost Σ q_pitch δθ² + q_other |x_s|² + r_fdc |u|²:
       full state feedback.
    3. Projected onto the seed's structure u = K_c (θ_y,ref − θ_y): the pitch-only gain that
       minimises the same cost of the lifted closed loop (the law acting on the pitch at every
       piece, as the kernel's acts on it at every step), from K's pitch column, within
       ±kc_bound_mm_per_deg and within the FDCs' travel: |K_c| (swing + ``band_deg``) no more
       than each FDC's room from l_ref,zp to its nearer bound, the swing the orbit's pitch
       oscillation about its mean within the wingbeat (no FDC at its bound in the flights the
       law is built for, ±``band_deg`` starts).
    4. Up to ``refine`` times: the kernel's closed loop, its orbit followed from the last one
       as the gain is raised in steps (:data:`GAIN_PATH`) towards the projected gain, as far
       as the orbit goes (a fold ends it), the lifted linearisation about it (the law in the
       loop), and the projection again from there; until the gain moves less than
       :data:`aerobat.lawdesign.REFINED_GAIN` of itself. The prediction is then made about the
       orbit of (nearly) the gain itself: the law moves the orbit (it swings l_ref with the
       wingbeat's pitch), which a linearisation about the open-loop orbit cannot see.
    5. The trim: θ_y,ref is the wingbeat-mean pitch of the gain's own orbit and l_ref,zp
       (``fdc_ref_mm``) the FDCs' wingbeat-mean references there — the same law, written so
       that it holds the pitch it names (the law's own swing moves the orbit's mean pitch).
    6. The band's flights (:func:`band_demand`): the ±``band_deg`` starts from rest with the
       trimmed law; where they ask an FDC for more than its travel, the bound is scaled by
       :data:`BACKOFF_MARGIN` / asked and steps 3–5 run again (:data:`BACKOFF` times at most; a
       smaller bound that leaves no stabilising gain keeps the larger one's).
    7. ``check``: the kernel's closed loop with the final gain on the full map — its orbit, its
       longitudinal and lateral multipliers (what ``stability --controller pitch`` computes).

    Every number is of one strip model: ``aero_model`` (default :data:`ANALYSIS_MODEL`, the
    smooth one: the seed's map is too rough for the pieces' differences; None: the
    settings').

    The inputs u are the free FDCs' references (:func:`aerobat.sim.free_fdcs`): an FDC that
    shapes the massed humerus or radius is held (its column of B zeroed, its K_c bound 0).

    Raises
    ------
    DesignError
        Before any flight, for a design with no free FDC (:func:`aerobat.sim.pitch_inputs`).
    """
    from scipy.linalg import solve_discrete_lyapunov

    begin = time.perf_counter()
    design = as_design(design)
    inputs = S.pitch_inputs(design)  # the free FDCs' indices; refuses a design with none
    base = with_aero_model(settings or Settings(), aero_model)
    open_settings = base.open_loop()
    solved = solve_orbit(
        design,
        open_settings,
        symmetric=True,
        settle_beats=settle_beats,
        search_beats=search_beats,
        step=step,
        workers=workers,
    )
    if solved.orbit.period_beats != 1:
        raise floquet.FloquetError(
            "the open-loop flight has no period-1 orbit to linearise about (it locks into a "
            f"period-{solved.orbit.period_beats} one)"
        )
    wmap, fp = solved.wmap, solved.fp
    lifted = lifted_linearisation(wmap, fp.x, pieces=pieces, step=step)
    a_s, b_s = lifted.held()
    # the inputs: the free FDCs only; those that shape the massed humerus/radius are held at
    # l_ref,zp (K_c = 0, aerobat.sim.held_fdcs)
    held_in = np.ones(b_s.shape[1], dtype=bool)
    held_in[inputs] = False
    b_s = np.where(held_in[None, :], 0.0, b_s)
    n, m = b_s.shape
    i_pitch = wmap.names.index("pitch")
    q = q_other * np.eye(n)
    q[i_pitch, i_pitch] += q_pitch
    r = r_fdc * np.eye(m)
    k_full, _ = lawdesign.lqr(a_s, b_s, q, r)
    pitch = orbit_pitch(wmap, fp.x)
    pitch_ref = float(np.mean(pitch[:-1]))  # the wingbeat mean (every step of one wingbeat)
    # the law's swing on the orbit and the deviation it corrects, |K_c| (max |θ_y − θ_y,ref| +
    # band), within each FDC's room from l_ref,zp to its nearer bound: no FDC at its bound
    # in the flights the law is built for
    swing = float(np.max(np.abs(pitch - pitch_ref)))
    fdc = wmap.packed.model.fdc
    room_mm = 1e3 * np.minimum(
        fdc[dyn.FDC_ZP] - fdc[dyn.FDC_MIN], fdc[dyn.FDC_MAX] - fdc[dyn.FDC_ZP]
    )
    bound = np.minimum(
        kc_bound_mm_per_deg * 180.0 / math.pi, room_mm / (swing + math.radians(band_deg))
    )
    bound = np.where(held_in, 0.0, bound)
    names = wmap.packed.fdc_names

    def along(k_from, k_to, x, sec, label):
        """The closed loop's orbit of gain k_to continued from that of k_from (x on sec)."""
        return continue_orbit(
            design,
            [law(open_settings, k_to, pitch_ref)],
            x,
            sec,
            symmetric=True,
            step=step,
            workers=workers,
            label=label,
            before=law(open_settings, k_from, pitch_ref),
        )

    def within(bound):
        """Steps 3–4 within the |K_c| bound (mm/rad, by FDC): the projected, refined gain and
        its prediction; NotStabilisable where it leaves the loop unstable."""
        k, m_cl = project_pitch_gain(lifted, q, r_fdc, i_pitch, k_full[:, i_pitch], bound)
        e_p = np.eye(n)[i_pitch]
        held = _rho(a_s - np.outer(b_s @ k, e_p))
        about = "the open-loop orbit"
        x_closed = fp.x
        section, k_done = wmap, np.zeros_like(k)
        refined, converged = 0, False
        visited = []  # (gain, solved): the closed-loop orbits the refinement went through
        k_projected, rho_projected = k, _rho(m_cl)

        for _ in range(refine):
            # follow the closed loop's orbit from the gain linearised about towards the new one,
            # in steps; as far as it goes (a fold ends the branch): linearise there, project again
            reached, k_prev = None, k_done
            for frac in GAIN_PATH:
                k_step = k_done + frac * (k - k_done)
                c_solved = along(
                    k_prev,
                    k_step,
                    x_closed,
                    section,
                    "the open-loop orbit, continued along the gain",
                )
                if c_solved is None:
                    break
                x_closed, section, reached, k_prev = c_solved.fp.x, c_solved.wmap, k_step, k_step
                visited.append((k_step, c_solved))
            if reached is None:
                break
            k_done = reached
            c_lifted = lifted_linearisation(section, x_closed, pieces=pieces, step=step)
            k, m_cl = project_pitch_gain(c_lifted, q, r_fdc, i_pitch, k_done, bound, k_base=k_done)
            k_projected, rho_projected = k, _rho(m_cl)
            refined += 1
            about = f"the closed-loop orbit of K_c = {_mm_per_deg(k_done)} mm/deg"
            about += f" (refinement {refined})"
            moved = np.max(np.abs(k - k_done))
            if moved <= lawdesign.REFINED_GAIN * max(1e-12, np.max(np.abs(k))):
                converged = True
                break
        if visited and (not converged or rho_projected >= 1.0):
            # the projected gain is not one whose own orbit the linearisation was made about (or
            # it leaves the loop unstable): report the gain the refinement reached of least cost,
            # stable if one is, with its own orbit's multipliers (exact: the prediction is then
            # the linearisation about that very orbit)
            def exact(item):
                k_v, sv = item
                m_v = floquet.scaled(sv.fp.monodromy, sv.wmap.scale)
                rho = _rho(m_v)
                if rho >= 1.0:
                    return (1, rho, m_v)
                q_v = q + r_fdc * np.outer(e_p, e_p) * float(k_v @ k_v)
                return (0, float(np.trace(solve_discrete_lyapunov(m_v.T, q_v))), m_v)

            scored = [exact(v) for v in visited]
            best_i = min(range(len(scored)), key=lambda i: scored[i][:2])
            k_v, sv = visited[best_i]
            k, k_done, x_closed, section = k_v, k_v, sv.fp.x, sv.wmap
            m_cl = floquet.scaled(central_monodromy(section, x_closed, step), section.scale)
            about = (
                f"the closed-loop orbit of K_c = {_mm_per_deg(k)} mm/deg itself, the "
                f"{'stable one of least cost' if scored[best_i][0] == 0 else 'least unstable'} "
                "of those the refinement reached (the projected gain "
                f"{_mm_per_deg(k_projected)} mm/deg, predicted |λ| = {rho_projected:.3f}, "
                + ("left the loop unstable)" if converged else "was not reached along the gain)")
            )
        elif not visited:
            about += "; the closed loop's orbit was not found along the gain: not refined"
        lifted_max_abs = _rho(m_cl)  # the lifted model's prediction (the law held over pieces)
        near = None
        if not np.array_equal(k, k_done):
            # the prediction about the gain's own orbit: the kernel's closed loop (the law at
            # every RK stage) linearised there, which the lifted model (the law held over each
            # piece) approximates to a few hundredths (docs/stability.md)
            near = along(k_done, k, x_closed, section, "the orbit of the gain before, continued")
            if near is not None:
                mono = central_monodromy(near.wmap, near.fp.x, step)
                if np.all(np.isfinite(mono)):
                    m_cl = floquet.scaled(mono, near.wmap.scale)
                    about += "; the prediction: the kernel's closed loop about the gain's own orbit"
                    k_done, x_closed, section = k, near.fp.x, near.wmap
        values = np.linalg.eigvals(m_cl)
        values = values[np.argsort(-np.abs(values), kind="stable")]
        if float(np.max(np.abs(values))) >= 1.0:
            raise NotStabilisable(
                _no_pitch_gain(
                    design,
                    wmap,
                    fp,
                    a_s,
                    b_s,
                    k_full,
                    held_in,
                    bound,
                    swing,
                    band_deg,
                    float(np.max(np.abs(values))),
                )
            )
        return SimpleNamespace(
            k=k,
            k_done=k_done,
            x=x_closed,
            section=section,
            near=near,
            values=values,
            about=about,
            lifted_max_abs=lifted_max_abs,
            held=held,
            k_projected=k_projected,
            rho_projected=rho_projected,
        )

    flown = settings or Settings()  # the flights' own strip model

    def trimmed(got):
        """Step 5's trim and step 6's demand of a design: (got, shift, l_ref,zp by FDC,
        settings of the trimmed gait, θ_y,ref, the most the band's flights ask of a travel).

        l = l_ref,zp + K_c (θ_y,ref − θ_y) is the same law as (l_ref,zp + K_c (θ_y,ref − θ̄))
        + K_c (θ̄ − θ_y) for any θ̄. On its orbit the law's own swing within the wingbeat moves
        the wingbeat-mean pitch θ̄ off θ_y,ref (by 3–5° on a design whose pitch swings ±7° in a
        wingbeat, issue 27; a proportional law follows a moved reference one for one, so the
        offset stays): the gain is reported with θ_y,ref = θ̄ and l_ref,zp the FDCs'
        wingbeat-mean references on that orbit — the same flights, a law that holds the pitch
        it names."""
        shift = 0.0
        if np.array_equal(got.k, got.k_done):  # the orbit of k itself is at hand
            shift = float(np.mean(orbit_pitch(got.section, got.x)[:-1])) - pitch_ref
        l_zp_mm = 1e3 * wmap.packed.model.fdc[dyn.FDC_ZP] - got.k * shift
        gait = {nm: float(v) for nm, v in zip(names, l_zp_mm, strict=True)}
        law_open = open_settings.open_loop(gait) if shift != 0.0 else open_settings
        ref = pitch_ref + shift
        kc_try = dict(zip(names, (got.k * math.pi / 180.0).tolist(), strict=True))
        asked = band_demand(design, flown, kc_try, gait, math.degrees(ref), band_deg)
        return got, shift, gait, law_open, ref, asked

    # step 6: the flights the law is built for, ±band_deg starts; where they ask an FDC for
    # more than its travel, the bound is scaled down by what they asked (twice at most; a
    # smaller bound that leaves no stabilising gain keeps the larger one's, which asks more)
    scale_bound, asked, backed_off = 1.0, [], None
    chosen = trimmed(within(bound))
    asked.append(chosen[-1])
    for _ in range(BACKOFF):
        if chosen[-1] <= 1.0:
            break
        smaller = scale_bound * BACKOFF_MARGIN / chosen[-1]
        try:
            candidate = trimmed(within(bound * smaller))
        except NotStabilisable:
            backed_off = f"at {smaller:.2f} × the bound no pitch-only gain stabilises"
            break
        asked.append(candidate[-1])
        chosen, scale_bound = candidate, smaller
    got, shift, fdc_ref_mm, open_settings, pitch_ref, _ = chosen  # the trimmed law
    k, k_done, x_closed, section = got.k, got.k_done, got.x, got.section
    values, about, near = got.values, got.about, got.near
    lifted_max_abs, held = got.lifted_max_abs, got.held
    k_projected, rho_projected = got.k_projected, got.rho_projected
    kc = k * math.pi / 180.0  # mm/rad -> mm/deg: u = −k δθ = K_c (θ_ref − θ)

    check_json = None
    if check:
        closed = law(open_settings, k, pitch_ref)
        if near is None or not np.array_equal(k, k_done):
            near = along(k_done, k, x_closed, section, "the orbit of the gain before, continued")
        st = stability(
            design,
            closed,
            symmetric=False,
            aero_model=None,  # closed carries the synthesis's model
            settle_beats=settle_beats,
            search_beats=search_beats,
            step=step,
            workers=workers,
            start=None if near is None else _full_state(design, closed, near.fp.x, workers),
            section=None if near is None else near.wmap,
        )
        check_json = {
            "converged": st.converged,
            "orbit_residual": st.orbit_residual,
            "max_abs_longitudinal": st.max_abs_of("longitudinal"),
            "max_abs_lateral": st.max_abs_of("lateral"),
            "map": st.map,
            "saturation": st.saturation,
        }
    return Synthesis(
        kc_mm_per_deg={nm: float(v) for nm, v in zip(names, kc, strict=True)},
        closed_loop_max_abs=float(np.max(np.abs(values))),
        open_loop_max_abs=_rho(a_s),
        lqr_max_abs=_rho(a_s - b_s @ k_full),
        pitch_ref_deg=math.degrees(pitch_ref),
        fdc_ref_mm=fdc_ref_mm,
        pitch_shift_deg=math.degrees(shift),
        q_pitch=q_pitch,
        r_fdc=r_fdc,
        wall_s=time.perf_counter() - begin,
        full_state_gain=k_full,
        model=model_label(base),
        map="longitudinal",
        closed_loop_multipliers=[[float(v.real), float(v.imag)] for v in values],
        lifted_max_abs=lifted_max_abs,
        held_max_abs=held,
        open_loop_residual=fp.residual,
        linearised_about=about,
        closed_loop_check=check_json,
        pieces=pieces,
        kc_limit_mm_per_deg={
            nm: float(v * math.pi / 180.0) for nm, v in zip(names, bound * scale_bound, strict=True)
        },
        band_flights={
            "starts_deg": [band_deg, -band_deg],
            "fdc_demand": chosen[-1],
            "asked_by_design": asked,
            "bound_scale": scale_bound,
            "backed_off": backed_off,
        },
        pitch_swing_deg=math.degrees(swing),
        projected=None
        if np.array_equal(k, k_projected)
        else {
            "kc_mm_per_deg": {
                nm: float(v * math.pi / 180.0) for nm, v in zip(names, k_projected, strict=True)
            },
            "max_abs": rho_projected,
        },
        dt_s=wmap.packed.dt,
    )


def band_demand(
    design: Design,
    settings: Settings,
    kc_mm_per_deg: dict[str, float],
    fdc_ref_mm: dict[str, float],
    pitch_ref_deg: float,
    band_deg: float = BAND_DEG,
) -> float:
    """The most the pitch law asks of an FDC's travel in the flights it is built for: starts
    from rest at θ_y,ref ± band_deg, :data:`aerobat.disturbance.T_END_S` long, on the
    settings' strip model. For every sample and FDC, |K_c (θ_y,ref − θ_y)| as a share of the
    room from l_ref,zp to the bound it moves towards; the largest (≤ 1: no FDC at its bound)."""
    flown = settings.open_loop(fdc_ref_mm).pitch_law(list(kc_mm_per_deg.values()), pitch_ref_deg)
    runs = disturbed_settings(
        flown.with_overrides(sim={"t_end_s": T_END_S}),
        {"up": (band_deg, 0.0), "down": (-band_deg, 0.0)},
    )
    worst = 0.0
    for traj in simulate_batch(design, list(runs.values())):
        names = traj.fdc_names
        kc = np.array([kc_mm_per_deg[n] for n in names])
        l_zp = np.array([fdc_ref_mm[n] for n in names])
        lo = np.array([design.fdcs[n].min_mm for n in names])
        hi = np.array([design.fdcs[n].max_mm for n in names])
        ask = np.outer(pitch_ref_deg - np.degrees(traj["pitch"]), kc)  # mm, (samples, n_f)
        room = np.where(ask > 0.0, hi - l_zp, l_zp - lo)
        worst = max(worst, float(np.max(np.abs(ask) / np.maximum(room, 1e-12))))
    return worst


def _no_pitch_gain(
    design, wmap, fp, a_s, b_s, k_full, held_in, bound, swing, band_deg, best
) -> str:
    """The one line that says why no pitch-only gain stabilises the orbit, with the evidence:
    the open loop's unstable multipliers and their PBH σ (0: no FDC moves the mode), what the
    full-state LQR reaches, and the bound the FDCs' travel sets on K_c."""
    values, sig = lawdesign.pbh(a_s, b_s)
    unstable = [(v, s_) for v, s_ in zip(values, sig, strict=True) if abs(v) >= 1.0 and v.imag >= 0]
    pbh_text = ", ".join(f"|λ| {abs(v):.3f} (PBH σ {s_:.2g})" for v, s_ in unstable) or "none"
    free = [n for n, h in zip(wmap.packed.fdc_names, held_in, strict=True) if not h]
    limit = ", ".join(
        f"{n} {v * math.pi / 180.0:.3g}"
        for n, v, h in zip(wmap.packed.fdc_names, bound, held_in, strict=True)
        if not h
    )
    lqr_rho = _rho(a_s - b_s @ k_full)
    pitch = math.degrees(fp.x[wmap.names.index("pitch")])
    if all(s_ < 1e-6 for _, s_ in unstable):
        why = "no FDC moves the unstable mode (uncontrollable)"
    elif lqr_rho < 1.0:
        why = (
            f"the mode is controllable (full-state LQR reaches |λ| {lqr_rho:.3f}), but not by "
            "feedback of the pitch alone within the travel: a law that measures more of the "
            "state (the body's velocities), or FDCs with more travel, may"
        )
    else:
        why = f"even full-state feedback reaches only |λ| {lqr_rho:.3f}"
    return (
        f"design {design.name}: no pitch-only K_c stabilises the longitudinal orbit (θ_y "
        f"{pitch:.1f}° at the section, open-loop unstable modes: {pbh_text}); the best gain "
        f"reaches |λ| {best:.3f} with |K_c| ≤ [{limit}] mm/deg by FDC, the bound that keeps the "
        f"law's swing over the wingbeat's ±{math.degrees(swing):.1f}° pitch oscillation and a "
        f"{band_deg:g}° deviation within each free FDC's travel ({', '.join(free)}); {why}. "
        "No gain written."
    )


def _mm_per_deg(k_mm_per_rad: np.ndarray) -> str:
    return "[" + ", ".join(f"{v * math.pi / 180.0:+.4f}" for v in k_mm_per_rad) + "]"


def _full_state(design: Design, settings: Settings, x_sym: np.ndarray, workers) -> np.ndarray:
    """The full map's state of a symmetric map's state."""
    e, _, _ = WingbeatMap(design, settings, workers=workers).symmetry_bases()
    return e @ x_sym


def law(open_settings: Settings, k_mm_per_rad, pitch_ref_rad: float) -> Settings:
    """The pitch law's settings of a gain in mm/rad about θ_y,ref in rad (the synthesis's
    units)."""
    kc = tuple(float(v) * math.pi / 180.0 for v in k_mm_per_rad)
    return open_settings.pitch_law(kc, math.degrees(pitch_ref_rad))
