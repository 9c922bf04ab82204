"""``aerobat animate``: a flight from its HDF5 file, or the wingbeat of a design, as MP4 or GIF."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from aerobat import limits
from aerobat.cli.common import BadInput, FdcOpt, bad_input_exits, console, note, wing
from aerobat.files import input_problem
from aerobat.io import check_output_path


def _size(text: str | None, default: tuple[int, int]) -> tuple[int, int]:
    """--size WxH (or the default), multiples of 16, at least 160, within the pixel limit."""
    from aerobat.plots import animation as A

    if text is None:
        return default
    w, _, h = text.lower().partition("x")
    try:
        size = int(w), int(h)
    except ValueError:
        raise BadInput(f"--size {text!r} is not WIDTHxHEIGHT in pixels (e.g. 640x480)") from None
    if size[0] % 16 or size[1] % 16 or min(size) < 160:
        raise BadInput(
            f"--size {text}: width and height must be multiples of 16, at least 160 (e.g. "
            f"{A.SIZE_PX[0]}x{A.SIZE_PX[1]})"
        )
    limits.check_frame_size(*size, option="--size")
    return size


def animate_cmd(
    out: Annotated[
        Path,
        typer.Option(
            "--out",
            "-o",
            metavar="FILE.mp4|FILE.gif",
            help="Animation file, MP4 or GIF by the suffix (an existing one is replaced only with "
            "--force; parents are created).",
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
        float,
        typer.Option(
            "--fps",
            metavar="N",
            help=f"Frames per second of the video, {limits.MIN_FPS:g} to {limits.MAX_FPS:g}.",
        ),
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
    force: Annotated[
        bool, typer.Option("--force", help="Overwrite an existing --out file.")
    ] = False,
) -> None:
    """Animate a flight (`aerobat animate run.h5 --out run.mp4`): the body, both wings as their
    membranes on the humerus and radius, the trail, optionally the KS links and the cycle-mean
    aero force, with time, pitch and velocity overlaid. Or the wingbeat of a design alone
    (`aerobat animate --design mimic --crank-deg-step 5 --out wingbeat.gif`).

    A flight of T seconds gives round(T / speed × fps) frames and lasts T / speed seconds; at
    most aerobat.limits.MAX_FRAMES frames (and, for a GIF, held in memory until written, at
    most MAX_MEMORY_BYTES of them). MP4 needs the optional imageio-ffmpeg package
    (`pip install 'aerobat[anim]'`); GIF only Pillow. Nothing is written when the input is bad.
    """
    from rich.progress import Progress

    from aerobat import analysis
    from aerobat.plots import animation as A

    # every check before the progress bar starts (an error inside it began with a blank line)
    with bad_input_exits(A.AnimationError, KeyError, ValueError):
        fmt = A.check_animation_path(out)
        check_output_path(out, overwrite=force)
        if (trajectory is None) == (design is None):
            raise BadInput(
                "give either a trajectory FILE.h5 (a flight) or --design (the wingbeat alone)"
            )
        if design is None and fdc:
            raise BadInput("--fdc sets the wingbeat's FDC lengths: use it with --design")
        limits.check_fps(fps, "--fps")
        gif = fmt == "gif"
        if design is not None:
            size_px = _size(size, A.WINGBEAT_SIZE_PX)
            if not 0.0 < crank_deg_step <= 90.0:
                raise BadInput(f"--crank-deg-step {crank_deg_step:g}: use (0, 90] degrees")
            points = max(4, round(360.0 / crank_deg_step))
            limits.refuse_above(
                points,
                "MAX_SWEEP_POINTS",
                unit="crank samples",
                what=f"--crank-deg-step {crank_deg_step:g}",
                way_out=f"give a step of at least {360.0 / limits.MAX_SWEEP_POINTS:g}°",
            )
            limits.check_frames(
                points * cycles,
                *size_px,
                gif,
                what=f"--cycles {cycles} of {points} frames (--crank-deg-step {crank_deg_step:g})",
                way_out="give fewer --cycles or a larger --crank-deg-step",
            )
            wl, fdc_m = wing(design, fdc)
        else:
            from aerobat.flight import Trajectory

            A.check_view(view)
            size_px = _size(size, A.SIZE_PX)
            if not speed > 0:
                raise BadInput(
                    f"--speed {speed:g}: give a positive speed (simulated s per video s)"
                )
            why = input_problem(trajectory, "trajectory file")
            if why is not None:
                raise BadInput(why)
            traj = Trajectory.load(trajectory)
            frames = A.frame_count(traj["t"], fps, speed, t_start, t_end)
            window = traj["t"][-1] - traj["t"][0] if t_start is None and t_end is None else None
            span = f"the {window:g}-s flight" if window is not None else "the window"
            limits.check_frames(
                frames,
                *size_px,
                gif,
                what=f"--speed {speed:g} at --fps {fps:g} over {span}",
                way_out="give a larger --speed, a lower --fps or a shorter window (--t-start, "
                "--t-end)",
            )
        with Progress(console=console(stderr=True), transient=True) as bar:
            if design is not None:
                sw = analysis.sweep_wing(wl, fdc_m, points=points)
                task = bar.add_task(f"animating the wingbeat of {wl.design.name}", total=1.0)
                A.animate_wingbeat(
                    sw,
                    out,
                    fps=fps,
                    cycles=cycles,
                    size_px=size_px,
                    progress=lambda f: bar.update(task, completed=f),
                    overwrite=force,
                )
            else:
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
                    overwrite=force,
                )
    note(f"wrote {out}")
    if design is None and not traj.ok:
        console(stderr=True).print(f"note: the flight failed ({traj.reason})", markup=False)
