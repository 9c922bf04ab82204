"""``aerobat simulate``: one flight, written to an HDF5 trajectory file."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer
from rich.markup import escape

from aerobat.cli.common import (
    DEFAULTS,
    BadInput,
    DesignOpt,
    FdcOpt,
    StopRequest,
    answer_no,
    bad_input_exits,
    check_flaps,
    console,
    floats,
    name_flags,
    note,
    parse_fdc,
    shown,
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
        float | None,
        typer.Option(
            "--t-end", metavar="S", help=f"Simulated time, s [{shown(DEFAULTS.sim.t_end_s)}]."
        ),
    ] = None,
    dt: Annotated[
        float | None,
        typer.Option(
            "--dt",
            metavar="S",
            help="RK4 step, s [automatic: the largest 1e-4/k s the design's rods allow, 1e-4 "
            "for mimic and ks7; see aerobat design check]. A step above the rods' limit is "
            "refused.",
        ),
    ] = None,
    pitch_deg: Annotated[
        float | None,
        typer.Option(
            "--pitch-deg",
            metavar="DEG",
            help="Initial pitch θ_y, positive nose-down (the lab's convention), deg "
            f"[{shown(DEFAULTS.sim.pitch_deg)}].",
        ),
    ] = None,
    roll_deg: Annotated[
        float | None,
        typer.Option(
            "--roll-deg",
            metavar="DEG",
            help="Initial roll φ (ZYX, after the pitch), positive right wing down, deg "
            f"[{shown(DEFAULTS.sim.roll_deg)}].",
        ),
    ] = None,
    yaw_rate: Annotated[
        float | None,
        typer.Option(
            "--yaw-rate",
            metavar="RAD_S",
            help="Initial yaw rate ω_z (body z, positive nose left), rad/s "
            f"[{shown(DEFAULTS.sim.yaw_rate_rad_s)}].",
        ),
    ] = None,
    fdc: FdcOpt = None,
    wind_ms: Annotated[
        str | None,
        typer.Option(
            "--wind-ms",
            metavar="X,Y,Z",
            help=f"True wind in W, m/s [{shown(DEFAULTS.aero.wind_m_s)}].",
        ),
    ] = None,
    flap_hz: Annotated[
        float | None,
        typer.Option(
            "--flap-hz",
            metavar="F",
            help=f"Flapping frequency, Hz [{shown(DEFAULTS.control.flap_hz)}].",
        ),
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
            "--pitch-ref-deg",
            metavar="DEG",
            help=f"θ_y,ref, positive nose-down, deg [{shown(DEFAULTS.control.pitch_ref_deg)}].",
        ),
    ] = None,
    save_every: Annotated[
        int | None,
        typer.Option(
            "--save-every",
            metavar="K",
            min=1,
            help=f"Keep every K-th step [{DEFAULTS.sim.save_every}]; with the automatic step, "
            "every K-th step of 1e-4 s (samples K × 0.1 ms apart).",
        ),
    ] = None,
    force: Annotated[
        bool, typer.Option("--force", help="Overwrite an existing --out file.")
    ] = False,
) -> None:
    """Simulate a flight (seed §III–IV) and write the trajectory to an HDF5 file.

    Defaults are the seed's conditions: wind [-2, 0, 0] m/s, chord 20 cm, 10 Hz, KS offset
    -10 cm, robot at rest, nominal FDC lengths (--fdc sets l_ref), open loop. A run that blows up
    is still written, marked failed with the reason, and the command exits with code 3. On
    Ctrl-C (SIGINT) or SIGTERM the run stops within a fraction of a second, the samples so far
    are written, marked interrupted, and the command exits with code 130 (143 for SIGTERM).
    """
    from aerobat.design.settings import load_settings

    saved = False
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
            _say_step(d, settings, from_flag=dt is not None)
            steps = _check_work(d, settings, out)
            traj = _fly(d, settings, stop)
            traj.save(out, overwrite=force)
            saved = True
            _report(traj, out, steps, stop)
        except KeyboardInterrupt as err:
            what = (
                f"{out} was written before it ({traj.status})"
                if saved
                else f"nothing was written to {out}"
            )
            console(stderr=True).print(
                f"[bold red]interrupted:[/] {escape(str(err))}; {escape(what)}"
            )
            raise typer.Exit(stop.exit_code) from None


#: the flags of the settings keys a flight's limits name
_FLIGHT_FLAGS = {"t_end": "--t-end", "dt": "--dt", "save": "--save-every"}


def _check_work(d, settings, out: Path) -> int:
    """The flight's steps, after refusing work above aerobat.limits (exit 2) and a file the
    disk has no room for (exit 1), before it starts."""
    from aerobat import sim as S
    from aerobat.flight import check_work
    from aerobat.io import check_free_space

    packed = S.pack_model(d, settings)
    steps = check_work(packed, **_FLIGHT_FLAGS)
    columns = S.C_FDC + 2 * len(packed.fdc_names)
    samples = steps // packed.save_every + 2
    check_free_space(out, 8 * columns * samples + HDF5_OVERHEAD_BYTES)
    return steps


#: an HDF5 trajectory file's size beyond its samples (its attributes, the design and settings
#: JSON, the datasets' headers): about 40 kB for mimic; twice that, to be safe
HDF5_OVERHEAD_BYTES = 80_000


def _report(traj, out: Path, steps: int, stop: StopRequest) -> None:
    """What was written, what was run (a t_end that is not a whole number of steps), and the
    exit: 3 for a failed flight (the answer is no), 130/143 for one interrupted, or stopped
    after it finished."""
    note(
        f"wrote {out} ({traj.status}, {traj['t'][-1]:.4g} s simulated at dt = {traj.dt_s:.3g} s "
        f"in {traj.wall_time_s:.1f} s)"
    )
    t_end, end = traj.settings.sim.t_end_s, float(traj["t"][-1])
    if traj.ok and abs(end - t_end) > 1e-9 * max(1.0, t_end):
        dt = end / steps  # the step used (given, or the automatic one)
        note(
            f"note: t_end {t_end:g} s is {t_end / dt:.6g} steps of {dt:.6g} s: the flight ran "
            f"{steps} whole steps, to t = {end:.6g} s (a t_end of a whole number of steps ends "
            "exactly there)"
        )
    if traj.status == "interrupted":
        console(stderr=True).print(
            f"[bold yellow]interrupted:[/] {escape(traj.reason)}; the samples so far are in "
            f"{escape(str(out))}"
        )
        raise typer.Exit(stop.exit_code)
    if not traj.ok:  # the input was valid; the robot it describes does not fly there
        answer_no(f"the flight failed: {traj.reason}")
    if stop.reason():  # the signal came after the last step: the file holds the whole flight
        console(stderr=True).print(
            f"[bold yellow]interrupted:[/] {escape(stop.reason())} after the flight finished; "
            f"{escape(str(out))} holds the whole flight (status ok)"
        )
        raise typer.Exit(stop.exit_code)


def _say_step(d, settings, from_flag: bool) -> None:
    """Check the step before the run (refusing one the rods cannot take, exit 2, in the words
    of --dt when the flag gave it) and say so when the automatic step is below the seed's
    1e-4 s."""
    from aerobat import sim
    from aerobat.design.settings import NOMINAL_DT_S

    sim.check_revolves(d)
    try:
        dt, _ = sim.resolve_step(d, settings)
    except DesignError as err:
        given = settings.sim.dt_s
        text = str(err)
        if from_flag:
            text = text.replace(f"sim.dt_s = {given:g} s", f"--dt {given:g} s (sim.dt_s)", 1)
        raise BadInput(text) from None
    if settings.sim.dt_s is None and dt < NOMINAL_DT_S:
        worst = sim.step_limit(d, settings).limiting
        note(
            f"automatic step {dt:.3g} s: {worst.describe()}, which RK4 takes up to "
            f"{worst.max_dt_s:.3g} s (aerobat design check {d.name})"
        )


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
