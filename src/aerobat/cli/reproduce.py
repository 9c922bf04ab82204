"""``aerobat reproduce``: the seed's run — the MIMIC pipeline of a design with a reference."""

from __future__ import annotations

from typing import Annotated

import typer

from aerobat.cli.common import RayOpt, SeedOpt, WorkersOpt
from aerobat.cli.pipeline import ForceOpt, QuickOpt, ResumeOpt, run_command


def reproduce_cmd(
    design: Annotated[
        str,
        typer.Option(
            "--design",
            "-d",
            metavar="NAME|PATH",
            help="KS design with a [reference] table (the seed's: mimic).",
        ),
    ] = "mimic",
    out: Annotated[
        str,
        typer.Option(
            "--out", "-o", metavar="DIR", help="Folder for the report, figures and results."
        ),
    ] = "results/reproduce",
    quick: QuickOpt = False,
    workers: WorkersOpt = None,
    ray: RayOpt = None,
    seed: SeedOpt = 1,
    resume: ResumeOpt = False,
    force: ForceOpt = False,
) -> None:
    """The seed's whole MIMIC pipeline on the trimmed robot (`aerobat pipeline` of a design with
    a reference, mimic by default): the reference gait open loop and its trims -> gait
    optimisation -> 4-s open-loop flight and its Floquet multipliers -> pitch-gain optimisation
    and K_c synthesis -> 4-s and 10-s closed-loop flights and their multipliers -> figures
    (seed Figs. 2C, 2D, 4, 5; trim; multipliers) -> DIR/report.md with the seed's numbers
    beside ours. A design without a reference is refused: run `aerobat pipeline` on it."""
    run_command("reproduce", design, out, quick, None, workers, ray, seed, resume, force, True)
