"""``aerobat reproduce``: the seed's whole MIMIC pipeline and its report."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Annotated

import typer

from aerobat.cli.common import (
    BadInput,
    RayOpt,
    SeedOpt,
    WorkersOpt,
    bad_input_exits,
    note,
    stop_signals,
)
from aerobat.design import load_design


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
        typer.Option(
            "--quick",
            help="A smoke run of every stage (about a minute): the seed's gait, no gait search, "
            "16 pitch-gain rollouts from the seed's K_c.",
        ),
    ] = False,
    workers: WorkersOpt = None,
    ray: RayOpt = None,
    seed: SeedOpt = 1,
    resume: Annotated[
        bool,
        typer.Option("--resume", help="Reuse the stages already in DIR; run the rest."),
    ] = False,
    force: Annotated[
        bool, typer.Option("--force", help="Run afresh into a DIR that holds results.")
    ] = False,
) -> None:
    """The seed's whole MIMIC pipeline on the trimmed robot: trim at the seed's gait -> gait
    optimisation -> 4-s open-loop flight and its Floquet multipliers -> pitch-gain optimisation
    and K_c synthesis -> 4-s and 10-s closed-loop flights and their multipliers -> figures
    (seed Figs. 2C, 2D, 4, 5; trim; multipliers) -> DIR/report.md with the seed's numbers
    beside ours."""
    from aerobat.io import check_output_folder
    from aerobat.report import QUICK, Budgets, PipelineInterrupted, clear_artefacts, run_pipeline

    with bad_input_exits():
        if resume and force:
            raise BadInput("--resume reuses DIR's stages and --force discards them: give one")
        if out.exists() and not out.is_dir():
            raise BadInput(f"--out {out} is a file; give a folder")
        if out.is_dir() and any(out.iterdir()) and not (resume or force):
            raise BadInput(
                f"--out {out} already holds results; --resume to continue them, --force to "
                "run afresh"
            )
        load_design(design)
        check_output_folder(out)
        if force and out.is_dir():
            clear_artefacts(out)
        start = time.perf_counter()
        with stop_signals() as stop:
            try:
                run_pipeline(
                    out,
                    design,
                    QUICK if quick else Budgets(),
                    workers,
                    ray,
                    seed,
                    log=note,
                    resume=resume,
                    should_stop=stop.reason,
                )
            except PipelineInterrupted as err:
                again = f"aerobat reproduce --design {design} --out {out} --resume"
                note(
                    f"{err}: the finished stages are saved in {out}; continue with: "
                    f"{again}{' --quick' if quick else ''}"
                )
                raise typer.Exit(stop.exit_code) from None
    note(f"wrote {out / 'report.md'} ({time.perf_counter() - start:.0f} s)")
