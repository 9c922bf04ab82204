"""``aerobat loadcell``: the virtual load cell (body clamped, wings flapping, wind blowing)."""

from __future__ import annotations

import math
from contextlib import contextmanager
from pathlib import Path
from typing import Annotated

import numpy as np
import typer
from rich.table import Table

from aerobat import limits
from aerobat.cli.common import (
    DEFAULTS,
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
    shown,
    with_flags,
)
from aerobat.io import check_output_path


def parse_sweep(text: str) -> tuple[str, np.ndarray]:
    """``"pitch_deg=-60:60:10"`` -> ("pitch_deg", [-60, -50, …, 60]): START:STOP:STEP, STOP
    included when it lies on the grid; raises BadInput."""
    name, sep, spec = text.partition("=")
    parts = spec.split(":")
    try:
        start, stop, step = (float(p) for p in parts)
    except ValueError:
        start = stop = step = math.nan
    if (
        not sep
        or not name.strip()
        or len(parts) != 3
        or not all(math.isfinite(v) for v in (start, stop, step))
        or step <= 0
        or stop < start
    ):
        raise BadInput(
            f"--sweep {text!r} is not VAR=START:STOP:STEP with START ≤ STOP and STEP > 0 "
            "(e.g. --sweep pitch_deg=-60:60:10 or --sweep l3b=6.4:9.6:0.4)"
        )
    n = math.floor((stop - start) / step + 1e-9) + 1
    limits.refuse_above(
        n,
        "MAX_LOADCELL_POINTS",
        unit="points",
        what=f"--sweep {text!r}",
        way_out="give a larger STEP or a narrower START:STOP",
    )
    return name.strip(), start + step * np.arange(n)


def loadcell_cmd(
    design: DesignOpt,
    config: ConfigOpt = None,
    pitch_deg: Annotated[
        float,
        typer.Option("--pitch-deg", metavar="DEG", help="Clamped pitch θ_y, positive nose-down."),
    ] = 0.0,
    wind_ms: Annotated[
        str | None,
        typer.Option(
            "--wind-ms", metavar="X,Y,Z", help="True wind in W, m/s [the config's: -2,0,0]."
        ),
    ] = None,
    fdc: FdcOpt = None,
    flap_hz: Annotated[
        float | None,
        typer.Option(
            "--flap-hz",
            metavar="F",
            help=f"Flapping frequency, Hz [{shown(DEFAULTS.control.flap_hz)}]; 0: still.",
        ),
    ] = None,
    beats: Annotated[
        int, typer.Option("--beats", metavar="N", help="Wingbeats averaged (≥ 1).")
    ] = 5,
    spinup_beats: Annotated[
        int,
        typer.Option("--spinup-beats", metavar="N", help="Wingbeats flapped from rest first."),
    ] = 5,
    sweep: Annotated[
        str | None,
        typer.Option(
            "--sweep",
            metavar="VAR=START:STOP:STEP",
            help="Repeat over one variable: pitch_deg, flap_hz or an FDC name (mm).",
            show_default=False,
        ),
    ] = None,
    out: Annotated[
        Path | None,
        typer.Option(
            "--out",
            "-o",
            metavar="FILE.csv|FILE.json",
            help="Write the sweep's table (needs --sweep).",
            show_default=False,
        ),
    ] = None,
    plot: Annotated[
        Path | None,
        typer.Option(
            "--plot",
            metavar="FILE.png",
            help="Force and pitch moment against the swept variable (needs --sweep).",
            show_default=False,
        ),
    ] = None,
    force: Annotated[
        bool, typer.Option("--force", help="Overwrite existing --out and --plot files.")
    ] = False,
    as_json: Annotated[bool, typer.Option("--json", help="Print JSON instead of a table.")] = False,
) -> None:
    """The bench test the lab runs on the real robot: the body clamped at a pitch, the wings
    flapping, the wind blowing; the aerodynamic force and moment averaged over whole wingbeats
    after a spin-up (aerobat.loadcell). A clamped run that fails (a rod past its stretch limit,
    a loop that cannot close) exits with code 3, ``no: …``: the answer is no, not bad input.

    JSON keys: design, pitch_deg, wind_m_s, fdc_mm, flap_hz, beats, spinup_s, force_W (N, W),
    moment_B (N·m, about the cycle-mean CoM, body axes; + y is nose-down), lift_N (force_W z),
    thrust_N (force_W x), weight_N, com_B_m, dt_s (the RK4 step, s). With --sweep, a list of
    them (JSON) or a table.
    """
    from aerobat.design import load_design
    from aerobat.design.settings import load_settings
    from aerobat.loadcell import loadcell, loadcell_sweep, write_sweep
    from aerobat.plots.common import check_figure_path

    given = {
        "control.flap_hz": "--flap-hz",
        "spinup_beats": "--spinup-beats",
        "beats": "--beats",
    }
    # a clamped run that blows up is no bad input: FlightFailed, which bad_input_exits maps to
    # exit 3 (before ValueError)
    with bad_input_exits(ValueError), _flag_names(given):
        if beats < 1:
            raise BadInput(f"--beats {beats}: average over at least 1 wingbeat")
        if spinup_beats < 0:
            raise BadInput(f"--spinup-beats {spinup_beats}: must be 0 or more")
        if not math.isfinite(pitch_deg) or abs(pitch_deg) > 89:
            raise BadInput(f"--pitch-deg {pitch_deg}: give a pitch within ±89°")
        if flap_hz is not None and not (math.isfinite(flap_hz) and flap_hz >= 0):
            raise BadInput(f"--flap-hz {flap_hz}: give a finite frequency ≥ 0 Hz")
        if plot is not None:
            check_figure_path(plot, overwrite=force)
        if (out is not None or plot is not None) and sweep is None:
            raise BadInput("--out and --plot write a sweep's table and figure: add --sweep")
        if out is not None:
            if out.suffix.lower() not in (".csv", ".json"):
                raise BadInput(f"--out {out}: write the table as .csv or .json")
            check_output_path(out, overwrite=force)
        d = load_design(design)
        settings = load_settings(config)
        kw = {
            "pitch_deg": pitch_deg,
            "wind_m_s": floats(wind_ms, 3, "--wind-ms", "m/s"),
            "fdc_mm": parse_fdc(fdc),
            "flap_hz": flap_hz,
            "beats": beats,
            "spinup_beats": spinup_beats,
        }
        if sweep is None:
            result = loadcell(d, settings, **kw)
        else:
            variable, values = parse_sweep(sweep)
            if variable in kw["fdc_mm"]:
                raise BadInput(f"--sweep {variable} and --fdc {variable} both set it; give one")
            if variable == "pitch_deg" and (values.min() < -89 or values.max() > 89):
                raise BadInput(f"--sweep {sweep!r}: pitch must stay within ±89°")
            kw.pop(variable, None)
            results = loadcell_sweep(d, settings, variable, values, **kw)
            if plot is not None:
                from aerobat.plots.common import save_figure
                from aerobat.plots.loadcell import loadcell_sweep_figure

                save_figure(loadcell_sweep_figure(variable, results), plot, overwrite=force)
            if out is not None:
                write_sweep(out, variable, results, overwrite=force)
    if sweep is None:
        if as_json:
            print_json(result.to_json())
        else:
            _print_one(result)
        return
    if as_json:
        print_json({"variable": variable, "results": [r.to_json() for r in results]})
    else:
        _print_sweep(variable, results)
    for path in (out, plot):
        if path is not None:
            note(f"wrote {path}")


@contextmanager
def _flag_names(flags: dict[str, str]):
    """The library's limit messages in the words of the command line (--flap-hz, --beats)."""
    try:
        yield
    except limits.LimitError as err:
        raise limits.LimitError(with_flags(str(err), flags)) from None


def _print_one(r) -> None:
    table = Table(
        title=f"{r.design} clamped at pitch {r.pitch_deg:g}° (nose-down), wind "
        f"{list(r.wind_m_s)} m/s, {r.flap_hz:g} Hz, mean of {r.beats} wingbeats"
    )
    table.add_column("quantity")
    table.add_column("value", justify="right")
    table.add_row("lift (F_W z)", f"{r.lift_N:.4f} N")
    table.add_row("thrust (F_W x)", f"{r.thrust_N:.4f} N")
    table.add_row("side force (F_W y)", f"{r.force_W[1]:.2e} N")
    table.add_row("weight", f"{r.weight_N:.4f} N")
    table.add_row("lift / weight", f"{r.lift_N / r.weight_N:.3f}")
    for k, axis in enumerate(("roll (x_B)", "pitch (y_B, + nose-down)", "yaw (z_B)")):
        table.add_row(f"moment {axis}", f"{1e3 * r.moment_B[k]:.4f} mN·m")
    for name, mm in r.fdc_mm.items():
        table.add_row(f"FDC {name}", f"{mm:.3f} mm")
    console().print(table)


def _print_sweep(variable: str, results) -> None:
    from aerobat.loadcell import sweep_rows

    rows = sweep_rows(variable, results)
    table = Table(title=f"{results[0].design}: load cell over {variable}")
    for col in (variable, "lift (N)", "thrust (N)", "pitch moment (mN·m)", "lift/weight"):
        table.add_column(col, justify="right")
    for r in rows:
        table.add_row(
            f"{r[variable]:g}",
            f"{r['lift_N']:.4f}",
            f"{r['thrust_N']:.4f}",
            f"{1e3 * r['pitch_moment_Nm']:.4f}",
            f"{r['lift_N'] / r['weight_N']:.3f}",
        )
    console().print(table)
