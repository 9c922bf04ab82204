"""``aerobat optimize gait|pitch``: the seed's gait and pitch-gain problems with CMA-ES."""

from __future__ import annotations

import json
import signal
from pathlib import Path
from typing import Annotated

import typer

from aerobat.cli.common import (
    BadInput,
    BudgetOpt,
    ConfigOpt,
    DesignOpt,
    OutDirOpt,
    RayOpt,
    RefineOpt,
    ResumeOpt,
    SeedOpt,
    WorkersOpt,
    bad_input_exits,
    console,
    print_json,
)
from aerobat.design import load_design

app = typer.Typer(
    help="Gait and pitch-gain optimisation (seed §IV-A, IV-B) with CMA-ES.",
    no_args_is_help=True,
    rich_markup_mode="markdown",
)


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
        with Progress(*columns, console=console(stderr=True), transient=True) as bar:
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
        console(stderr=True).print(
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


@app.command("gait")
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

    with bad_input_exits():
        d = load_design(design)
        problem = gait_problem(
            str(design), load_settings(config).with_overrides(control={"controller": "open"})
        )
        del d
        result = _run_optimisation(problem, out, budget, seed, workers, ray, resume, refine)
    print_json({k: result[k] for k in ("parameters", "cost", "evaluations", "wall_time_s")})


@app.command("pitch")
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

    with bad_input_exits(KeyError, json.JSONDecodeError):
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
    print_json({k: result[k] for k in ("parameters", "cost", "evaluations", "wall_time_s")})
