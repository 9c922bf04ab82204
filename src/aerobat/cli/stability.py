"""``aerobat stability`` and ``aerobat synthesize kc``: Floquet multipliers of the wingbeat and
the pitch stabiliser designed on the linearised wingbeat map."""

from __future__ import annotations

import math
import shlex
from pathlib import Path
from typing import Annotated

import typer
from rich.table import Table

from aerobat.cli.common import (
    DEFAULTS,
    BadInput,
    ConfigOpt,
    DesignOpt,
    FdcOpt,
    bad_input_exits,
    console,
    defaults_of,
    floats,
    name_flags,
    note,
    parse_fdc,
    print_json,
    shown,
    wing,
)
from aerobat.limits import MAX_LQR_WEIGHT, MIN_LQR_WEIGHT
from aerobat.pitchlaw import synthesize_kc
from aerobat.wingbeat import ANALYSIS_MODEL, NEWTON_TOL, SEARCH_BEATS, SETTLE_BEATS

KC = defaults_of(synthesize_kc)  # synthesize kc's defaults: the library's

app = typer.Typer(
    help="Design controllers from the linearised wingbeat map.",
    no_args_is_help=True,
    rich_markup_mode="markdown",
)

PITCH_LIMIT_DEG = 89.0  # a pitch reference beyond it is past the ZYX pitch's ±90° range

WindOpt = Annotated[
    str | None,
    typer.Option(
        "--wind-ms", metavar="X,Y,Z", help=f"True wind in W, m/s [{shown(DEFAULTS.aero.wind_m_s)}]."
    ),
]
PitchOpt = Annotated[
    float | None,
    typer.Option(
        "--pitch-deg",
        metavar="DEG",
        help="Initial pitch of the settling run (the orbit's first guess), nose-down "
        f"[{shown(DEFAULTS.sim.pitch_deg)}].",
    ),
]
AeroModelOpt = Annotated[
    str,
    typer.Option(
        "--aero-model",
        metavar="smooth|seed",
        help="Strip model of every number: the smooth one, whose wingbeat map can be "
        "differentiated (flights fly the seed's unless a config says otherwise), or the "
        "seed's (its orbit continued from the smooth one's; docs/stability.md).",
    ),
]
WidthOpt = Annotated[
    float | None,
    typer.Option(
        "--smooth-width-m-s",
        metavar="W",
        help="Width of the smooth model's switches, m/s "
        f"[{shown(DEFAULTS.aero.smooth_width_m_s)}]; the orbit search uses it.",
    ),
]
SettleOpt = Annotated[
    int, typer.Option("--settle-beats", min=1, metavar="N", help="Wingbeats before shooting.")
]
SearchOpt = Annotated[
    int,
    typer.Option(
        "--search-beats",
        min=0,
        metavar="N",
        help="Wingbeats more of the flight to search it for the orbit, if the settled state "
        "has none nearby.",
    ),
]
PlotOpt = Annotated[
    Path | None,
    typer.Option(
        "--plot",
        metavar="FILE.png",
        help="Multipliers on the unit circle and the pitch mode's eigenvector.",
        show_default=False,
    ),
]


def finite(value: float | None, flag: str, what: str) -> None:
    """A float option must be finite: ``--q-pitch inf`` is named, with the way out."""
    if value is not None and not math.isfinite(value):
        raise BadInput(f"{flag} {value}: not finite; give {what}")


def weight(value: float, flag: str, unit: str) -> None:
    """An LQR weight: finite, within aerobat.limits' MIN_LQR_WEIGHT…MAX_LQR_WEIGHT."""
    what = f"a weight from {MIN_LQR_WEIGHT:g} to {MAX_LQR_WEIGHT:g} ({unit})"
    finite(value, flag, what)
    if not MIN_LQR_WEIGHT <= value <= MAX_LQR_WEIGHT:
        raise BadInput(f"{flag} {value:g}: give {what}")


def check_pitch_ref(value: float | None, flag: str = "--pitch-ref-deg") -> None:
    finite(value, flag, "a pitch in degrees, nose-down")
    if value is not None and abs(value) > PITCH_LIMIT_DEG:
        raise BadInput(
            f"{flag} {value:g}: outside ±{PITCH_LIMIT_DEG:g}° (the pitch θ_y is a ZYX angle "
            "within ±90°); give a reference between them"
        )


def _settings(config, fdc, wind_ms, pitch_deg, control: dict, aero_model, width):
    from aerobat.design.settings import load_settings

    if aero_model not in (None, "seed", "smooth"):
        raise BadInput(f"--aero-model {aero_model!r}: use 'seed' or 'smooth'")
    finite(width, "--smooth-width-m-s", "a width in m/s")
    if width is not None and not 0.0 < width <= 1.0:
        raise BadInput(f"--smooth-width-m-s {width:g}: give a width above 0 and at most 1 m/s")
    finite(pitch_deg, "--pitch-deg", "a pitch in degrees, nose-down")
    settings = load_settings(config)
    fdc_mm = parse_fdc(fdc)
    if fdc_mm:
        control["fdc_ref_mm"] = {**settings.control.fdc_ref_mm, **fdc_mm}
    try:
        return settings.with_overrides(
            sim={"pitch_deg": pitch_deg},
            aero={
                "wind_m_s": floats(wind_ms, 3, "--wind-ms", "m/s"),
                "model": aero_model,
                "smooth_width_m_s": width,
            },
            control=control,
        )
    except ValueError as err:  # DesignError: name the flag, not only the settings key
        raise BadInput(name_flags(str(err))) from None


def _kind(k: str | None) -> str:
    return {"longitudinal": "long.", "lateral": "lat."}.get(k, "—")


def stability_cmd(
    design: DesignOpt,
    config: ConfigOpt = None,
    controller: Annotated[
        str | None,
        typer.Option(
            "--controller", metavar="open|pitch", help="Open loop or the pitch stabiliser."
        ),
    ] = None,
    fdc: FdcOpt = None,
    kc: Annotated[
        str | None,
        typer.Option("--kc-mm-per-deg", metavar="a,b,c,d", help="K_c (needs --controller pitch)."),
    ] = None,
    pitch_ref_deg: Annotated[
        float | None,
        typer.Option(
            "--pitch-ref-deg",
            metavar="DEG",
            help=f"θ_y,ref, nose-down [{shown(DEFAULTS.control.pitch_ref_deg)}].",
        ),
    ] = None,
    wind_ms: WindOpt = None,
    pitch_deg: PitchOpt = None,
    symmetric: Annotated[
        bool,
        typer.Option("--symmetric", help="Longitudinal (mirror-symmetric) motions only."),
    ] = False,
    aero_model: AeroModelOpt = ANALYSIS_MODEL,
    width: WidthOpt = None,
    settle_beats: SettleOpt = SETTLE_BEATS,
    search_beats: SearchOpt = SEARCH_BEATS,
    plot: PlotOpt = None,
    force: Annotated[
        bool, typer.Option("--force", help="Overwrite an existing --plot file.")
    ] = False,
    as_json: Annotated[bool, typer.Option("--json", help="Print JSON instead of a table.")] = False,
) -> None:
    """Floquet multipliers of the wingbeat: the periodic orbit by Levenberg–Marquardt shooting
    on the wingbeat map (one crank revolution of the kernel) from the settled flight, or from
    what the flight does next; the monodromy by central differences (batches of rollouts on
    all cores); its eigenvalues labelled by their dominant states and, on the full map, as
    longitudinal or lateral modes (docs/stability.md).

    JSON keys (aerobat.stability.RESULTS): design, controller, model, map, converged,
    orbit_residual, tolerance, method, status, first_guess, period_beats, multipliers ([re, im],
    largest |λ| first), max_abs, max_abs_longitudinal, max_abs_lateral, modes, mode_kinds,
    orbit, flight, search, saturation, state_names, pitch_mode, evaluations, dt_s (the RK4
    step, s), wall_s.
    """
    from aerobat.plots.common import FigureFormatError, check_figure_path
    from aerobat.stability import stability

    with bad_input_exits(FigureFormatError):
        if controller not in (None, "open", "pitch"):
            raise BadInput(f"--controller {controller!r}: use 'open' or 'pitch'")
        check_pitch_ref(pitch_ref_deg)
        wl, _ = wing(design, fdc)
        d = wl.design
        if kc is not None and controller != "pitch":
            raise BadInput(
                "--kc-mm-per-deg sets the pitch stabiliser's gain: add --controller pitch"
            )
        kc_values = floats(kc, len(d.fdcs), f"--kc-mm-per-deg ({', '.join(d.fdcs)})", "mm/deg")
        control = {
            "controller": controller,
            "kc_mm_per_deg": kc_values,
            "pitch_ref_deg": pitch_ref_deg,
        }
        settings = _settings(config, fdc, wind_ms, pitch_deg, control, aero_model, width)
        if symmetric and settings.aero.wind_m_s[1] != 0.0:
            raise BadInput(
                f"--symmetric needs a wind without a side component; --wind-ms "
                f"{','.join(f'{v:g}' for v in settings.aero.wind_m_s)} blows from the side"
            )
        if plot is not None:
            check_figure_path(plot, overwrite=force)
        result = stability(
            d,
            settings,
            symmetric=symmetric,
            aero_model=None,  # the settings': --aero-model has set it
            settle_beats=settle_beats,
            search_beats=search_beats,
        )
        if plot is not None:
            from aerobat.plots.common import save_figure
            from aerobat.plots.stability import multipliers_figure

            figure = multipliers_figure({settings.control.controller: result.to_json()})
            save_figure(figure, plot, overwrite=force)
    if as_json:
        print_json(result.to_json())
    else:
        lat = result.max_abs_of("lateral")
        title = (
            f"{d.name} ({result.controller} loop, {result.map} map, {result.model} model): "
            f"max |λ| = {result.max_abs:.4f}"
            + (
                f" (longitudinal {result.max_abs_of('longitudinal'):.4f}, lateral {lat:.4f})"
                if lat is not None
                else ""
            )
            + f"; orbit residual {result.orbit_residual:.1e}"
            + ("" if result.converged else f" (not converged: {result.status})")
            + (f"; a period-{result.period_beats} orbit" if result.period_beats > 1 else "")
        )
        table = Table(title=title)
        for col in ("|λ|", "λ", "kind", "mode"):
            table.add_column(col, justify="right" if col in ("|λ|", "λ") else "left")
        for v, kind, label in zip(result.values, result.kinds, result.modes, strict=True):
            table.add_row(f"{abs(v):.4f}", f"{v.real:+.4f} {v.imag:+.4f}i", _kind(kind), label)
        console().print(table)
        note(f"orbit: {result.method}; first guess {result.first_guess}")
        if result.saturation is not None:
            note(
                f"saturation: l_ref at an FDC bound {100 * result.saturation['fraction']:.1f} % "
                "of the orbit's time"
            )
    if plot is not None:
        note(f"wrote {plot}")


@app.command("kc")
def synthesize_kc_cmd(
    design: DesignOpt,
    config: ConfigOpt = None,
    fdc: FdcOpt = None,
    wind_ms: WindOpt = None,
    pitch_deg: PitchOpt = None,
    q_pitch: Annotated[
        float, typer.Option("--q-pitch", metavar="W", help="LQR weight on pitch (rad²), > 0.")
    ] = KC["q_pitch"],
    r_fdc: Annotated[
        float,
        typer.Option("--r-fdc", metavar="W", help="LQR weight on each FDC reference (mm²), > 0."),
    ] = KC["r_fdc"],
    kc_bound: Annotated[
        float,
        typer.Option("--kc-bound-mm-per-deg", metavar="B", help="|K_c| bound, mm/deg, > 0."),
    ] = KC["kc_bound_mm_per_deg"],
    aero_model: AeroModelOpt = ANALYSIS_MODEL,
    width: WidthOpt = None,
    settle_beats: SettleOpt = SETTLE_BEATS,
    search_beats: SearchOpt = SEARCH_BEATS,
    as_json: Annotated[bool, typer.Option("--json", help="Print JSON instead of a table.")] = False,
) -> None:
    """K_c for the seed's pitch stabiliser (eq. 22) from the linearised wingbeat map: a discrete
    LQR on the open-loop orbit's linearisation, projected onto the pitch-only structure
    l_ref = l_ref,zp + K_c (θ_y,ref − θ_y) with the law acting within the wingbeat (a lifted
    linearisation), refined about the closed loop's own orbit, and checked on the kernel's
    closed loop: the full map's longitudinal and lateral multipliers (aerobat.pitchlaw
    .synthesize_kc).

    JSON keys (aerobat.pitchlaw.SYNTHESIS): kc_mm_per_deg, pitch_ref_deg, model, map,
    closed_loop_max_abs, closed_loop_multipliers, held_max_abs, open_loop_max_abs, lqr_max_abs,
    open_loop_residual, linearised_about, closed_loop_check, pieces, q_pitch, r_fdc, dt_s (the
    RK4 step, s), wall_s.
    """

    with bad_input_exits():
        weight(q_pitch, "--q-pitch", "rad²; 0 gives the LQR no reason to act")
        weight(r_fdc, "--r-fdc", "mm²; the LQR needs a cost on the inputs")
        finite(kc_bound, "--kc-bound-mm-per-deg", "a bound > 0 in mm/deg")
        if kc_bound <= 0.0:
            raise BadInput(f"--kc-bound-mm-per-deg {kc_bound:g}: give a bound > 0 in mm/deg")
        wl, _ = wing(design, fdc)
        settings = _settings(config, fdc, wind_ms, pitch_deg, {}, aero_model, width)
        if settings.aero.wind_m_s[1] != 0.0:
            raise BadInput(
                "synthesize kc designs on the longitudinal map, which needs a wind without a "
                f"side component; --wind-ms {','.join(f'{v:g}' for v in settings.aero.wind_m_s)}"
                " blows from the side"
            )
        result = synthesize_kc(
            wl.design,
            settings,
            q_pitch=q_pitch,
            r_fdc=r_fdc,
            kc_bound_mm_per_deg=kc_bound,
            aero_model=None,  # the settings': --aero-model has set it
            settle_beats=settle_beats,
            search_beats=search_beats,
        )
    if as_json:
        print_json(result.to_json())
        return
    table = Table(
        title=f"{wl.design.name}: K_c by LQR on the wingbeat map ({result.model} model, "
        f"{result.wall_s:.0f} s)"
    )
    table.add_column("quantity")
    table.add_column("value", justify="right")
    for name, v in result.kc_mm_per_deg.items():
        table.add_row(f"K_c {name}", f"{v:+.4f} mm/deg")
    table.add_row(
        "θ_y,ref (the closed-loop orbit's wingbeat-mean pitch)", f"{result.pitch_ref_deg:.3f}°"
    )
    for name, v in result.fdc_ref_mm.items():
        table.add_row(f"l_ref,zp {name} (its wingbeat-mean reference)", f"{v:.4f} mm")
    table.add_row(
        "θ_y,ref − the open-loop orbit's mean pitch (the law's own swing)",
        f"{result.pitch_shift_deg:+.3f}°",
    )
    band = result.band_flights
    if band:
        table.add_row(
            f"±{band['starts_deg'][0]:g}° starts: most of an FDC's travel asked",
            f"{100 * band['fdc_demand']:.0f} %"
            + ("" if band["bound_scale"] == 1.0 else f" (bound × {band['bound_scale']:.2f})"),
        )
    table.add_row("max |λ| open loop (longitudinal)", f"{result.open_loop_max_abs:.4f}")
    table.add_row("max |λ| LQR, full state (longitudinal)", f"{result.lqr_max_abs:.4f}")
    table.add_row("max |λ| K_c predicted (longitudinal)", f"{result.closed_loop_max_abs:.4f}")
    chk = result.closed_loop_check
    if chk is not None:
        table.add_row(
            "max |λ| K_c, kernel's closed loop (longitudinal)",
            f"{chk['max_abs_longitudinal']:.4f}",
        )
        if chk["max_abs_lateral"] is not None:
            table.add_row(
                "max |λ| K_c, kernel's closed loop (lateral, full map)",
                f"{chk['max_abs_lateral']:.4f}",
            )
        table.add_row(
            "closed-loop orbit residual",
            f"{chk['orbit_residual']:.1e}" + ("" if chk["converged"] else " (not converged)"),
        )
    console().print(table)
    kc = ",".join(f"{v:.6g}" for v in result.kc_mm_per_deg.values())
    check = ["aerobat", "stability", "--design", str(design), "--controller", "pitch"]
    check += ["--kc-mm-per-deg", kc, "--pitch-ref-deg", f"{result.pitch_ref_deg:.6g}"]
    for name, v in result.fdc_ref_mm.items():  # the gait the gain is trimmed to
        check += ["--fdc", f"{name}={v:.6g}"]
    note(
        f"the kernel's closed loop: {shlex.join(check)} (add the other options given here "
        "but --fdc: these are the gait the gain is trimmed to)"
    )


@app.command("attitude")
def synthesize_attitude_cmd(
    design: DesignOpt,
    out: Annotated[
        Path | None,
        typer.Option(
            "--out",
            "-o",
            metavar="FILE.json",
            help="Write the gain file here (simulate --controller attitude --gains FILE).",
            show_default=False,
        ),
    ] = None,
    config: ConfigOpt = None,
    fdc: FdcOpt = None,
    wind_ms: WindOpt = None,
    pitch_deg: PitchOpt = None,
    kc: Annotated[
        str | None,
        typer.Option(
            "--kc-mm-per-deg",
            metavar="a,b,c,d",
            help="The pitch column K_c (both wings), mm/deg; default: synthesize kc designs it.",
        ),
    ] = None,
    pitch_ref_deg: Annotated[
        float | None,
        typer.Option(
            "--pitch-ref-deg",
            metavar="DEG",
            help="θ_y,ref, nose-down, deg [33 with --kc-mm-per-deg, else the synthesis's].",
        ),
    ] = None,
    q_roll: Annotated[
        float, typer.Option("--q-roll", metavar="W", help="LQR weight on roll (rad²), > 0.")
    ] = 1.0,
    q_yaw_rate: Annotated[
        float,
        typer.Option(
            "--q-yaw-rate",
            metavar="W",
            help="LQR weight on the yaw rate in units of 0.1 ω, per (rad/s)² of it, > 0.",
        ),
    ] = 1.0,
    q_heading: Annotated[
        float | None,
        typer.Option(
            "--q-heading",
            metavar="W",
            help="LQR weight on the heading (rad²), > 0 [Bryson's: 1/(0.25 rad)², each "
            "reference per its travel left by the pitch law].",
        ),
    ] = None,
    heading: Annotated[
        bool,
        typer.Option(
            "--heading",
            help="Measure and hold the heading too (a sixth column, designed after the roll "
            "and yaw-rate columns about their loop by Bryson's rule; ψ_ref the start's "
            "heading). On mimic's nominal gait in the standard crosswind the heading is back "
            "within 3° from 3 s; the start still saturates the FDCs (docs/attitude.md). "
            "Without it the heading drifts.",
        ),
    ] = False,
    r_fdc: Annotated[
        float,
        typer.Option(
            "--r-fdc", metavar="W", help="LQR weight on each differential reference (mm²), > 0."
        ),
    ] = 1e-3,
    bound: Annotated[
        float,
        typer.Option(
            "--bound-mm-per-deg",
            metavar="B",
            help="|K| bound of the roll column, mm/deg, and of the yaw-rate column, "
            "mm/(deg/s), > 0 (the heading column's: Bryson's, from each FDC's travel).",
        ),
    ] = 2.0,
    aero_model: AeroModelOpt = ANALYSIS_MODEL,
    width: WidthOpt = None,
    no_check: Annotated[
        bool, typer.Option("--no-check", help="Skip the kernel's closed-loop multipliers.")
    ] = False,
    force: Annotated[bool, typer.Option("--force", help="Overwrite an existing --out.")] = False,
    as_json: Annotated[bool, typer.Option("--json", help="Print JSON instead of a table.")] = False,
) -> None:
    """The attitude law's gain (per-wing FDC references from roll, pitch, the body rates and
    the heading)
    from the linearised wingbeat map: the pitch column by synthesize kc, the roll, roll-rate and
    yaw-rate columns (opposite on the two wings) by LQR on the lifted lateral block, projected
    onto those measurements; its predicted multipliers, the controllability of every mode from
    the differential FDC references (PBH σ), and the kernel's closed loop (aerobat.attitude
    .synthesize_attitude; docs/attitude.md).

    JSON keys (aerobat.attitude.ATTITUDE_SYNTHESIS): gain_file (what --out writes), gain_mm,
    states, inputs, pitch_ref_deg, open_loop_lateral, open_loop_longitudinal, controllability,
    predicted_lateral, predicted_longitudinal, predicted_max_abs, uncontrollable,
    closed_loop_check, agreement, …
    """
    from aerobat.attitude import synthesize_attitude
    from aerobat.io import check_output_path

    with bad_input_exits():
        for value, flag, what in (
            (q_roll, "--q-roll", "a weight > 0 (rad²)"),
            (q_yaw_rate, "--q-yaw-rate", "a weight > 0"),
            (q_heading, "--q-heading", "a weight > 0 (rad²)"),
            (r_fdc, "--r-fdc", "a weight > 0 (mm²): the LQR needs a cost on the inputs"),
            (bound, "--bound-mm-per-deg", "a bound > 0 in mm/deg"),
        ):
            if value is None:
                continue
            finite(value, flag, what)
            if value <= 0.0:
                raise BadInput(f"{flag} {value:g}: give {what}")
        check_pitch_ref(pitch_ref_deg)
        if out is not None:
            check_output_path(out, overwrite=force)
        wl, _ = wing(design, fdc)
        kc_values = floats(kc, len(wl.design.fdcs), "--kc-mm-per-deg", "mm/deg")
        settings = _settings(config, fdc, wind_ms, pitch_deg, {}, aero_model, width)
        result = synthesize_attitude(
            wl.design,
            settings,
            kc_mm_per_deg=kc_values,
            pitch_ref_deg=pitch_ref_deg,
            q_roll=q_roll,
            q_yaw_rate=q_yaw_rate,
            q_heading=q_heading,
            heading=heading,
            r_fdc=r_fdc,
            bound_mm_per_deg=bound,
            aero_model=None,
            check=not no_check,
        )
        if out is not None:
            result.gains.save(out)
    d = result.data
    if as_json:
        print_json(result.to_json())
    else:
        table = Table(
            title=f"{wl.design.name}: attitude law by LQR on the wingbeat map ({d['model']} "
            f"model, {d['wall_s']:.0f} s)"
        )
        table.add_column("quantity")
        table.add_column("value", justify="right")
        lat = d["open_loop_lateral"][0]
        table.add_row(f"max |λ| open loop, lateral ({lat['mode']})", f"{lat['abs']:.4f}")
        if d["open_loop_residual"] > NEWTON_TOL:
            table.add_row(
                "open-loop orbit residual (not converged: its |λ| at the best state)",
                f"{d['open_loop_residual']:.1e}",
            )
        table.add_row("max |λ| pitch law alone, lateral", f"{d['pitch_law_lateral_max_abs']:.4f}")
        ctl = d["controllability"]["lateral_min_pbh_sigma_unstable"]
        table.add_row("min PBH σ of the unstable lateral modes (scaled/mm)", f"{ctl:.3g}")
        table.add_row("max |λ| LQR, full state (lateral)", f"{d['lqr_lateral_max_abs']:.4f}")
        pred = max(abs(complex(*v)) for v in d["predicted_lateral"])
        table.add_row("max |λ| predicted, lateral", f"{pred:.4f}")
        if d["predicted_longitudinal"]:
            pl = max(abs(complex(*v)) for v in d["predicted_longitudinal"])
            table.add_row("max |λ| predicted, longitudinal", f"{pl:.4f}")
        chk = d.get("closed_loop_check")
        if chk:
            table.add_row("max |λ| kernel's closed loop, lateral", f"{chk['max_abs_lateral']:.4f}")
            table.add_row(
                "max |λ| kernel's closed loop, longitudinal", f"{chk['max_abs_longitudinal']:.4f}"
            )
            table.add_row("closed-loop orbit residual", f"{chk['orbit_residual']:.1e}")
        for name, row in zip(d["inputs"], d["gain_mm"], strict=True):
            table.add_row(f"K {name}", " ".join(f"{v:+.4f}" for v in row))
        console().print(table)
        note(
            "columns of K: roll, pitch (mm/deg), roll rate, pitch rate, yaw rate (mm/(deg/s)), "
            "heading (mm/deg)"
        )
    if out is not None:
        note(f"wrote {out}: aerobat simulate --design {design} --controller attitude --gains {out}")
