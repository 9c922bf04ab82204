"""``aerobat reproduce``: the seed's whole MIMIC pipeline and its report."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from aerobat.cli.common import (
    RayOpt,
    SeedOpt,
    WorkersOpt,
    bad_input_exits,
    note,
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

    with bad_input_exits():
        load_design(design)
        summary = run_pipeline(
            out, design, QUICK if quick else Budgets(), workers, ray, seed, log=note
        )
    note(f"wrote {out / 'report.md'} ({sum(summary['wall_time_s'].values()):.0f} s)")
