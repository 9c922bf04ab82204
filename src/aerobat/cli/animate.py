"""``aerobat animate``: a flight from its HDF5 file, or the wingbeat of a design, as MP4 or GIF."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from aerobat.cli.common import BadInput, FdcOpt, bad_input_exits, console, note, wing


def _size(text: str) -> tuple[int, int]:
    w, _, h = text.lower().partition("x")
    try:
        return int(w), int(h)
    except ValueError:
        raise BadInput(f"--size {text!r} is not WIDTHxHEIGHT in pixels (e.g. 640x480)") from None


def animate_cmd(
    out: Annotated[
        Path,
        typer.Option(
            "--out",
            "-o",
            metavar="FILE.mp4|FILE.gif",
            help="Animation file, MP4 or GIF by the suffix (overwritten; parents are created).",
            show_default=False,
        ),
    ],
    trajectory: Annotated[
        Path | None,
        typer.Argument(
            metavar="FILE.h5",
            help="A file written by aerobat simulate (or give --design for the wingbeat alone).",
            show_default=False,
        ),
    ] = None,
    fps: Annotated[
        float, typer.Option("--fps", metavar="N", help="Frames per second of the video.")
    ] = 25.0,
    speed: Annotated[
        float,
        typer.Option(
            "--speed",
            metavar="X",
            help="Simulated seconds per video second (0.25: four times slower than real time).",
        ),
    ] = 0.25,
    view: Annotated[
        str, typer.Option("--view", metavar="3d|side|front|top", help="Orthographic view.")
    ] = "3d",
    follow: Annotated[
        bool, typer.Option("--follow", help="Keep the body in the middle of the frame.")
    ] = False,
    forces: Annotated[
        bool,
        typer.Option("--forces", help="Draw the cycle-mean aero force and the weight as arrows."),
    ] = False,
    links: Annotated[bool, typer.Option("--links", help="Draw the KS links too.")] = False,
    t_start: Annotated[
        float | None,
        typer.Option("--t-start", metavar="S", help="Start of the window shown, s [start]."),
    ] = None,
    t_end: Annotated[
        float | None,
        typer.Option("--t-end", metavar="S", help="End of the window shown, s [end]."),
    ] = None,
    size: Annotated[
        str | None,
        typer.Option(
            "--size",
            metavar="WxH",
            help="Frame size in pixels, multiples of 16 [640x480; wingbeat 640x640].",
            show_default=False,
        ),
    ] = None,
    design: Annotated[
        str | None,
        typer.Option(
            "--design",
            "-d",
            metavar="NAME|PATH",
            help="Animate this design's wingbeat (seed Fig. 2C as motion) instead of a flight.",
            show_default=False,
        ),
    ] = None,
    fdc: FdcOpt = None,
    crank_deg_step: Annotated[
        float,
        typer.Option(
            "--crank-deg-step", metavar="DEG", help="Wingbeat: crank angle between frames."
        ),
    ] = 5.0,
    cycles: Annotated[
        int, typer.Option("--cycles", min=1, metavar="N", help="Wingbeat: revolutions shown.")
    ] = 1,
) -> None:
    """Animate a flight (`aerobat animate run.h5 --out run.mp4`): the body, both wings as their
    membranes on the humerus and radius, the trail, optionally the KS links and the cycle-mean
    aero force, with time, pitch and velocity overlaid. Or the wingbeat of a design alone
    (`aerobat animate --design mimic --crank-deg-step 5 --out wingbeat.gif`).

    A flight of T seconds gives round(T / speed × fps) frames and lasts T / speed seconds.
    MP4 needs the optional imageio-ffmpeg package (`pip install 'aerobat[anim]'`); GIF only
    Pillow. Nothing is written when the input is bad.
    """
    from rich.progress import Progress

    from aerobat import analysis
    from aerobat.plots import animation as A

    with bad_input_exits(A.AnimationError, KeyError, ValueError):
        A.check_animation_path(out)
        if (trajectory is None) == (design is None):
            raise BadInput(
                "give either a trajectory FILE.h5 (a flight) or --design (the wingbeat alone)"
            )
        if design is None and fdc:
            raise BadInput("--fdc sets the wingbeat's FDC lengths: use it with --design")
        with Progress(console=console(stderr=True), transient=True) as bar:
            if design is not None:
                size_px = A.check_size(_size(size) if size else A.WINGBEAT_SIZE_PX)
                if not 0.0 < crank_deg_step <= 90.0:
                    raise BadInput(f"--crank-deg-step {crank_deg_step:g}: use (0, 90] degrees")
                wl, fdc_m = wing(design, fdc)
                sw = analysis.sweep_wing(wl, fdc_m, points=max(4, round(360.0 / crank_deg_step)))
                task = bar.add_task(f"animating the wingbeat of {wl.design.name}", total=1.0)
                A.animate_wingbeat(
                    sw,
                    out,
                    fps=fps,
                    cycles=cycles,
                    size_px=size_px,
                    progress=lambda f: bar.update(task, completed=f),
                )
            else:
                from aerobat.flight import Trajectory

                A.check_view(view)
                size_px = A.check_size(_size(size) if size else A.SIZE_PX)
                if not trajectory.is_file():
                    raise BadInput(f"{trajectory}: no such trajectory file")
                try:
                    traj = Trajectory.load(trajectory)
                except OSError as err:
                    raise BadInput(f"{trajectory}: not an HDF5 trajectory file ({err})") from None
                task = bar.add_task(f"animating {trajectory.name}", total=1.0)
                A.animate_trajectory(
                    traj,
                    out,
                    fps=fps,
                    speed=speed,
                    view=view,
                    follow=follow,
                    forces=forces,
                    links=links,
                    t_start=t_start,
                    t_end=t_end,
                    size_px=size_px,
                    progress=lambda f: bar.update(task, completed=f),
                )
    note(f"wrote {out}")
    if design is None and not traj.ok:
        console(stderr=True).print(f"note: the flight failed ({traj.reason})", markup=False)
