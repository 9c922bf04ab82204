"""``aerobat stability`` and ``aerobat synthesize kc``: Floquet multipliers of the wingbeat and
the pitch stabiliser designed on the linearised wingbeat map."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer
from rich.table import Table

from aerobat.cli.common import (
    BadInput,
    ConfigOpt,
    DesignOpt,
    FdcOpt,
    bad_input_exits,
    console,
    floats,
    note,
    parse_fdc,
    print_json,
    wing,
)

app = typer.Typer(
    help="Design controllers from the linearised wingbeat map.",
    no_args_is_help=True,
    rich_markup_mode="markdown",
)

WindOpt = Annotated[
    str | None,
    typer.Option("--wind-ms", metavar="X,Y,Z", help="True wind in W, m/s [-2,0,0]."),
]
PitchOpt = Annotated[
    float | None,
    typer.Option(
        "--pitch-deg",
        metavar="DEG",
        help="Initial pitch of the settling run (the orbit's first guess), nose-down [0].",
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


def _settings(config, fdc, wind_ms, pitch_deg, control: dict):
    from aerobat.design.settings import load_settings

    settings = load_settings(config)
    fdc_mm = parse_fdc(fdc)
    if fdc_mm:
        control["fdc_ref_mm"] = {**settings.control.fdc_ref_mm, **fdc_mm}
    return settings.with_overrides(
        sim={"pitch_deg": pitch_deg},
        aero={"wind_m_s": floats(wind_ms, 3, "--wind-ms", "m/s")},
        control=control,
    )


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
        typer.Option("--pitch-ref-deg", metavar="DEG", help="θ_y,ref, nose-down [33]."),
    ] = None,
    wind_ms: WindOpt = None,
    pitch_deg: PitchOpt = None,
    symmetric: Annotated[
        bool,
        typer.Option("--symmetric", help="Longitudinal (mirror-symmetric) motions only."),
    ] = False,
    settle_beats: Annotated[
        int, typer.Option("--settle-beats", min=1, metavar="N", help="Wingbeats before Newton.")
    ] = 20,
    plot: PlotOpt = None,
    force: Annotated[
        bool, typer.Option("--force", help="Overwrite an existing --plot file.")
    ] = False,
    as_json: Annotated[bool, typer.Option("--json", help="Print JSON instead of a table.")] = False,
) -> None:
    """Floquet multipliers of the wingbeat: the periodic orbit by Newton shooting on the
    wingbeat map (one crank revolution of the kernel), the monodromy by central differences
    (one batch of rollouts on all cores), its eigenvalues labelled by their dominant states.

    JSON keys: design, controller, period_s, orbit_residual, converged, multipliers ([re, im],
    largest |λ| first), max_abs, modes, orbit, state_names, dt_s (the RK4 step, s), wall_s.
    """
    from aerobat.plots.common import FigureFormatError, check_figure_path
    from aerobat.stability import stability

    with bad_input_exits(RuntimeError, FigureFormatError):
        if controller not in (None, "open", "pitch"):
            raise BadInput(f"--controller {controller!r}: use 'open' or 'pitch'")
        wl, _ = wing(design, fdc)
        d = wl.design
        if kc is not None and controller != "pitch":
            raise BadInput(
                "--kc-mm-per-deg sets the pitch stabiliser's gain: add --controller pitch"
            )
        kc_values = floats(kc, len(d.fdcs), "--kc-mm-per-deg", "mm/deg")
        control = {
            "controller": controller,
            "kc_mm_per_deg": kc_values,
            "pitch_ref_deg": pitch_ref_deg,
        }
        settings = _settings(config, fdc, wind_ms, pitch_deg, control)
        if plot is not None:
            check_figure_path(plot, overwrite=force)
        result = stability(d, settings, symmetric=symmetric, settle_beats=settle_beats)
        if plot is not None:
            from aerobat.plots.common import save_figure
            from aerobat.plots.stability import multipliers_figure

            figure = multipliers_figure({settings.control.controller: result.to_json()})
            save_figure(figure, plot, overwrite=force)
    if as_json:
        print_json(result.to_json())
    else:
        table = Table(
            title=f"{d.name} ({result.controller} loop): max |λ| = {result.max_abs:.4f}, orbit "
            f"residual {result.orbit_residual:.1e}{'' if result.converged else ' (not converged)'}"
        )
        for col in ("|λ|", "λ", "mode"):
            table.add_column(col, justify="right" if col != "mode" else "left")
        for v, label in zip(result.values, result.modes, strict=True):
            table.add_row(f"{abs(v):.4f}", f"{v.real:+.4f} {v.imag:+.4f}i", label)
        console().print(table)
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
        float, typer.Option("--q-pitch", min=0.0, metavar="W", help="LQR weight on pitch (rad²).")
    ] = 1.0,
    r_fdc: Annotated[
        float,
        typer.Option(
            "--r-fdc", min=0.0, metavar="W", help="LQR weight on each FDC reference (mm²)."
        ),
    ] = 1e-3,
    kc_bound: Annotated[
        float,
        typer.Option("--kc-bound-mm-per-deg", min=0.0, metavar="B", help="|K_c| bound, mm/deg."),
    ] = 2.0,
    as_json: Annotated[bool, typer.Option("--json", help="Print JSON instead of a table.")] = False,
) -> None:
    """K_c for the seed's pitch stabiliser (eq. 22) from the linearised wingbeat map: a discrete
    LQR on x⁺ = A x + B Δl_ref about the open-loop orbit, projected onto the pitch-only structure
    l_ref = l_ref,zp + K_c (θ_y,ref − θ_y) (aerobat.stability.synthesize_kc).

    JSON keys: kc_mm_per_deg, closed_loop_max_abs, open_loop_max_abs, lqr_max_abs,
    pitch_ref_deg, q_pitch, r_fdc, dt_s (the RK4 step, s), wall_s.
    """
    from aerobat.stability import synthesize_kc

    with bad_input_exits(RuntimeError):
        wl, _ = wing(design, fdc)
        settings = _settings(config, fdc, wind_ms, pitch_deg, {})
        result = synthesize_kc(
            wl.design, settings, q_pitch=q_pitch, r_fdc=r_fdc, kc_bound_mm_per_deg=kc_bound
        )
    if as_json:
        print_json(result.to_json())
        return
    table = Table(title=f"{wl.design.name}: K_c by LQR on the wingbeat map ({result.wall_s:.0f} s)")
    table.add_column("quantity")
    table.add_column("value", justify="right")
    for name, v in result.kc_mm_per_deg.items():
        table.add_row(f"K_c {name}", f"{v:+.4f} mm/deg")
    table.add_row("θ_y,ref (orbit pitch)", f"{result.pitch_ref_deg:.2f}°")
    table.add_row("max |λ| open loop", f"{result.open_loop_max_abs:.4f}")
    table.add_row("max |λ| LQR (full state)", f"{result.lqr_max_abs:.4f}")
    table.add_row("max |λ| K_c (pitch only)", f"{result.closed_loop_max_abs:.4f}")
    console().print(table)
