"""``aerobat optimize gait|pitch``: the seed's gait and pitch-gain problems with CMA-ES."""

from __future__ import annotations

import json
import shlex
from pathlib import Path
from typing import Annotated

import typer
from rich.markup import escape

from aerobat.cli.common import (
    BadInput,
    BudgetOpt,
    ConfigOpt,
    DesignOpt,
    ForceOpt,
    OutDirOpt,
    RayOpt,
    RefineOpt,
    ResumeOpt,
    RunSeedOpt,
    WorkersOpt,
    bad_input_exits,
    check_flaps,
    console,
    note,
    print_json,
    stop_signals,
)
from aerobat.design import load_design
from aerobat.io import check_output_folder
from aerobat.optimize.cmaes import RUN_FILES, RunFolderError, check_run_folder, read_run

app = typer.Typer(
    help="Gait and pitch-gain optimisation (seed §IV-A, IV-B) with CMA-ES.",
    no_args_is_help=True,
    rich_markup_mode="markdown",
)

BEST_FILE = "best.h5"
DEFAULT_SEED = 1


def _prepare(out: Path, resume: bool, force: bool, budget, seed, refine, default: int):
    """Check the run folder before any work; (budget, seed, refine): as given, the run's own
    on --resume, else the defaults."""
    check_output_folder(out, files=(*RUN_FILES, BEST_FILE))
    check_run_folder(out, resume, force)
    if resume:
        run = read_run(out)
        budget = run["budget"]["evaluations"] if budget is None else budget
        seed = run["seed"] if seed is None else seed
        refine = run["budget"]["refine"] if refine is None else refine
    else:
        (out / BEST_FILE).unlink(missing_ok=True)
    return (
        default if budget is None else budget,
        DEFAULT_SEED if seed is None else seed,
        0 if refine is None else refine,
    )


def _run_optimisation(
    problem, out: Path, budget: int, seed: int, workers, ray, resume, force, refine, again
) -> dict:
    """CMA-ES with a progress bar. Ctrl-C or SIGTERM: the generation in hand is finished and
    saved, a second signal stops at once; the worker pool is shut down, and the command prints
    what was saved and ``again``, the command that continues the run (exit 130 or 143)."""
    from rich.progress import BarColumn, Progress, TextColumn

    from aerobat.flight import simulate
    from aerobat.optimize import Budget, EvaluatorError, make_evaluator, run_cmaes
    from aerobat.optimize.cmaes import Interrupted

    columns = (TextColumn("{task.description}"), BarColumn(), TextColumn("{task.fields[info]}"))
    with stop_signals() as stop:
        evaluator = None
        try:
            evaluator = make_evaluator(workers, ray)
            err = console(stderr=True)
            # a bar only on a terminal: piped into a log it would leave blank lines
            with Progress(
                *columns, console=err, transient=True, disable=not err.is_terminal
            ) as bar:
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
                    should_stop=stop.reason,
                    overwrite=force,
                    log=note,
                )
            evaluator.close()
        except (Interrupted, KeyboardInterrupt, EvaluatorError) as why:
            if evaluator is not None:
                evaluator.close(cancel=True)
            failed = isinstance(why, EvaluatorError)
            console(stderr=True).print(
                f"[bold yellow]{'failed' if failed else 'interrupted'}:[/] "
                f"{escape(str(why) or 'interrupted')}; saved in {escape(_saved(out))}; "
                f"continue with: {escape(again)}"
            )
            raise typer.Exit(1 if failed else stop.exit_code) from None
        best = simulate(problem.design, problem.settings(list(result["parameters"].values())))
        best.save(out / BEST_FILE, overwrite=True)
    return result


def _saved(out: Path) -> str:
    """What an interrupted run left in its folder, for the message."""
    from aerobat.optimize.cmaes import CHECKPOINT_FILE, RESULT_FILE, RUN_FILE

    if not (out / RUN_FILE).exists():
        return f"{out}: nothing (the run had not started)"
    try:
        meta = json.loads((out / CHECKPOINT_FILE).read_text(encoding="utf-8"))
        done = f"generation {meta['generations']}, {meta['evaluations']} rollouts"
    except (OSError, ValueError, KeyError):
        done = "no generation finished yet"
    result = ", result.json (status interrupted, the best so far)"
    return f"{out}: run.json, checkpoint.json and .npz ({done}), history.jsonl" + (
        result if (out / RESULT_FILE).exists() else ""
    )


def _pool_flags(workers: int | None, ray: str | None) -> list[str]:
    return [*(["--workers", str(workers)] if workers else []), *(["--ray", ray] if ray else [])]


def _again(kind: str, design: str, out: Path, config: Path | None, more=()) -> str:
    """The command that resumes a run (its budget and seed are the run's own)."""
    args = ["aerobat", "optimize", kind, "--design", str(design), *more]
    if config is not None:
        args += ["--config", str(config)]
    return shlex.join([*args, "--out", str(out), "--resume"])


@app.command("gait")
def optimize_gait_cmd(
    design: DesignOpt,
    out: OutDirOpt,
    config: ConfigOpt = None,
    budget: BudgetOpt = None,
    seed: RunSeedOpt = None,
    workers: WorkersOpt = None,
    ray: RayOpt = None,
    resume: ResumeOpt = False,
    refine: RefineOpt = None,
    force: ForceOpt = False,
) -> None:
    """Seed eq. 21: the constant FDC references l_ref (within the design's bounds) and the
    initial pitch θ_y (0–60°) that minimise Σ (w1 Π·Π + w2 ẋ·ẋ) Δt over a 1-s rollout (the
    config's t_end) from rest in the seed's wind. Writes DIR/result.json (l_ref in mm, θ_y in
    deg), the history and the best rollout DIR/best.h5."""
    from aerobat.design.settings import load_settings
    from aerobat.optimize import gait_problem

    with bad_input_exits(RunFolderError):
        budget, seed, refine = _prepare(out, resume, force, budget, seed, refine, 300)
        check_flaps(load_design(design))
        problem = gait_problem(
            str(design), load_settings(config).with_overrides(control={"controller": "open"})
        )
        again = _again("gait", design, out, config, _pool_flags(workers, ray))
        result = _run_optimisation(
            problem, out, budget, seed, workers, ray, resume, force, refine, again
        )
    print_json({k: result[k] for k in ("parameters", "cost", "evaluations", "wall_time_s")})


def read_gait_result(path: Path) -> tuple[dict[str, float], float]:
    """The l_ref (mm, by FDC) and θ_y (deg) of an ``aerobat optimize gait`` result file.

    Raises
    ------
    BadInput
        Naming the file and what is missing or wrong in it.
    """
    if not path.is_file():
        raise BadInput(f"--gait {path}: no such result file (run aerobat optimize gait)")
    try:
        g = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
        raise BadInput(f"--gait {path}: not a JSON result file ({err})") from None
    if not isinstance(g, dict) or g.get("kind", "gait") != "gait":
        kind = g.get("kind") if isinstance(g, dict) else type(g).__name__
        raise BadInput(f"--gait {path}: a {kind!r} result, not a gait result (optimize gait)")
    if g.get("status", "ok") != "ok":
        raise BadInput(
            f"--gait {path}: the gait run is {g.get('status')} ({g.get('reason', '')}); finish "
            "it with aerobat optimize gait --resume first"
        )
    params = g.get("parameters")
    if not isinstance(params, dict) or "pitch_deg" not in params:
        what = "'parameters'" if not isinstance(params, dict) else "'parameters.pitch_deg'"
        raise BadInput(f"--gait {path}: no {what}: not an aerobat optimize gait result.json")
    if not all(isinstance(v, int | float) for v in params.values()):
        raise BadInput(f"--gait {path}: 'parameters' must be numbers (mm and deg), got {params}")
    params = {k: float(v) for k, v in params.items()}
    return params, params.pop("pitch_deg")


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
    budget: BudgetOpt = None,
    seed: RunSeedOpt = None,
    workers: WorkersOpt = None,
    ray: RayOpt = None,
    resume: ResumeOpt = False,
    kc_bound: Annotated[
        float,
        typer.Option("--kc-bound-mm-per-deg", min=0.0, metavar="B", help="|K_c| bound, mm/deg."),
    ] = 1.0,
    refine: RefineOpt = None,
    force: ForceOpt = False,
    robust: Annotated[
        bool,
        typer.Option(
            "--robust",
            help="Score each gain by the mean of the seed's eq. 23 cost over the seed's start "
            "and the disturbed starts (pitch ±10°, a 3 rad/s pitch-rate kick: "
            "aerobat.disturbance), 4 rollouts per gain. Default: the seed's eq. 23 cost of "
            "its one start.",
        ),
    ] = False,
) -> None:
    """Seed eq. 23: the pitch-stabiliser gains K_c (mm of FDC per degree of pitch error) that
    minimise the gait cost plus w3 (θ_y,ref − θ_y)², FDC references saturated to the bounds.
    The cost (JSON key cost_name) is the seed's eq. 23 from its one start, or with --robust its
    mean over disturbed starts as well."""
    from aerobat.design.settings import load_settings
    from aerobat.optimize import pitch_problem

    with bad_input_exits(RunFolderError):
        params, pitch = read_gait_result(gait)
        budget, seed, refine = _prepare(out, resume, force, budget, seed, refine, 200)
        base = load_settings(config).with_overrides(
            control={"fdc_ref_mm": params, "pitch_ref_deg": pitch}, sim={"pitch_deg": pitch}
        )
        check_flaps(load_design(design), params)
        problem = pitch_problem(str(design), base, kc_bound, robust=robust)
        more = ["--gait", str(gait), "--kc-bound-mm-per-deg", repr(kc_bound)]
        more += ["--robust"] if robust else []
        more += _pool_flags(workers, ray)
        again = _again("pitch", design, out, config, more)
        result = _run_optimisation(
            problem, out, budget, seed, workers, ray, resume, force, refine, again
        )
    out_json = {k: result[k] for k in ("parameters", "cost", "evaluations", "wall_time_s")}
    print_json({**out_json, "cost_name": problem.cost_name})
