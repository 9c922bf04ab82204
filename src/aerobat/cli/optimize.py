"""``aerobat optimize gait|pitch``: the seed's gait and pitch-gain problems with CMA-ES."""

from __future__ import annotations

import json
import shlex
from pathlib import Path
from typing import Annotated

import typer
from rich.markup import escape

from aerobat import limits
from aerobat.cli.common import (
    EXIT_MACHINE_FAULT,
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
from aerobat.design import digest, digest_matches, load_design
from aerobat.io import WriteError, check_output_folder
from aerobat.optimize.cmaes import (
    DEFAULT_ROLLOUTS,
    RESULT_FILE,
    RUN_FILE,
    RUN_FILES,
    RunFolderError,
    check_run_folder,
    read_run,
)
from aerobat.optimize.evaluators import RayAddressError, check_ray_address

app = typer.Typer(
    help="Gait and pitch-gain optimisation (seed §IV-A, IV-B) with CMA-ES.",
    no_args_is_help=True,
    rich_markup_mode="markdown",
)

BEST_FILE = "best.h5"
DEFAULT_SEED = 1


def _prepare(out: Path, resume: bool, force: bool, budget, seed, refine, kind: str, ray):
    """Check the run folder and the Ray address before any work (nothing is written yet);
    (budget, seed, refine): as given, the run's own on --resume, else the defaults
    (:data:`aerobat.optimize.cmaes.DEFAULT_ROLLOUTS`)."""
    check_output_folder(out, files=(*RUN_FILES, BEST_FILE))
    check_run_folder(out, resume, force)
    if ray:
        check_ray_address(ray)
    if resume:
        run = read_run(out)
        budget = run["budget"]["evaluations"] if budget is None else budget
        seed = run["seed"] if seed is None else seed
        refine = run["budget"]["refine"] if refine is None else refine
    budget = DEFAULT_ROLLOUTS[kind] if budget is None else budget
    refine = 0 if refine is None else refine
    limits.refuse_above(
        budget + refine,
        "MAX_ROLLOUTS",
        unit="rollouts",
        what=f"--budget {budget} and --refine {refine}",
        way_out="give a smaller --budget or --refine",
    )
    return budget, DEFAULT_SEED if seed is None else seed, refine


def _check_rollout(problem) -> None:
    """One rollout of the problem within the limits (aerobat.limits), before the pool starts:
    a rollout above them would fail in every worker, as a penalty."""
    from aerobat import sim as S
    from aerobat.design.settings import settings_from_dict
    from aerobat.flight import check_work

    # the base settings (their FDCs assemble: check_flaps); t_end, dt and save_every are the
    # same in every rollout
    base = settings_from_dict(problem.base, where="the run's settings")
    check_work(S.pack_model(load_design(problem.design), base))


def _run_optimisation(
    problem, out: Path, budget: int, seed: int, workers, ray, resume, force, refine, again
) -> dict:
    """CMA-ES with a progress bar. Ctrl-C or SIGTERM: the generation in hand is finished and
    saved, a second signal stops at once; the worker pool is shut down, and the command prints
    what was saved and ``again``, the command that continues the run (exit 130 or 143)."""
    from rich.progress import BarColumn, Progress, TextColumn

    from aerobat.optimize import Budget, EvaluatorError, make_evaluator, run_cmaes
    from aerobat.optimize.cmaes import Interrupted

    columns = (TextColumn("{task.description}"), BarColumn(), TextColumn("{task.fields[info]}"))
    with stop_signals() as stop:
        evaluator = None
        try:
            evaluator = make_evaluator(workers, ray)
            if stop.reason():  # a signal during the start-up: nothing computed, nothing to save
                raise Interrupted(f"{stop.reason()} before the first generation")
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
                    finish=lambda result: _write_best(problem, result, out),
                )
            evaluator.close()
        except (Interrupted, KeyboardInterrupt, EvaluatorError, WriteError) as why:
            if evaluator is not None:
                evaluator.close(cancel=True)
            failed = isinstance(why, EvaluatorError | WriteError)
            if (out / RUN_FILE).exists():
                then = f"continue with: {again}"
            else:  # nothing to resume: the same command without --resume
                then = f"start it again with: {again.removesuffix(' --resume')}"
            console(stderr=True).print(
                f"[bold yellow]{'failed' if failed else 'interrupted'}:[/] "
                f"{escape(str(why) or 'interrupted')}; saved in {escape(_saved(out))}; "
                f"{escape(then)}"
            )
            raise typer.Exit(EXIT_MACHINE_FAULT if failed else stop.exit_code) from None
        except BaseException:
            if evaluator is not None:
                evaluator.close(cancel=True)
            raise
        if stop.reason():  # the signal came after the last generation: the run is complete
            note(f"wrote {out / RESULT_FILE} (ok) and {out / BEST_FILE}")
            console(stderr=True).print(
                f"[bold yellow]interrupted:[/] {escape(stop.reason())} after the run finished; "
                f"its results in {escape(str(out))} are complete"
            )
            raise typer.Exit(stop.exit_code)
    return result


def _write_best(problem, result: dict, out: Path) -> None:
    """The best rollout, DIR/best.h5: written before result.json says ok (run_cmaes)."""
    from aerobat.flight import simulate

    best = simulate(problem.design, problem.settings(list(result["parameters"].values())))
    best.save(out / BEST_FILE, overwrite=True)


def _saved(out: Path) -> str:
    """What an interrupted run left in its folder, for the message: the files that are there."""
    from aerobat.optimize.cmaes import CHECKPOINT_ARRAYS, CHECKPOINT_FILE, HISTORY_FILE

    if not (out / RUN_FILE).exists():
        return f"{out}: nothing (the run had not started)"
    parts = [RUN_FILE]
    try:
        meta = json.loads((out / CHECKPOINT_FILE).read_text(encoding="utf-8"))
        done = f"generation {meta['generations']}, {meta['evaluations']} rollouts"
        if (out / CHECKPOINT_ARRAYS).exists():
            parts.append(f"checkpoint.json and .npz ({done})")
    except (OSError, ValueError, KeyError, TypeError):
        parts.append("no checkpoint (no generation finished)")
    if (out / HISTORY_FILE).exists():
        parts.append(HISTORY_FILE)
    try:
        result = json.loads((out / RESULT_FILE).read_text(encoding="utf-8"))
        parts.append(f"{RESULT_FILE} (status {result.get('status')}, the best so far)")
    except (OSError, ValueError, AttributeError):
        pass
    return f"{out}: {', '.join(parts)}"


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

    with bad_input_exits(RunFolderError, RayAddressError):
        # the design and the step are checked before the folder is touched
        check_flaps(load_design(design))
        problem = gait_problem(
            str(design), load_settings(config).with_overrides(control={"controller": "open"})
        )
        _check_rollout(problem)
        budget, seed, refine = _prepare(out, resume, force, budget, seed, refine, "gait", ray)
        again = _again("gait", design, out, config, _pool_flags(workers, ray))
        result = _run_optimisation(
            problem, out, budget, seed, workers, ray, resume, force, refine, again
        )
    print_json(
        {k: result.get(k) for k in ("parameters", "cost", "evaluations", "wall_time_s", "dt_s")}
    )


def read_gait_result(path: Path, design=None) -> tuple[dict[str, float], float]:
    """The l_ref (mm, by FDC) and θ_y (deg) of an ``aerobat optimize gait`` result file.

    With ``design`` (a :class:`aerobat.design.Design`), the result must be one of it: a value
    for each of its FDCs and none other, and, when the run's ``run.json`` lies beside the file,
    the same design (its :func:`aerobat.design.digest`, or the legacy one of a run folder
    written before).

    Raises
    ------
    BadInput
        Naming the file and what is missing or wrong in it.
    """
    import math

    from aerobat.files import input_problem

    why = input_problem(path, "result file")
    if why is not None:
        raise BadInput(f"--gait {why} (run aerobat optimize gait)")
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
    for name, v in params.items():
        # json reads NaN and Infinity, which are not JSON: a finite number or nothing
        if not isinstance(v, int | float) or isinstance(v, bool) or not math.isfinite(v):
            raise BadInput(
                f"--gait {path}: 'parameters.{name}' = {v!r}: the parameters must be numbers "
                "(mm and deg), and finite"
            )
    params = {k: float(v) for k, v in params.items()}
    pitch = params.pop("pitch_deg")
    if design is not None:
        fdcs = list(design.fdcs)
        if sorted(params) != sorted(fdcs):
            missing = [n for n in fdcs if n not in params]
            extra = [n for n in params if n not in fdcs]
            said = "; ".join(
                part
                for part in (
                    f"no value for {', '.join(missing)}" if missing else "",
                    f"values for {', '.join(extra)}, which design {design.name} has not"
                    if extra
                    else "",
                )
                if part
            )
            what = (
                f"a gait result of another design (it says {g.get('design')!r})"
                if extra
                else "an incomplete gait result"
            )
            raise BadInput(
                f"--gait {path}: {said} (design {design.name}'s FDCs: {', '.join(fdcs)}): "
                f"{what}; give a result of aerobat optimize gait --design {design.name}"
            )
        run_file = path.parent / RUN_FILE
        try:
            recorded = json.loads(run_file.read_text(encoding="utf-8"))["problem"]
            theirs = recorded["design_sha256"]
        except (OSError, ValueError, KeyError, TypeError):
            theirs = None
        ours = digest(design)
        if theirs is not None and not digest_matches(theirs, design):
            raise BadInput(
                f"--gait {path}: made for design {recorded.get('design')!r} (SHA-256 "
                f"{str(theirs)[:12]}… in {run_file}), not design {design.name} ({ours[:12]}…); "
                f"give a gait result of {design.name}"
            )
    return params, pitch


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

    with bad_input_exits(RunFolderError, RayAddressError):
        params, pitch = read_gait_result(gait, load_design(design))
        base = load_settings(config).with_overrides(
            control={"fdc_ref_mm": params, "pitch_ref_deg": pitch}, sim={"pitch_deg": pitch}
        )
        # the design and the step are checked before the folder is touched
        check_flaps(load_design(design), params)
        problem = pitch_problem(str(design), base, kc_bound, robust=robust)
        _check_rollout(problem)
        budget, seed, refine = _prepare(out, resume, force, budget, seed, refine, "pitch", ray)
        more = ["--gait", str(gait), "--kc-bound-mm-per-deg", repr(kc_bound)]
        more += ["--robust"] if robust else []
        more += _pool_flags(workers, ray)
        again = _again("pitch", design, out, config, more)
        result = _run_optimisation(
            problem, out, budget, seed, workers, ray, resume, force, refine, again
        )
    keys = ("parameters", "cost", "evaluations", "wall_time_s", "dt_s")
    print_json({**{k: result.get(k) for k in keys}, "cost_name": problem.cost_name})
