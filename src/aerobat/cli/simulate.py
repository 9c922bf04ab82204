"""``aerobat simulate``: one flight, written to an HDF5 trajectory file."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer
from rich.markup import escape

from aerobat.cli.common import (
    BadInput,
    DesignOpt,
    FdcOpt,
    StopRequest,
    bad_input_exits,
    check_flaps,
    console,
    floats,
    name_flags,
    note,
    parse_fdc,
    stop_signals,
)
from aerobat.design import DesignError, load_design
from aerobat.io import check_output_path


def simulate_cmd(
    design: DesignOpt,
    out: Annotated[
        Path,
        typer.Option(
            "--out",
            "-o",
            metavar="FILE.h5",
            help="Trajectory file (HDF5; parent folders are created).",
            show_default=False,
        ),
    ],
    config: Annotated[
        Path | None,
        typer.Option(
            "--config",
            metavar="FILE.toml",
            help="Settings file ([physical] [springs] [aero] [control] [sim]); flags "
            "below override it.",
            show_default=False,
        ),
    ] = None,
    t_end: Annotated[
        float | None, typer.Option("--t-end", metavar="S", help="Simulated time, s [1].")
    ] = None,
    dt: Annotated[
        float | None, typer.Option("--dt", metavar="S", help="RK4 step, s [1e-4].")
    ] = None,
    pitch_deg: Annotated[
        float | None,
        typer.Option(
            "--pitch-deg",
            metavar="DEG",
            help="Initial pitch θ_y, positive nose-down (the lab's convention), deg [0].",
        ),
    ] = None,
    roll_deg: Annotated[
        float | None,
        typer.Option(
            "--roll-deg",
            metavar="DEG",
            help="Initial roll φ (ZYX, after the pitch), positive right wing down, deg [0].",
        ),
    ] = None,
    yaw_rate: Annotated[
        float | None,
        typer.Option(
            "--yaw-rate",
            metavar="RAD_S",
            help="Initial yaw rate ω_z (body z, positive nose left), rad/s [0].",
        ),
    ] = None,
    fdc: FdcOpt = None,
    wind_ms: Annotated[
        str | None, typer.Option("--wind-ms", metavar="X,Y,Z", help="True wind in W, m/s [-2,0,0].")
    ] = None,
    flap_hz: Annotated[
        float | None, typer.Option("--flap-hz", metavar="F", help="Flapping frequency, Hz [10].")
    ] = None,
    no_aero: Annotated[bool, typer.Option("--no-aero", help="Turn aerodynamics off.")] = False,
    no_gravity: Annotated[bool, typer.Option("--no-gravity", help="Turn gravity off.")] = False,
    controller: Annotated[
        str | None,
        typer.Option(
            "--controller",
            metavar="open|pitch|attitude",
            help="Constant l_ref, the pitch stabiliser (seed eq. 22), or the attitude law "
            "(per-wing l_ref from roll, pitch and body rates; needs --gains) [open].",
        ),
    ] = None,
    gains: Annotated[
        Path | None,
        typer.Option(
            "--gains",
            metavar="FILE.json",
            help="Attitude gain file (aerobat synthesize attitude writes one): its gain, "
            "references and gait; --fdc and --pitch-ref-deg override them.",
            show_default=False,
        ),
    ] = None,
    kc: Annotated[
        str | None,
        typer.Option(
            "--kc-mm-per-deg",
            metavar="a,b,c,d",
            help="K_c: mm of FDC length per degree of pitch error, one per FDC [0].",
        ),
    ] = None,
    pitch_ref_deg: Annotated[
        float | None,
        typer.Option(
            "--pitch-ref-deg", metavar="DEG", help="θ_y,ref, positive nose-down, deg [33]."
        ),
    ] = None,
    save_every: Annotated[
        int | None,
        typer.Option("--save-every", metavar="K", min=1, help="Keep every K-th step [10]."),
    ] = None,
    force: Annotated[
        bool, typer.Option("--force", help="Overwrite an existing --out file.")
    ] = False,
) -> None:
    """Simulate a flight (seed §III–IV) and write the trajectory to an HDF5 file.

    Defaults are the seed's conditions: wind [-2, 0, 0] m/s, chord 20 cm, 10 Hz, KS offset
    -10 cm, robot at rest, nominal FDC lengths (--fdc sets l_ref), open loop. A run that blows up
    is still written, marked failed with the reason, and the command exits with code 1. On
    Ctrl-C (SIGINT) or SIGTERM the run stops within a fraction of a second, the samples so far
    are written, marked interrupted, and the command exits with code 130 (143 for SIGTERM).
    """
    from aerobat.design.settings import load_settings

    with stop_signals() as stop, bad_input_exits():
        try:
            check_output_path(out, overwrite=force)
            if controller not in (None, "open", "pitch", "attitude"):
                raise BadInput(f"--controller {controller!r}: use 'open', 'pitch' or 'attitude'")
            d = load_design(design)
            settings = load_settings(config)
            if gains is not None:
                if controller != "attitude":
                    raise BadInput(
                        "--gains is the attitude law's gain file: add --controller attitude, "
                        "or drop --gains"
                    )
                from aerobat.gains import load_gains

                settings = load_gains(gains, d).apply(settings)
            wind = floats(wind_ms, 3, "--wind-ms", "m/s")
            kc_values = floats(kc, len(d.fdcs), "--kc-mm-per-deg", "mm/deg")
            fdc_mm = parse_fdc(fdc)
            control = {
                "controller": controller,
                "flap_hz": flap_hz,
                "kc_mm_per_deg": kc_values,
                "pitch_ref_deg": pitch_ref_deg,
            }
            if fdc_mm:
                control["fdc_ref_mm"] = {**settings.control.fdc_ref_mm, **fdc_mm}
            try:
                settings = settings.with_overrides(
                    sim={
                        "t_end_s": t_end,
                        "dt_s": dt,
                        "pitch_deg": pitch_deg,
                        "roll_deg": roll_deg,
                        "yaw_rate_rad_s": yaw_rate,
                        "save_every": save_every,
                        "gravity": False if no_gravity else None,
                    },
                    aero={"enabled": False if no_aero else None, "wind_m_s": wind},
                    control=control,
                )
            except DesignError as err:
                raise BadInput(name_flags(str(err))) from None
            if settings.control.controller == "attitude" and settings.control.attitude_gain is None:
                raise BadInput(
                    "--controller attitude needs a gain: --gains FILE.json (aerobat synthesize "
                    "attitude writes one), or [control] attitude_gain in --config"
                )
            if kc is not None and settings.control.controller == "attitude":
                raise BadInput(
                    "--kc-mm-per-deg is the pitch law's gain; the attitude law's is in --gains "
                    "(its pitch column): drop --kc-mm-per-deg"
                )
            flags = {"--kc-mm-per-deg": kc, "--pitch-ref-deg": pitch_ref_deg}
            given = [flag for flag, value in flags.items() if value is not None]
            if given and settings.control.controller == "open":
                one = len(given) == 1
                raise BadInput(
                    f"{' and '.join(given)} {'sets' if one else 'set'} the pitch stabiliser (seed "
                    "eq. 22), which the open-loop controller does not use: add --controller "
                    f"pitch, or drop {'it' if one else 'them'}"
                )
            check_flaps(d, settings.control.fdc_ref_mm)
            traj = _fly(d, settings, stop)
            traj.save(out, overwrite=force)
        except KeyboardInterrupt as err:
            console(stderr=True).print(
                f"[bold red]interrupted:[/] {escape(str(err))}; nothing was written to {out}"
            )
            raise typer.Exit(stop.exit_code) from None
    note(
        f"wrote {out} ({traj.status}, {traj['t'][-1]:.3f} s simulated in {traj.wall_time_s:.1f} s)"
    )
    if traj.status == "interrupted":
        console(stderr=True).print(
            f"[bold yellow]interrupted:[/] {escape(traj.reason)}; the samples so far are in {out}"
        )
        raise typer.Exit(stop.exit_code)
    if not traj.ok:
        console(stderr=True).print(f"[bold red]failed:[/] {escape(traj.reason)}")
        raise typer.Exit(1)


def _fly(d, settings, stop: StopRequest):
    """The flight with a progress bar (on a terminal), stopping when ``stop`` asks."""
    from rich.progress import Progress

    from aerobat.flight import simulate

    err = console(stderr=True)
    with Progress(console=err, transient=True, disable=not err.is_terminal) as bar:
        task = bar.add_task(f"simulating {d.name}", total=1.0)
        return simulate(
            d,
            settings,
            progress=lambda f: bar.update(task, completed=f),
            should_stop=stop.reason,
        )
