"""``aerobat plot wingbeat|sensitivity|flight``: figures of a design or a flight."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from aerobat import analysis
from aerobat.cli.common import (
    BadInput,
    DesignOpt,
    DpiOpt,
    FdcOpt,
    OutOpt,
    PointsOpt,
    bad_input_exits,
    note,
    wing,
)
from aerobat.design import load_design
from aerobat.files import input_problem
from aerobat.io import check_output_path
from aerobat.limits import check_points

app = typer.Typer(
    help="Figures of a design (PNG, or any format matplotlib writes, by the --out suffix).",
    no_args_is_help=True,
    rich_markup_mode="markdown",
)


def _check_out(out: Path, force: bool) -> None:
    """The figure's format (its suffix) and path, checked before any work; an existing file is
    replaced only with --force."""
    from aerobat.plots.common import check_figure_path

    check_figure_path(out, overwrite=force)
    check_output_path(out, overwrite=force)


ForceOpt = Annotated[bool, typer.Option("--force", help="Overwrite an existing --out file.")]


@app.command("wingbeat")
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
    force: ForceOpt = False,
) -> None:
    """The wingbeat cycle (seed Fig. 2C): the linkage at evenly spaced crank angles, downstroke
    and upstroke marked, and the shoulder and elbow angles over one revolution. Lengths in mm."""
    # imported here: matplotlib takes a second to load, which the linkage commands need not pay
    from aerobat.plots import save_figure, wingbeat_figure
    from aerobat.plots.common import FigureFormatError

    with bad_input_exits(FigureFormatError):
        _check_out(out, force)
        wl, fdc_m = wing(design, fdc)
        sw = analysis.sweep_wing(wl, fdc_m)
        save_figure(wingbeat_figure(sw, frames=frames), out, dpi=dpi, overwrite=force)
    note(f"wrote {out}")


@app.command("sensitivity")
def plot_sensitivity(
    design: DesignOpt,
    out: OutOpt,
    points: PointsOpt = analysis.SWEEP_POINTS,
    dpi: DpiOpt = 150,
    force: ForceOpt = False,
) -> None:
    """FDC sensitivity (seed Fig. 2D): per FDC, the humerus (elbow) and radius (tip) end-effector
    paths over one revolution at the FDC's min, nominal and max length, others nominal. In mm."""
    from aerobat.plots import save_figure, sensitivity_figure
    from aerobat.plots.common import FigureFormatError

    with bad_input_exits(FigureFormatError):
        check_points(points)
        _check_out(out, force)
        wl = analysis.wing_linkages(load_design(design))
        cases = analysis.fdc_sensitivity(wl, points=points)
        save_figure(sensitivity_figure(cases), out, dpi=dpi, overwrite=force)
    note(f"wrote {out}")


@app.command("flight")
def plot_flight(
    trajectory: Annotated[
        Path, typer.Argument(metavar="FILE.h5", help="A file written by aerobat simulate.")
    ],
    out: OutOpt,
    dpi: DpiOpt = 150,
    force: ForceOpt = False,
) -> None:
    """The flight (seed Fig. 4/5): body position, velocity, pitch, wing angles and aero force
    over time, read from an `aerobat simulate` file."""
    from aerobat.flight import Trajectory
    from aerobat.plots.common import FigureFormatError, save_figure
    from aerobat.plots.flight import flight_figure

    with bad_input_exits(FigureFormatError, KeyError, ValueError):
        why = input_problem(trajectory, "trajectory file")
        if why is not None:
            raise BadInput(why)
        _check_out(out, force)
        traj = Trajectory.load(trajectory)
        save_figure(flight_figure(traj), out, dpi=dpi, overwrite=force)
    note(f"wrote {out}")
