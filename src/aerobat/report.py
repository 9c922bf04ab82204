"""``report.md``: the markdown report of a pipeline summary (:func:`aerobat.pipeline.run_pipeline`).

The header says which design and which reference; the reference column (the published
numbers beside ours) and the section on the reference gait appear only for a design with a
reference (:class:`aerobat.design.schema.Reference`). The last table lists every stage, the
stages it reads, its key and whether it was computed or reused. Numbers come from the summary
only, read through its table of keys (:class:`aerobat.summary.SummaryView`: a key the table
does not list is an error, not a blank); nothing here computes (the metrics live in
:mod:`aerobat.metrics`). A stage that was skipped is reported with its reason, one that failed
with its message (:func:`aerobat.summary.outcome_of`).
"""

from __future__ import annotations

import cmath
import math
from collections.abc import Callable

from aerobat.metrics import (
    CRITERIA,
    SETTLE_BAND_DEG,
    closed_loop_verdict,
    open_loop_verdict,
    relative_wind_m_s,
)
from aerobat.outcome import Outcome, Status
from aerobat.summary import outcome_of, summary_view


def _drift_text(so: dict, dr: dict) -> str:
    """The open-loop multipliers against the 4-s flight's own (``drift_per_wingbeat``)."""
    if not outcome_of(so).is_ok:
        return "Open loop: no periodic orbit to linearise about."
    lam = complex(*so["multipliers"][0])
    period = 2 * math.pi / abs(cmath.phase(lam)) if abs(lam.imag) > 1e-12 else None
    text = (
        f"Open loop, the dominant multiplier is λ = {lam.real:.4f} ± {abs(lam.imag):.4f}i "
        f"(|λ| = {abs(lam):.4f}"
        + (f", a period of {period:.1f} wingbeats" if period else "")
        + f"; mode: {so['modes'][0]}); the mode with most pitch has |λ| = "
        f"{so['pitch_mode']['abs']:.4f}. "
    )
    if "fitted_abs" not in dr:
        return text + "The 4-s flight is too short to fit its own multiplier."
    fp = dr.get("fitted_period_beats")
    return text + (
        "The 4-s flight's pitch deviations from the orbit, once per wingbeat, fit "
        f"λ = {dr['fitted_multiplier'][0]:.4f} ± {dr['fitted_multiplier'][1]:.4f}i "
        f"(|λ| = {dr['fitted_abs']:.4f}"
        + (f", a period of {fp:.1f} wingbeats" if fp else "")
        + "): over 10 wingbeats the envelope grows by "
        f"{dr['fitted_abs'] ** 10:.3f} in flight against {abs(lam) ** 10:.3f} predicted."
    )


def _st(result: dict, text: Callable[[dict], str]) -> str:
    """A stability result's table cell: ``text(result)``, or "—" when it did not end ok."""
    return text(result) if outcome_of(result).is_ok else "—"


def _fmt(v, digits=2) -> str:
    if v is None:
        return "—"
    if isinstance(v, list | tuple):
        return "[" + ", ".join(f"{x:.{digits}f}" for x in v) + "]"
    return f"{v:.{digits}f}"


def _yes(ok: bool) -> str:
    return "yes" if ok else "**no**"


def _by_fdc(values: dict | None, fdcs: list[str]) -> list | None:
    return None if values is None else [values[n] for n in fdcs]


def _step(dt_s: float | None) -> str:
    return "automatic (the design's rods)" if dt_s is None else f"{dt_s:g} s"


def _header(s: dict) -> list[str]:
    s = summary_view(s)
    b = s["budgets"]
    ref = s["reference"]
    gait = (
        f"{b['gait']} rollouts of {b['gait_t_end_s']:g} s with eq. 21's weights w1 = "
        f"{b['gait_weights']['w1']:g}, w2 = {b['gait_weights']['w2']:g}"
        + (", started at the reference gait" if b["start_at_seed"] and ref else "")
        if b["gait"]
        else f"none, {s['gait'].get('source', 'no search')}"
    )
    which = (
        f"reference: {ref['source']} — its numbers in the column *reference*"
        if ref
        else "no reference (the design carries no published result: the report has no "
        "reference column and flies no reference gait)"
    )
    return [
        f"# MIMIC pipeline: {s['design']}",
        "",
        f"Design `{s['design']}` (`{s['design_given']}`, {len(s['fdcs'])} FDCs: "
        f"{', '.join(s['fdcs'])}; digest {s['design_sha256'][:12]}); {which}.",
        "",
        f"Seed {s['seed']}; budgets: gait {gait}; pitch {b['pitch']} rollouts of "
        f"{b['pitch_t_end_s']:g} s, |K_c| ≤ {b['kc_bound_mm_per_deg']:g} mm/deg"
        + (", started at the reference's K_c" if b["start_at_seed"] and ref else "")
        + f"; RK4 step {_step(s['settings']['dt_s'])}. The masses and planform placement the seed "
        "leaves open are calibrated to trim mimic (docs/designs.md); nothing in the model is "
        "tuned to print a reference's numbers. Pitch is positive nose-down.",
        "",
    ]


def _main_table(s: dict) -> list[str]:
    s = summary_view(s)
    g = s["gait"]["parameters"]
    fdcs = s["fdcs"]
    l_ref = [g[n] for n in fdcs]
    o = s["open_loop_4s"]
    cm, sy = s["closed_loop"]["cmaes"], s["closed_loop"]["synth"]
    c10 = cm["flight_10s"]
    ref = s["reference"]
    rows = [
        (
            f"l_ref (mm; {', '.join(fdcs)})",
            _fmt(_by_fdc(ref["fdc_ref_mm"], fdcs), 1) if ref else None,
            _fmt(l_ref, 2),
        ),
        (
            "initial pitch θ_y (deg, nose-down)",
            f"{ref['pitch_deg']:g}" if ref else None,
            _fmt(g["pitch_deg"], 1),
        ),
        (
            "mean velocity, last 10 wingbeats, open loop (m/s)",
            _fmt(ref["mean_velocity_m_s"]) if ref else None,
            _fmt(o["mean_velocity_last_10_beats_m_s"]),
        ),
        (
            "open-loop pitch drift over 4 s (deg)",
            "slowly drifting" if ref else None,
            _fmt(o["pitch_drift_deg"], 1),
        ),
        (
            "K_c (mm/deg), CMA-ES",
            _fmt(_by_fdc(ref["kc_mm_per_deg"], fdcs), 3) if ref else None,
            _fmt(cm["k_c_mm_per_deg"], 3),
        ),
        ("K_c (mm/deg), synthesis", "—" if ref else None, _fmt(sy["k_c_mm_per_deg"], 3)),
        (
            "closed-loop settling time, 10 s (s)",
            (f"≈ {ref['settling_s']:g}" if ref["settling_s"] else "—") if ref else None,
            _fmt(c10.get("settling_s"), 2),
        ),
        (
            "closed-loop pitch error from 2 s (deg rms, wingbeat mean)",
            f"near 0 (pitch ≈ {ref['pitch_deg']:g}°)" if ref else None,
            _fmt(c10.get("pitch_rms_after_2s_deg"), 2),
        ),
    ]
    if ref:
        return [
            "| quantity | reference | ours |",
            "|---|---|---|",
            *[f"| {a} | {b} | {c} |" for a, b, c in rows],
            "",
        ]
    return ["| quantity | ours |", "|---|---|", *[f"| {a} | {c} |" for a, _, c in rows], ""]


def _reference_section(s: dict) -> list[str]:
    s = summary_view(s)
    """The reference gait on the calibrated robot: its flight and trims."""
    ref = s["reference"]
    sf = s["reference_gait_open_loop_4s"]
    sv = open_loop_verdict(sf)
    tr, trw = s["trim_reference_gait"], s["trim_reference_gait_reference_wind"]
    lines = [
        "## The reference gait on the calibrated robot",
        "",
        f"Open loop, 4 s from θ_y = {ref['pitch_deg']:g}° (for mimic the calibration's flight, "
        "tools/calibrate_trim.py): pitch "
        f"{sf['pitch_start_deg']:.1f}° → {sf['pitch_end_deg']:.1f}° (wingbeat mean), largest "
        f"excursion {sf['max_pitch_excursion_deg']:.1f}°, mean velocity over the last 10 "
        f"wingbeats {_fmt(sf['mean_velocity_last_10_beats_m_s'])} m/s (reference "
        f"{_fmt(ref['mean_velocity_m_s'])}), periodic to "
        f"{_fmt(sf.get('periodicity_m_s'), 3)} m/s. "
        f"No tumble: {_yes(sv['no tumble'])}; bounded descent: {_yes(sv['bounded descent'])}; "
        f"periodic: {_yes(sv['periodic'])}.",
        "",
    ]
    trim_ref = ""
    if trw is not None:
        wind = relative_wind_m_s(s["settings"]["wind_m_s"], ref["mean_velocity_m_s"])
        trim_ref = (
            f"; in the reference's own steady relative wind {_fmt(list(wind))} m/s (the wind "
            "minus its mean velocity) the trim pitch is "
            + (
                f"{trw['trim_pitch_deg']:.1f}°"
                if trw["trim_pitch_deg"] is not None
                else f"not found in [{trw['pitch_range_deg'][0]:g}°, "
                f"{trw['pitch_range_deg'][1]:g}°]"
            )
        )
    lines += [
        "**Trim** (load cell: clamped, wingbeat-mean moments about the CoM, `aerobat trim`; "
        f"fig_trim.png) at the reference gait in that flight's relative wind "
        f"{_fmt(tr['wind_m_s'])} m/s{trim_ref}.",
        "",
        "| quantity | value |",
        "|---|---|",
        f"| trim pitch θ* (deg, nose-down) | {_fmt(tr['trim_pitch_deg'], 2)} |",
        f"| stiffness dM/dθ (N·m/deg, negative restores) | {_fmt(tr['dM_dpitch_Nm_per_deg'], 6)} |",
        f"| lift / weight at θ* (N) | {_fmt(tr['lift_N'], 4)} / {tr['weight_N']:.4f} |",
        f"| thrust at θ* (N) | {_fmt(tr['thrust_N'], 4)} |",
    ]
    for name, a in tr["dM_dfdc_Nm_per_mm"].items():
        lo, hi = tr["trim_at_fdc_bounds_deg"].get(name, [None, None])
        lines.append(
            f"| FDC {name}: authority dM/dl (N·m/mm); trim at its min … max (deg) | "
            f"{a:.3e}; {_fmt(lo, 1)} … {_fmt(hi, 1)} |"
        )
    return [*lines, ""]


def _settings_line(s: dict) -> str:
    s = summary_view(s)
    st = s["settings"]
    return (
        "Calibrated values (tools/calibrate_trim.py, docs/designs.md): "
        f"body {1e3 * st['body_mass_kg']:.2f} g, "
        f"humerus {1e3 * st['humerus_mass_kg']:.2f} g, radius {1e3 * st['radius_mass_kg']:.2f} g, "
        f"planform {st['planform']}, body inertia {st['body_inertia_kgm2']} kg·m²."
    )


def _flights(s: dict) -> list[str]:
    s = summary_view(s)
    o = s["open_loop_4s"]
    weight = s["weight_N"]
    ov = open_loop_verdict(o)
    lines = [
        "## What the flights show",
        "",
        f"- **Open loop, 4 s** ({_outcome_text(outcome_of(o))}): "
        f"pitch from {o['pitch_start_deg']:.1f}° to "
        f"{o['pitch_end_deg']:.1f}° (wingbeat mean), largest excursion "
        f"{o['max_pitch_excursion_deg']:.1f}°; mean velocity over the last 10 wingbeats "
        f"{_fmt(o['mean_velocity_last_10_beats_m_s'])} m/s, the 10 before "
        f"{_fmt(o['mean_velocity_10_beats_before_m_s'])} m/s; mean lift {o['mean_lift_N']:.3f} N "
        f"(weight {weight:.3f} N), thrust {o['mean_thrust_N']:.3f} N.",
        f"  No tumble (|θ − θ_y| ≤ {CRITERIA['tumble_deg']:g}°): {_yes(ov['no tumble'])}; bounded "
        f"descent (v_z ≥ {CRITERIA['descent_m_s']:g} m/s): {_yes(ov['bounded descent'])}; "
        f"periodic (within {CRITERIA['periodic_m_s']:g} m/s): {_yes(ov['periodic'])}.",
    ]
    for label, tag in (("CMA-ES", "cmaes"), ("synthesis", "synth")):
        f10 = s["closed_loop"][tag]["flight_10s"]
        flown = outcome_of(f10)
        if flown.status is Status.SKIPPED:
            lines.append(f"- **Closed loop, 10 s, K_c by {label}**: not flown ({flown.reason})")
            continue
        cv = closed_loop_verdict(f10)
        lines.append(
            f"- **Closed loop, 10 s, K_c by {label}** ({_outcome_text(flown)}): settles within "
            f"±{SETTLE_BAND_DEG:g}° of θ_y,ref = "
            f"{s['closed_loop'][tag].get('pitch_ref_deg', s['pitch_ref_deg']):.1f}° "
            + (
                f"after {f10['settling_s']:.2f} s"
                if f10.get("settling_s") is not None
                else "— never"
            )
            + f"; error from 2 s {_fmt(f10.get('pitch_rms_after_2s_deg'), 2)}° rms of the "
            f"wingbeat mean ({_fmt(f10.get('pitch_rms_after_2s_raw_deg'), 2)}° of the raw pitch, "
            "which adds the body's oscillation at the flapping frequency), "
            f"from 3 s at most "
            f"{_fmt(f10.get('pitch_max_after_3s_deg'), 2)}° (wingbeat mean). "
            f"Within 3° rms from 2 s: {_yes(cv['within 3° rms from 2 s'])}; within 5° from 3 s: "
            f"{_yes(cv['within 5° from 3 s'])}."
        )
    return [*lines, ""]


def _saturation_cell(r: dict) -> str:
    sat = r.get("saturation")
    return "—" if sat is None else f"{100 * sat['fraction']:.0f} %"


def _outcome_text(outcome: Outcome) -> str:
    """ "ok", "skipped: why" or "failed: message"."""
    return outcome.status.value + (f": {outcome.reason}" if outcome.reason else "")


def _not_computed(outcomes: dict[str, Outcome]) -> list[str]:
    """One line per distinct reason of the stages that did not end ok: "Not computed (a, b):
    why." for those skipped, "Failed (a, b): message." for those that failed."""
    why: dict[tuple[Status, str], list[str]] = {}
    for label, outcome in outcomes.items():
        if not outcome.is_ok:
            why.setdefault((outcome.status, outcome.reason), []).append(label)
    head = {Status.SKIPPED: "Not computed", Status.FAILED: "Failed"}
    return [
        f"{head[status]} ({', '.join(labels)}): {reason}."
        for (status, reason), labels in why.items()
    ]


def _stability(s: dict) -> list[str]:
    s = summary_view(s)
    cm, sy = s["closed_loop"]["cmaes"], s["closed_loop"]["synth"]
    so = s["stability_open"]
    stabs = (so, cm["stability"], sy["stability"])

    def wall(x):
        return f"{x['wall_s']:.1f}" if "wall_s" in x else "—"

    return [
        "## Stability of the wingbeat (Floquet multipliers)",
        "",
        "Longitudinal (symmetric) wingbeat map, periodic orbit by Levenberg–Marquardt "
        "shooting from the flight (docs/stability.md; fig_multipliers.png).",
        "",
        "| | open loop | K_c by CMA-ES | K_c by synthesis |",
        "|---|---|---|---|",
        "| strip model | "
        + " | ".join(_st(x, lambda r: r.get("model", "seed")) for x in stabs)
        + " |",
        "| orbit residual (scaled) | "
        + " | ".join(_st(x, lambda r: f"{r['orbit_residual']:.1e}") for x in stabs)
        + " |",
        "| orbit converged (to 1e-8) | "
        + " | ".join(_st(x, lambda r: "yes" if r["converged"] else "no") for x in stabs)
        + " |",
        "| method; first guess (docs/stability.md) | "
        + " | ".join(
            _st(x, lambda r: f"{r.get('method') or '—'}; {r.get('first_guess') or '—'}")
            for x in stabs
        )
        + " |",
        "| l_ref at an FDC bound (share of the orbit) | "
        + " | ".join(_st(x, _saturation_cell) for x in stabs)
        + " |",
        "| max abs(λ) | "
        + " | ".join(_st(x, lambda r: f"{r['max_abs']:.4f}") for x in stabs)
        + " |",
        "| pitch mode λ | "
        + " | ".join(
            _st(x, lambda r: "{:+.4f} {:+.4f}i".format(*r["pitch_mode"]["multiplier"]))
            for x in stabs
        )
        + " |",
        "| wall time (s) | " + " | ".join(wall(x) for x in stabs) + " |",
        "",
        *_not_computed(
            {
                label: outcome_of(x)
                for label, x in zip(
                    ("open loop", "K_c by CMA-ES", "K_c by synthesis"), stabs, strict=True
                )
            }
        ),
        "",
        _drift_text(so, s["drift"] or {}),
        "",
    ]


def _gains(s: dict) -> list[str]:
    s = summary_view(s)
    cm, sy = s["closed_loop"]["cmaes"], s["closed_loop"]["synth"]
    synth = s["synthesis"]
    not_ok = _not_computed({"Synthesis": outcome_of(synth), "CMA-ES": outcome_of(s["pitch"])})

    def flight(c, key):
        return _fmt(c["flight_10s"].get(key))

    return [
        "## K_c: synthesis against CMA-ES",
        "",
        "| | CMA-ES (`optimize pitch`) | synthesis (`synthesize kc`) |",
        "|---|---|---|",
        f"| K_c (mm/deg) | {_fmt(cm['k_c_mm_per_deg'], 3)} | {_fmt(sy['k_c_mm_per_deg'], 3)} |",
        "| closed-loop max abs(λ) (kernel) | "
        + " | ".join(_st(x["stability"], lambda r: f"{r['max_abs']:.4f}") for x in (cm, sy))
        + " |",
        f"| 10-s settling (s) | {flight(cm, 'settling_s')} | {flight(sy, 'settling_s')} |",
        "| pitch error from 2 s (deg rms) | "
        f"{flight(cm, 'pitch_rms_after_2s_deg')} | {flight(sy, 'pitch_rms_after_2s_deg')} |",
        f"| wall time (s) | {s['pitch'].get('wall_time_s', 0.0):.1f} | "
        + (f"{synth['wall_s']:.1f}" if "wall_s" in synth else "—")
        + " |",
        *(_held_note(s.get("held_fdcs") or [])),
        *(["", *not_ok] if not_ok else []),
        "",
    ]


def _disturbance(s: dict) -> list[str]:
    """Every gain flown from the disturbed starts: the return of the wingbeat-mean pitch."""
    s = summary_view(s)
    dist = s.get("disturbance") or {}
    rows = [x for x in dist.values() if x is not None]
    if not rows:
        return []
    done = [x for x in rows if outcome_of(x).is_ok]
    starts = list(done[0]["starts"]) if done else []
    ref = done[0] if done else {}
    lines = [
        "## Return from disturbed starts",
        "",
        "Every gain flown "
        + (f"{ref['t_end_s']:g} s " if done else "")
        + "from θ_y,ref plus each start's pitch offset and initial pitch rate (at rest "
        "otherwise; `aerobat.disturbance`): the time after which the wingbeat-mean pitch stays "
        f"within {ref.get('within_deg', 2.0):g}° of θ_y,ref (— : never), its largest error from "
        f"{ref.get('from_s', 3.0):g} s, and the share of the flight with l_ref at an FDC bound. "
        "The seed's eq. 23 scores one start at the reference; the robust cost (`optimize "
        "pitch --robust`) averages it over that start and these.",
        "",
        "| gain | K_c (mm/deg) | θ_y,ref (deg) | "
        + " | ".join(f"{n}: within (s); error from 3 s (deg); saturation" for n in starts)
        + " |",
        "|---|---|---|" + "---|" * len(starts),
    ]

    def cell(m: dict) -> str:
        if not m["ok"]:
            return f"failed ({m['reason']})"
        err = m["error_from_s_deg"]
        return f"{_fmt(m['time_to_within_s'], 2)}; {_fmt(err, 2)}; {100 * m['saturation']:.0f} %"

    for x in rows:
        flown = outcome_of(x)
        if not flown.is_ok:
            blank = " — |" * len(starts)
            why = (
                f"not flown: {flown.reason}"
                if flown.status is Status.SKIPPED
                else (f"failed: {flown.reason}")
            )
            lines.append(f"| {x.get('label') or '—'} | {why} | — |{blank}")
            continue
        lines.append(
            f"| {x['label']} | {_fmt(x['k_c_mm_per_deg'], 3)} | {x['pitch_ref_deg']:.1f} | "
            + " | ".join(cell(x["flights"][n]) for n in starts)
            + " |"
        )
    return [*lines, ""]


ATTITUDE_TITLE = "## Full attitude from the FDCs (beyond the seed)"


def _max_abs(pairs) -> float | None:
    return None if not pairs else max(abs(complex(*v)) for v in pairs)


def _attitude(s: dict) -> list[str]:
    """The attitude law (issue 21, docs/attitude.md): its synthesis's predicted against the
    kernel's computed multipliers, the controllability number, the gain, the crosswind and gust
    flights and their figure; or why it was not computed, or how it failed."""
    s = summary_view(s)
    at = s.get("attitude")
    if at is None:
        return []
    lines = [
        ATTITUDE_TITLE,
        "",
        "The seed holds pitch only, the same FDC references on both wings. The attitude law "
        "gives each wing its own references, l_ref,w = l_ref,zp + K_w (e_ref − e) with e = "
        "[roll, pitch, roll rate, pitch rate, yaw rate, heading] (what an IMU and a "
        "magnetometer give), designed by LQR on the full wingbeat map in still air and "
        "projected onto the states it measures: pitch (the synthesised K_c), roll and yaw rate "
        "(the heading with `--heading`) (`aerobat synthesize attitude`; the law, the "
        "synthesis and what the FDCs cannot do: docs/attitude.md).",
        "",
    ]
    done = outcome_of(at)
    if done.status is Status.SKIPPED:
        return [*lines, f"Not computed: {done.reason}.", ""]
    if done.status is Status.FAILED:
        return [*lines, f"Failed: {done.reason}.", ""]
    from aerobat.attitude import flights_table, gust_table

    syn = at["synthesis"]
    chk = syn.get("closed_loop_check") or {}
    agree = syn.get("agreement") or {}
    lat_open = syn["open_loop_lateral"][0] if syn["open_loop_lateral"] else None
    long_open = syn["open_loop_longitudinal"][0]["abs"] if syn["open_loop_longitudinal"] else None
    ctl = syn["controllability"]
    unctl = syn.get("uncontrollable") or []
    st = at["start"]
    gust = at["gust"]
    crit = at["criteria"]
    lines += [
        f"Designed about {at['gait']}: l_ref {_fmt(list(at['fdc_ref_mm'].values()), 2)} mm "
        f"({', '.join(at['fdc_ref_mm'])}); θ_y,ref = {syn['pitch_ref_deg']:.2f}° (the orbit's); "
        f"{syn['model']} strip model for the analysis, the seed's for the flights. Gain file: "
        f"`{at['gain_file']}` (`aerobat simulate --controller attitude --gains "
        f"{at['gain_file']}`).",
        "",
        "| wingbeat map, max abs(λ) | lateral | longitudinal |",
        "|---|---|---|",
        f"| open loop | {_fmt(lat_open and lat_open['abs'], 4)} "
        f"({lat_open['mode'] if lat_open else '—'}) | {_fmt(long_open, 4)} |",
        f"| pitch law alone (K_c of synthesize kc) | {_fmt(syn['pitch_law_lateral_max_abs'], 4)} "
        "| — |",
        "| predicted with the gain (linearised map) | "
        f"{_fmt(_max_abs(syn['predicted_lateral']), 4)} "
        f"| {_fmt(_max_abs(syn['predicted_longitudinal']), 4)} |",
        f"| computed: the kernel's closed loop | {_fmt(chk.get('max_abs_lateral'), 4)} "
        f"| {_fmt(chk.get('max_abs_longitudinal'), 4)} |",
        "| abs(predicted − computed) | "
        + " | ".join(
            "—" if agree.get(k) is None else f"{agree[k]:.1e}" for k in ("lateral", "longitudinal")
        )
        + " |",
        "",
        "The prediction is the lifted linearisation of the map with the chosen gain in the "
        "kernel's loop, the computation the stability of the closed-loop orbit shot again "
        "checks; the model with the references held over each piece mispredicts a law on the "
        "body rates, which is why the synthesis refines (docs/attitude.md, \"The hold model's "
        'error").',
        "",
        "Controllability from the per-wing references (PBH test of the per-wingbeat lateral "
        "model, σ_min([λI − A, B]) in scaled states per mm; 0: no input moves the mode): the "
        "smallest σ over the unstable lateral modes is "
        f"**{_fmt(ctl['lateral_min_pbh_sigma_unstable'], 4)}**; uncontrollable modes with "
        "abs(λ) ≥ 1: "
        + (
            ", ".join(f"{u['multiplier'][0]:+.3f} {u['multiplier'][1]:+.3f}i" for u in unctl)
            if unctl
            else "none"
        )
        + ". The heading is not held (the law measures the yaw rate).",
        "",
        "| input | " + " | ".join(syn["states"]) + " |",
        "|---|" + "---|" * len(syn["states"]),
        *[
            f"| {name} | " + " | ".join(f"{v:+.4f}" for v in row) + " |"
            for name, row in zip(syn["inputs"], syn["gain_mm"], strict=True)
        ],
        "",
        "(mm/deg for roll and pitch, mm/(deg/s) for the rates.)",
        "",
        f"Flights, {at['t_end_s']:g} s each, in the true wind {_fmt(at['wind_m_s'], 1)} m/s from "
        f"{st['roll_deg']:g}° of roll, {st['yaw_rate_rad_s']:g} rad/s of yaw rate and θ_y = "
        f"{st['pitch_deg']:.2f}°, at rest over the ground; the gust: "
        f"{_fmt(gust['added_wind_m_s'], 1)} m/s more wind for {gust['duration_s']:g} s at "
        f"t = {gust['t_s']:g} s. Held: roll and pitch (wingbeat means) within "
        f"{crit['angle_tol_deg']:g}° of their references from {crit['hold_from_s']:g} s, yaw rate "
        f"within {crit['yaw_rate_tol_rad_s']:g} rad/s from {crit['yaw_from_s']:g} s "
        f"({at['figure']}; trajectories "
        + ", ".join(f"`{f['file']}`" for f in at["flights"].values())
        + ").",
        "",
        flights_table(at["flights"]),
        "",
    ]
    gusts = gust_table(at["flights"])
    if len(gusts.splitlines()) > 2:
        lines += ["The gust's recovery (from its onset):", "", gusts, ""]
    return [*lines, f"![attitude flights]({at['figure']})", ""]


def _held_note(held: list[str]) -> list[str]:
    """The FDCs the closed loop holds at l_ref (they shape the massed humerus or radius)."""
    if not held:
        return []
    return [
        "",
        f"Held at l_ref, K_c = 0: {', '.join(held)} (they shape the massed humerus or radius, "
        'a rigid body in the model; docs/model.md, "Held FDCs"); both gains act through the '
        "other FDCs.",
    ]


def _stages(s: dict) -> list[str]:
    s = summary_view(s)
    return [
        "## Stages",
        "",
        "Each stage's key hashes the design, the settings, the budgets and seed it uses and the "
        "keys of the stages it reads; `--resume` reuses a stage whose key matches "
        "(`<stage>.json` holds its key and result).",
        "",
        "| stage | reads | key | this run | wall time (s) | outcome |",
        "|---|---|---|---|---|---|",
        *[
            f"| {x['label']} (`{x['stage']}`) | {', '.join(x['reads']) or '—'} | "
            f"{x['key'][:12]} | {x['status']} | {x['wall_s']:.1f} | "
            f"{outcome_of(x).status.value} |"
            for x in s["stages"]
        ],
        "",
        *_not_computed({x["label"]: outcome_of(x) for x in s["stages"]}),
        "",
        "Figures: `fig2c_wingbeat.png`, `fig2d_sensitivity.png`, `fig4_open_loop.png`, "
        "`fig5_closed_loop.png` (K_c by CMA-ES), `fig5_closed_loop_synthesis.png`, "
        "`fig_trim.png`, `fig_multipliers.png`, `fig_attitude.png` (full run only); trajectories "
        "`*.h5`; the attitude law's gain `attitude_gain.json`; optimiser folders `gait/`, "
        "`pitch/`, `pitch_robust/`; every stage's numbers in `<stage>.json` and `summary.json`; "
        "the files made in `manifest.json`.",
        "",
    ]


def render_report(s: dict) -> str:
    """The markdown report of a pipeline summary (:func:`aerobat.pipeline.run_pipeline`).

    Raises
    ------
    aerobat.summary.SummaryKeyError
        When it reads a key that :data:`aerobat.summary.SUMMARY` does not list (a bug).
    """
    s = summary_view(s)
    lines = [*_header(s), *_main_table(s)]
    if s["reference"]:
        lines += _reference_section(s)
    lines += [_settings_line(s), "", *_flights(s), *_stability(s), *_gains(s)]
    lines += [*_disturbance(s), *_attitude(s), *_stages(s)]
    return "\n".join(lines)
