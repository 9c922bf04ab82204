"""``aerobat trim``: the clamped pitch at which the cycle-mean pitch moment vanishes."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer
from rich.table import Table

from aerobat.cli.common import (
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


def trim_cmd(
    design: DesignOpt,
    config: ConfigOpt = None,
    wind_ms: Annotated[
        str | None,
        typer.Option(
            "--wind-ms",
            metavar="X,Y,Z",
            help="Relative wind on the clamped body, W, m/s [the config's: -2,0,0]; the seed's "
            "steady flight: -0.48,0,0.96.",
        ),
    ] = None,
    fdc: FdcOpt = None,
    beats: Annotated[
        int, typer.Option("--beats", min=1, metavar="N", help="Wingbeats averaged.")
    ] = 5,
    plot: Annotated[
        Path | None,
        typer.Option(
            "--plot",
            metavar="FILE.png",
            help="Pitch moment against pitch, the gait and each FDC at its bounds.",
            show_default=False,
        ),
    ] = None,
    force: Annotated[
        bool, typer.Option("--force", help="Overwrite an existing --plot file.")
    ] = False,
    as_json: Annotated[bool, typer.Option("--json", help="Print JSON instead of a table.")] = False,
) -> None:
    """Trim the clamped robot: the pitch θ* (nose-down) where the wingbeat-mean pitch moment
    about the CoM vanishes, its stiffness dM/dθ (negative restores), each FDC's authority dM/dl
    and the trim each FDC alone reaches at its bounds (aerobat.trim).

    JSON keys: design, wind_m_s, fdc_mm, trim_pitch_deg (null: no trim in [-89°, 89°]),
    dM_dpitch_Nm_per_deg, dM_dfdc_Nm_per_mm, trim_at_fdc_bounds_deg, lift_N, thrust_N,
    weight_N, roots_deg, pitch_range_deg, dt_s (the RK4 step of the runs, s).
    """
    from aerobat.design.settings import load_settings
    from aerobat.plots.common import FigureFormatError, check_figure_path
    from aerobat.trim import moment_curves, trim

    with bad_input_exits(FigureFormatError):
        wl, _ = wing(design, fdc)  # names and bounds checked before the long work
        d = wl.design
        fdc_mm = parse_fdc(fdc)
        settings = load_settings(config)
        wind = floats(wind_ms, 3, "--wind-ms", "m/s")
        if plot is not None:
            check_figure_path(plot, overwrite=force)
        result = trim(d, settings, wind_m_s=wind, fdc_mm=fdc_mm, beats=beats)
        if plot is not None:
            from aerobat.plots.common import save_figure
            from aerobat.plots.trim import trim_figure

            curves = moment_curves(d, settings, wind_m_s=wind, fdc_mm=fdc_mm, beats=beats)
            save_figure(trim_figure(curves, f"{d.name}: {result.summary()}"), plot, overwrite=force)
    if as_json:
        print_json(result.to_json())
    else:
        _print(result)
    if plot is not None:
        note(f"wrote {plot}")


def _print(r) -> None:
    table = Table(title=f"{r.design}: {r.summary()}")
    table.add_column("quantity")
    table.add_column("value", justify="right")
    if r.trimmed:
        table.add_row("trim pitch θ*", f"{r.trim_pitch_deg:.2f}° nose-down")
        table.add_row("stiffness dM/dθ", f"{r.dM_dpitch_Nm_per_deg:.3e} N·m/deg")
        table.add_row("lift / weight", f"{r.lift_N:.4f} / {r.weight_N:.4f} N")
        table.add_row("thrust", f"{r.thrust_N:.4f} N")
        for name, a in r.dM_dfdc_Nm_per_mm.items():
            table.add_row(f"authority dM/d{name}", f"{a:.3e} N·m/mm")
    for name, (lo, hi) in r.trim_at_fdc_bounds_deg.items():
        text = " … ".join("none" if v is None else f"{v:.1f}°" for v in (lo, hi))
        table.add_row(f"trim with {name} at min … max", text)
    if len(r.roots_deg) > 1:
        table.add_row("all zero crossings", ", ".join(f"{v:.1f}°" for v in r.roots_deg))
    console().print(table)
