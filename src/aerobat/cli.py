"""The ``aerobat`` command line: parsing and printing only.

The work is done by :mod:`aerobat.analysis` (numbers), :mod:`aerobat.io` (results files) and
:mod:`aerobat.plots` (figures). Degrees and millimetres live here, at the edge (STYLE.md).

Bad input (unknown design, malformed design file, FDC out of bounds or malformed, a loop that
cannot close, an existing output file) prints one paragraph to stderr and exits with code
:data:`EXIT_BAD_INPUT`, never a traceback; click's own usage errors use the same code.
"""

from __future__ import annotations

import json
import math
import re
import signal
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console
from rich.markup import escape
from rich.table import Table

from aerobat import analysis
from aerobat.design import DesignError, load_design, shipped_designs
from aerobat.io import OutputExistsError, write_h5
from aerobat.linkage import LinkageError
from aerobat.units import deg_to_rad, m_to_mm, rad_to_deg

EXIT_BAD_INPUT = 2  # as click's usage errors

app = typer.Typer(
    name="aerobat",
    help="Simulate and analyse flapping-wing robots driven by kinetic sculptures (KS).",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_show_locals=False,
    # markdown: help paragraphs are re-flowed and "[assembly]", "[min, max]" stay literal
    rich_markup_mode="markdown",
)
linkage_app = typer.Typer(
    help="Solve the KS linkage of a design: one pose, or a whole crank revolution.",
    no_args_is_help=True,
    rich_markup_mode="markdown",
)
plot_app = typer.Typer(
    help="Figures of a design (PNG, or any format matplotlib writes, by the --out suffix).",
    no_args_is_help=True,
    rich_markup_mode="markdown",
)
app.add_typer(linkage_app, name="linkage")
app.add_typer(plot_app, name="plot")

DesignOpt = Annotated[
    str,
    typer.Option(
        "--design",
        "-d",
        metavar="NAME|PATH",
        help=f"Shipped design name ({', '.join(shipped_designs())}) or path of a design TOML file.",
        show_default=False,
    ),
]
FdcOpt = Annotated[
    list[str] | None,
    typer.Option(
        "--fdc",
        metavar="NAME=MM",
        help="Set one FDC length in mm, e.g. --fdc L3b=6.5; repeat for several. FDCs not set "
        "take their nominal length; every value must lie within the design's bounds.",
        show_default=False,
    ),
]
PointsOpt = Annotated[
    int,
    typer.Option(
        "--points", min=3, help="Samples per crank revolution (crank step 360°/N).", metavar="N"
    ),
]


class BadInput(ValueError):
    """A command-line value that is well-formed for click but not usable."""


def _console(stderr: bool = False) -> Console:
    # soft_wrap: no hard line breaks inside messages, so they stay one paragraph when piped
    return Console(stderr=stderr, soft_wrap=True, highlight=False)


def _fail(message: str) -> None:
    _console(stderr=True).print(f"[bold red]error:[/] {escape(message)}")
    raise typer.Exit(EXIT_BAD_INPUT)


@contextmanager
def _bad_input_exits(*more: type[Exception]) -> Iterator[None]:
    """Turn the errors a user can cause (and ``more``) into one paragraph on stderr, exit 2."""
    try:
        yield
    except OutputExistsError as err:
        _fail(f"{err.path} already exists; pass --force to overwrite it")
    except (DesignError, LinkageError, BadInput, OSError, *more) as err:
        _fail(str(err))


def _parse_fdc(items: list[str] | None) -> dict[str, float]:
    """``["L3b=6.5", ...]`` -> ``{"L3b": 6.5}`` (mm); raises BadInput."""
    out: dict[str, float] = {}
    for item in items or []:
        name, sep, value = item.partition("=")
        name, value = name.strip(), value.strip()
        try:
            mm = float(value)
        except ValueError:
            mm = math.nan
        if not sep or not name or not math.isfinite(mm):
            raise BadInput(
                f"--fdc {item!r} is not of the form NAME=MM with a finite length in mm "
                "(e.g. --fdc L3b=6.5)"
            )
        if name in out:
            raise BadInput(
                f"--fdc {name} is given twice ({out[name]:g} and {mm:g} mm); give it once"
            )
        out[name] = mm
    return out


def _wing(design: str, fdc: list[str] | None):
    """Load a design, build its linkages and resolve --fdc: (WingLinkages, fdc (m,) m)."""
    fdc_mm = _parse_fdc(fdc)
    wl = analysis.wing_linkages(load_design(design))
    return wl, wl.fdc_vector(fdc_mm)


def _print_json(obj: dict) -> None:
    typer.echo(json.dumps(obj, indent=2))


def _note(message: str) -> None:
    """A status line on stderr (stdout stays the command's result, e.g. pure JSON)."""
    _console(stderr=True).print(escape(message))


# ---------------------------------------------------------------------------------------------
# aerobat linkage ...


@linkage_app.command("solve")
def linkage_solve(
    design: DesignOpt,
    crank_deg: Annotated[
        float,
        typer.Option(
            "--crank-deg",
            metavar="DEG",
            help="Input crank angle, degrees from body +y (the KS x axis), on the design's "
            "branch (reached by continuation from its [assembly] angle).",
            show_default=False,
        ),
    ],
    fdc: FdcOpt = None,
    as_json: Annotated[
        bool, typer.Option("--json", help="Print one JSON object (SI units) instead of a table.")
    ] = False,
) -> None:
    """Assemble the linkage at one crank angle: link angles, shoulder and elbow, loop residual.

    JSON keys: design, crank_deg, angles_rad (every link angle of the rigid system, wrapped to
    (-pi, pi]), lengths_m (FDC lengths), shoulder_rad, elbow_rad, residual_m.
    """
    with _bad_input_exits():
        if not math.isfinite(crank_deg):
            raise BadInput(f"--crank-deg {crank_deg} is not a finite angle in degrees")
        wl, fdc_m = _wing(design, fdc)
        pose = analysis.solve_pose(wl, deg_to_rad(crank_deg), fdc_m)
    report = analysis.pose_report(pose, crank_deg=crank_deg)
    if as_json:
        _print_json(report)
        return
    table = Table(title=f"{report['design']} at crank {crank_deg:g}°")
    table.add_column("quantity")
    table.add_column("value", justify="right")
    table.add_column("", justify="right")
    for name, value in report["angles_rad"].items():
        table.add_row(f"angle {name}", f"{rad_to_deg(value):.4f} °", f"{value:.6f} rad")
    for name, value in report["lengths_m"].items():
        table.add_row(f"FDC {name}", f"{m_to_mm(value):.4f} mm", "")
    for key in ("shoulder", "elbow"):
        value = report[f"{key}_rad"]
        table.add_row(f"{key} angle", f"{rad_to_deg(value):.4f} °", f"{value:.6f} rad")
    table.add_row("loop residual", f"{report['residual_m']:.3e} m", "")
    _console().print(table)


@linkage_app.command("sweep")
def linkage_sweep(
    design: DesignOpt,
    fdc: FdcOpt = None,
    points: PointsOpt = analysis.SWEEP_POINTS,
    as_json: Annotated[
        bool,
        typer.Option("--json", help="Print the summary as one JSON object instead of a table."),
    ] = False,
    out: Annotated[
        Path | None,
        typer.Option(
            "--out",
            "-o",
            metavar="FILE.h5",
            help="Also write every sample to an HDF5 results file (SI units as dataset "
            "attributes; parent folders are created).",
            show_default=False,
        ),
    ] = None,
    force: Annotated[
        bool, typer.Option("--force", help="Overwrite an existing --out file.")
    ] = False,
) -> None:
    """Sweep one crank revolution from crank 0° and summarise the wing motion.

    JSON keys: design, points, max_residual_m, shoulder_deg and elbow_deg ([min, max] of the
    unwrapped angles, degrees), lengths_m. The --out file holds the crank angle, every
    coordinate, every joint, the humerus and radius end-effector paths, the shoulder and elbow
    angles and the loop residual.
    """
    with _bad_input_exits():
        if out is not None and out.exists() and not force:
            raise OutputExistsError(out)
        wl, fdc_m = _wing(design, fdc)
        sw = analysis.sweep_wing(wl, fdc_m, points=points)
        if out is not None:
            write_h5(out, *analysis.sweep_signals(sw), overwrite=force)
    summary = analysis.sweep_summary(sw)
    if as_json:
        _print_json(summary)
    else:
        table = Table(title=f"{summary['design']}: one crank revolution, {points} samples")
        table.add_column("quantity")
        table.add_column("min", justify="right")
        table.add_column("max", justify="right")
        table.add_column("range", justify="right")
        for key in ("shoulder", "elbow"):
            lo, hi = summary[f"{key}_deg"]
            table.add_row(f"{key} angle (°)", f"{lo:.2f}", f"{hi:.2f}", f"{hi - lo:.2f}")
        table.add_row("loop residual (m)", "", f"{summary['max_residual_m']:.3e}", "")
        _console().print(table)
    if out is not None:
        _note(f"wrote {out}")


# ---------------------------------------------------------------------------------------------
# aerobat plot ...

OutOpt = Annotated[
    Path,
    typer.Option(
        "--out",
        "-o",
        metavar="FILE.png",
        help="Figure file (overwritten; parent folders are created).",
        show_default=False,
    ),
]
DpiOpt = Annotated[int, typer.Option("--dpi", min=30, max=1200, help="Resolution, dots per inch.")]


@plot_app.command("wingbeat")
def plot_wingbeat(
    design: DesignOpt,
    out: OutOpt,
    fdc: FdcOpt = None,
    frames: Annotated[
        int,
        typer.Option(
            "--frames", min=2, max=16, help="Stick figures over the cycle, from the stroke's top."
        ),
    ] = 8,
    dpi: DpiOpt = 150,
) -> None:
    """The wingbeat cycle (seed Fig. 2C): the linkage at evenly spaced crank angles, downstroke
    and upstroke marked, and the shoulder and elbow angles over one revolution. Lengths in mm."""
    # imported here: matplotlib takes a second to load, which the linkage commands need not pay
    from aerobat.plots import save_figure, wingbeat_figure
    from aerobat.plots.common import FigureFormatError

    with _bad_input_exits(FigureFormatError):
        wl, fdc_m = _wing(design, fdc)
        sw = analysis.sweep_wing(wl, fdc_m)
        save_figure(wingbeat_figure(sw, frames=frames), out, dpi=dpi)
    _note(f"wrote {out}")


@plot_app.command("sensitivity")
def plot_sensitivity(
    design: DesignOpt,
    out: OutOpt,
    points: PointsOpt = analysis.SWEEP_POINTS,
    dpi: DpiOpt = 150,
) -> None:
    """FDC sensitivity (seed Fig. 2D): per FDC, the humerus (elbow) and radius (tip) end-effector
    paths over one revolution at the FDC's min, nominal and max length, others nominal. In mm."""
    from aerobat.plots import save_figure, sensitivity_figure
    from aerobat.plots.common import FigureFormatError

    with _bad_input_exits(FigureFormatError):
        wl = analysis.wing_linkages(load_design(design))
        cases = analysis.fdc_sensitivity(wl, points=points)
        save_figure(sensitivity_figure(cases), out, dpi=dpi)
    _note(f"wrote {out}")


@plot_app.command("flight")
def plot_flight(
    trajectory: Annotated[
        Path, typer.Argument(metavar="FILE.h5", help="A file written by aerobat simulate.")
    ],
    out: OutOpt,
    dpi: DpiOpt = 150,
) -> None:
    """The flight (seed Fig. 4/5): body position, velocity, pitch, wing angles and aero force
    over time, read from an `aerobat simulate` file."""
    from aerobat.flight import Trajectory
    from aerobat.plots.common import FigureFormatError, save_figure
    from aerobat.plots.flight import flight_figure

    with _bad_input_exits(FigureFormatError, KeyError, ValueError):
        if not trajectory.is_file():
            raise BadInput(f"{trajectory}: no such trajectory file")
        traj = Trajectory.load(trajectory)
        save_figure(flight_figure(traj), out, dpi=dpi)
    _note(f"wrote {out}")


def _floats(text: str | None, n: int, flag: str, unit: str) -> tuple[float, ...] | None:
    if text is None:
        return None
    try:
        values = tuple(float(v) for v in text.split(","))
    except ValueError:
        values = ()
    if len(values) != n or not all(math.isfinite(v) for v in values):
        raise BadInput(f"{flag} {text!r} needs {n} comma-separated finite numbers in {unit}")
    return values


#: settings keys and the simulate flags that set them (for error messages)
FLAG_OF_KEY = {
    "sim.t_end_s": "--t-end",
    "sim.dt_s": "--dt",
    "sim.pitch_deg": "--pitch-deg",
    "sim.save_every": "--save-every",
    "aero.wind_m_s": "--wind-ms",
    "control.flap_hz": "--flap-hz",
    "control.pitch_ref_deg": "--pitch-ref-deg",
    "control.kc_mm_per_deg": "--kc-mm-per-deg",
    "control.fdc_ref_mm": "--fdc",
}


def _name_flags(message: str) -> str:
    """An override error in the words of the command line: '--t-end (sim.t_end_s)'."""
    for key, flag in FLAG_OF_KEY.items():
        message = re.sub(
            rf"key '{re.escape(key)}[^']*' = (.*?): ", rf"{flag} \1 (settings key {key}): ", message
        )
    return message.replace("overrides: ", "")


@app.command("simulate")
def simulate_cmd(
    design: DesignOpt,
    out: Annotated[
        Path,
        typer.Option(
            "--out", "-o", metavar="FILE.h5", help="Trajectory file (HDF5).", show_default=False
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
        typer.Option("--pitch-deg", metavar="DEG", help="Initial pitch, nose up, deg [0]."),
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
            metavar="open|pitch",
            help="Constant l_ref, or the pitch stabiliser (seed eq. 22) [open].",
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
        float | None, typer.Option("--pitch-ref-deg", metavar="DEG", help="θ_y,ref, deg [33].")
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
    is still written, marked failed with the reason, and the command exits with code 1.
    """
    from rich.progress import Progress

    from aerobat.design.settings import load_settings
    from aerobat.flight import simulate

    with _bad_input_exits():
        if out.exists() and not force:
            raise OutputExistsError(out)
        if controller not in (None, "open", "pitch"):
            raise BadInput(f"--controller {controller!r}: use 'open' or 'pitch'")
        d = load_design(design)
        settings = load_settings(config)
        wind = _floats(wind_ms, 3, "--wind-ms", "m/s")
        kc_values = _floats(kc, len(d.fdcs), "--kc-mm-per-deg", "mm/deg")
        fdc_mm = _parse_fdc(fdc)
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
                    "save_every": save_every,
                    "gravity": False if no_gravity else None,
                },
                aero={"enabled": False if no_aero else None, "wind_m_s": wind},
                control=control,
            )
        except DesignError as err:
            raise BadInput(_name_flags(str(err))) from None
        with Progress(console=_console(stderr=True), transient=True) as bar:
            task = bar.add_task(f"simulating {d.name}", total=1.0)
            traj = simulate(d, settings, progress=lambda f: bar.update(task, completed=f))
        traj.save(out, overwrite=force)
    _note(
        f"wrote {out} ({traj.status}, {traj['t'][-1]:.3f} s simulated in {traj.wall_time_s:.1f} s)"
    )
    if not traj.ok:
        _console(stderr=True).print(f"[bold red]failed:[/] {escape(traj.reason)}")
        raise typer.Exit(1)


optimize_app = typer.Typer(
    help="Gait and pitch-gain optimisation (seed §IV-A, IV-B) with CMA-ES.",
    no_args_is_help=True,
    rich_markup_mode="markdown",
)
app.add_typer(optimize_app, name="optimize")

OutDirOpt = Annotated[
    Path,
    typer.Option(
        "--out",
        "-o",
        metavar="DIR",
        help="Folder for result.json, history.jsonl, checkpoint.pkl and best.h5 (created).",
        show_default=False,
    ),
]
ConfigOpt = Annotated[
    Path | None,
    typer.Option(
        "--config",
        metavar="FILE.toml",
        help="Settings file (see aerobat simulate).",
        show_default=False,
    ),
]
BudgetOpt = Annotated[int, typer.Option("--budget", min=2, metavar="N", help="Rollouts at most.")]
SeedOpt = Annotated[int, typer.Option("--seed", metavar="S", help="CMA-ES seed.")]
WorkersOpt = Annotated[
    int | None,
    typer.Option(
        "--workers",
        min=1,
        metavar="N",
        help="Local processes [all cores]; 1: serial.",
        show_default=False,
    ),
]
RayOpt = Annotated[
    str | None,
    typer.Option(
        "--ray",
        metavar="ADDR",
        help="Evaluate on Ray: 'auto', 'local' or an address (needs the optional ray package).",
        show_default=False,
    ),
]
ResumeOpt = Annotated[bool, typer.Option("--resume", help="Continue from DIR/checkpoint.pkl.")]
RefineOpt = Annotated[
    int,
    typer.Option(
        "--refine",
        min=0,
        metavar="N",
        help="Then N rollouts of a bounded local search (Powell) from the CMA-ES best.",
    ),
]


def _run_optimisation(
    problem, out: Path, budget: int, seed: int, workers, ray, resume, refine: int = 0
) -> dict:
    """CMA-ES with a progress bar; Ctrl-C stops after the last saved generation (exit 130)."""
    from rich.progress import BarColumn, Progress, TextColumn

    from aerobat.flight import simulate
    from aerobat.optimize import Budget, make_evaluator, run_cmaes
    from aerobat.optimize.cmaes import Interrupted

    evaluator = make_evaluator(workers, ray)
    columns = (TextColumn("{task.description}"), BarColumn(), TextColumn("{task.fields[info]}"))
    stop = {"asked": False}

    def on_sigint(signum, frame):
        # first Ctrl-C: finish this generation, save, stop; a second one stops at once
        stop["asked"] = True
        signal.signal(signal.SIGINT, signal.default_int_handler)

    previous = signal.signal(signal.SIGINT, on_sigint)
    try:
        with Progress(*columns, console=_console(stderr=True), transient=True) as bar:
            task = bar.add_task(f"optimising {problem.kind}", total=budget, info="")

            def show(p):
                bar.update(
                    task,
                    completed=p["evaluations"],
                    info=(
                        f"generation {p['generation']}, best {p['best_cost']:.4g}, "
                        f"{p['evaluations_per_s']:.1f} evals/s"
                    ),
                )

            result = run_cmaes(
                problem,
                evaluator,
                out,
                Budget(evaluations=budget, refine=refine),
                seed=seed,
                resume=resume,
                progress=show,
                should_stop=lambda: stop["asked"],
            )
    except (Interrupted, KeyboardInterrupt):
        _console(stderr=True).print(
            f"interrupted: the last full generation is saved in {out}/checkpoint.pkl; "
            "continue with --resume"
        )
        raise typer.Exit(130) from None
    finally:
        signal.signal(signal.SIGINT, previous)
        evaluator.close()
    best = simulate(problem.design, problem.settings(list(result["parameters"].values())))
    best.save(out / "best.h5", overwrite=True)
    return result


@optimize_app.command("gait")
def optimize_gait_cmd(
    design: DesignOpt,
    out: OutDirOpt,
    config: ConfigOpt = None,
    budget: BudgetOpt = 300,
    seed: SeedOpt = 1,
    workers: WorkersOpt = None,
    ray: RayOpt = None,
    resume: ResumeOpt = False,
    refine: RefineOpt = 0,
) -> None:
    """Seed eq. 21: the constant FDC references l_ref (within the design's bounds) and the
    initial pitch θ_y (0–60°) that minimise Σ (w1 Π·Π + w2 ẋ·ẋ) Δt over a 1-s rollout (the
    config's t_end) from rest in the seed's wind. Writes DIR/result.json (l_ref in mm, θ_y in
    deg), the history and the best rollout DIR/best.h5."""
    from aerobat.design.settings import load_settings
    from aerobat.optimize import gait_problem

    with _bad_input_exits():
        d = load_design(design)
        problem = gait_problem(
            str(design), load_settings(config).with_overrides(control={"controller": "open"})
        )
        del d
        result = _run_optimisation(problem, out, budget, seed, workers, ray, resume, refine)
    _print_json({k: result[k] for k in ("parameters", "cost", "evaluations", "wall_time_s")})


@optimize_app.command("pitch")
def optimize_pitch_cmd(
    design: DesignOpt,
    out: OutDirOpt,
    gait: Annotated[
        Path,
        typer.Option(
            "--gait",
            metavar="DIR/result.json",
            help="A gait result: its l_ref is l_ref,zp and its θ_y the initial pitch and θ_y,ref.",
            show_default=False,
        ),
    ],
    config: ConfigOpt = None,
    budget: BudgetOpt = 200,
    seed: SeedOpt = 1,
    workers: WorkersOpt = None,
    ray: RayOpt = None,
    resume: ResumeOpt = False,
    kc_bound: Annotated[
        float,
        typer.Option("--kc-bound-mm-per-deg", min=0.0, metavar="B", help="|K_c| bound, mm/deg."),
    ] = 1.0,
    refine: RefineOpt = 0,
) -> None:
    """Seed eq. 23: the pitch-stabiliser gains K_c (mm of FDC per degree of pitch error) that
    minimise the gait cost plus w3 (θ_y,ref − θ_y)², FDC references saturated to the bounds."""
    from aerobat.design.settings import load_settings
    from aerobat.optimize import pitch_problem

    with _bad_input_exits(KeyError, json.JSONDecodeError):
        if not gait.is_file():
            raise BadInput(f"--gait {gait}: no such result file (run aerobat optimize gait)")
        g = json.loads(gait.read_text())
        params = dict(g["parameters"])
        pitch = params.pop("pitch_deg")
        base = load_settings(config).with_overrides(
            control={"fdc_ref_mm": params, "pitch_ref_deg": pitch}, sim={"pitch_deg": pitch}
        )
        problem = pitch_problem(str(design), base, kc_bound)
        result = _run_optimisation(problem, out, budget, seed, workers, ray, resume, refine)
    _print_json({k: result[k] for k in ("parameters", "cost", "evaluations", "wall_time_s")})


@app.command("reproduce")
def reproduce_cmd(
    design: Annotated[
        str, typer.Option("--design", "-d", metavar="NAME|PATH", help="KS design.")
    ] = "mimic",
    out: Annotated[
        Path,
        typer.Option(
            "--out", "-o", metavar="DIR", help="Folder for the report, figures and results."
        ),
    ] = Path("results/reproduce"),
    quick: Annotated[
        bool,
        typer.Option("--quick", help="Small budgets (a smoke run of the same pipeline, minutes)."),
    ] = False,
    workers: WorkersOpt = None,
    ray: RayOpt = None,
    seed: SeedOpt = 1,
) -> None:
    """The seed's whole MIMIC pipeline: gait optimisation -> 4-s open-loop flight -> pitch-gain
    optimisation -> 4-s and 10-s closed-loop flights -> figures (seed Figs. 2C, 2D, 4, 5) ->
    DIR/report.md with the seed's numbers beside ours."""
    from aerobat.report import QUICK, Budgets, run_pipeline

    with _bad_input_exits():
        load_design(design)
        summary = run_pipeline(
            out, design, QUICK if quick else Budgets(), workers, ray, seed, log=_note
        )
    _note(f"wrote {out / 'report.md'} ({sum(summary['wall_time_s'].values()):.0f} s)")


def main() -> None:
    """Entry point of the ``aerobat`` script and ``python -m aerobat``."""
    app(prog_name="aerobat")
