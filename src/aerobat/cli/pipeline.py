"""``aerobat pipeline``: the MIMIC pipeline for any design, and its report."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Annotated

import typer

from aerobat.cli.common import (
    BadInput,
    ConfigOpt,
    RayOpt,
    SeedOpt,
    WorkersOpt,
    bad_input_exits,
    check_flaps,
    machine_fault,
    note,
    os_error_text,
    stop_signals,
)
from aerobat.io import is_input_error

OutOpt = Annotated[
    str | None,
    typer.Option(
        "--out",
        "-o",
        metavar="DIR",
        help="Folder for the report, figures and results [results/pipeline/NAME, NAME the "
        "design's name].",
        show_default=False,
    ),
]
QuickOpt = Annotated[
    bool,
    typer.Option(
        "--quick",
        help="A smoke run of every stage: a design with a [reference] flies its reference "
        "gait (no gait search) and starts the 8 pitch-gain rollouts at its K_c; a design "
        "without one searches its gait with 8 rollouts of 0.5 s from the middle of its box.",
    ),
]
ResumeOpt = Annotated[
    bool,
    typer.Option(
        "--resume",
        help="Reuse the stages in DIR whose key (design, settings, budgets, seed, the stages "
        "they read) matches; compute the rest; continue an interrupted optimisation.",
    ),
]
ForceOpt = Annotated[
    bool,
    typer.Option(
        "--force",
        help="Run afresh into a DIR that holds results: removes only the files the pipeline "
        "made (DIR/manifest.json), after every input is checked.",
    ),
]


def run_command(
    command: str,
    design: str,
    out: str | None,
    quick: bool,
    config: Path | None,
    workers: int | None,
    ray: str | None,
    seed: int,
    resume: bool,
    force: bool,
    need_reference: bool = False,
) -> None:
    """Parse, check every input, then run :func:`aerobat.pipeline.run_pipeline` (the work of
    ``aerobat pipeline`` and ``aerobat reproduce``)."""
    from aerobat.design import load_design
    from aerobat.design.settings import load_settings
    from aerobat.optimize.cmaes import RunFolderError
    from aerobat.optimize.evaluators import RayAddressError, check_ray_address
    from aerobat.pipeline import (
        Budgets,
        PipelineInputError,
        PipelineInterrupted,
        quick_budgets,
        run_pipeline,
    )
    from aerobat.stages import ManifestError

    with bad_input_exits(RunFolderError, ManifestError, PipelineInputError, RayAddressError):
        if resume and force:
            raise BadInput("--resume reuses DIR's stages and --force discards them: give one")
        if out is not None and out.strip() == "":
            raise BadInput("--out '' is empty; give a folder (e.g. --out results/run)")
        d = load_design(design)
        if need_reference and d.reference is None:
            raise BadInput(
                f"design {d.name} has no [reference] table: `aerobat {command}` is the seed's "
                "run of a design with a published result; run its pipeline with "
                f"`aerobat pipeline --design {design}`"
            )
        check_flaps(d)  # a design whose linkage locks is refused before anything is touched
        if d.reference is not None:
            check_flaps(d, d.reference.fdc_ref_mm)
        base = load_settings(config)
        if ray:
            check_ray_address(ray)  # an address that does not answer fails here, within 30 s
        folder = Path(out) if out is not None else Path("results") / "pipeline" / d.name
        start = time.perf_counter()
        again = f"aerobat {command} --design {design} --out {folder} --resume"
        again += (" --quick" if quick else "") + (f" --config {config}" if config else "")
        again += f" --seed {seed}" if seed != 1 else ""
        with stop_signals() as stop:
            try:
                run_pipeline(
                    folder,
                    design,
                    quick_budgets(d) if quick else Budgets(),
                    workers,
                    ray,
                    seed,
                    base=base,
                    log=note,
                    resume=resume,
                    force=force,
                    should_stop=stop.reason,
                )
            except PipelineInterrupted as err:
                note(f"{err}: the finished stages are saved in {folder}; continue with: {again}")
                raise typer.Exit(stop.exit_code) from None
            except OSError as err:  # a full disk, an I/O error: what was kept, and the way on
                if is_input_error(err):
                    raise
                machine_fault(
                    f"{os_error_text(err)}; the stages finished before it are saved in {folder} "
                    f"(listed in its manifest.json): free some space, then continue with: {again}"
                )
    note(f"wrote {folder / 'report.md'} ({time.perf_counter() - start:.0f} s)")


def pipeline_cmd(
    design: Annotated[
        str,
        typer.Option(
            "--design",
            "-d",
            metavar="NAME|PATH",
            help="KS design: a shipped name or the path of a design TOML file.",
            show_default=False,
        ),
    ],
    out: OutOpt = None,
    quick: QuickOpt = False,
    config: ConfigOpt = None,
    workers: WorkersOpt = None,
    ray: RayOpt = None,
    seed: SeedOpt = 1,
    resume: ResumeOpt = False,
    force: ForceOpt = False,
) -> None:
    """The MIMIC pipeline for any design, with any number of FDCs: gait optimisation -> 4-s
    open-loop flight, its Floquet multipliers and drift -> pitch-gain optimisation and K_c
    synthesis -> 4-s and 10-s closed-loop flights and their multipliers -> trim curves ->
    figures -> DIR/report.md. A design with a [reference] table first flies its reference gait
    and trims it, and the report shows the reference's numbers beside ours."""
    run_command("pipeline", design, out, quick, config, workers, ray, seed, resume, force)
