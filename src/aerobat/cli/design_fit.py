"""``aerobat design target`` and ``aerobat design fit``: mechanism synthesis
(:mod:`aerobat.synthesis`: :func:`~aerobat.synthesis.wingbeat_target`,
:func:`~aerobat.synthesis.fit_design`)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer
from rich.table import Table

from aerobat import synthesis
from aerobat.cli.common import (
    DesignOpt,
    FdcOpt,
    answer_no,
    bad_input_exits,
    console,
    note,
    parse_fdc,
    print_json,
)

ForceOpt = Annotated[bool, typer.Option("--force", help="Overwrite an existing --out file.")]
JsonOpt = Annotated[bool, typer.Option("--json", help="Print JSON instead of a table.")]


def target_cmd(
    design: DesignOpt,
    out: Annotated[
        Path,
        typer.Option(
            "--out", "-o", metavar="FILE.json", help="Target file to write.", show_default=False
        ),
    ],
    points: Annotated[
        int,
        typer.Option(
            "--points",
            metavar="N",
            help=f"Samples per crank revolution (≥ {synthesis.MIN_TARGET_POINTS}).",
        ),
    ] = synthesis.TARGET_POINTS,
    fdc: FdcOpt = None,
    force: ForceOpt = False,
    as_json: JsonOpt = False,
) -> None:
    """Write a design's wingbeat as a fit target: the shoulder and elbow angle (the absolute
    radius angle is their sum) over one crank revolution from the design's reference crank
    angle, rods rigid, at nominal FDCs (or --fdc).

    The file (JSON; format in aerobat.synthesis.load_target) holds format, format_version,
    design, made_by, system, fdc_mm, points, crank0_deg, crank_deg, shoulder_deg, elbow_deg
    and radius_swing_deg. JSON keys printed: design, out, points, shoulder_deg and radius_deg
    ([min, max]), radius_swing_deg.
    """
    from aerobat.design import load_design
    from aerobat.io import check_output_path

    with bad_input_exits(synthesis.FitInputError):
        check_output_path(out, overwrite=force)
        d = load_design(design)
        target = synthesis.wingbeat_target(d, points=points, fdc_mm=parse_fdc(fdc))
        synthesis.write_target(target, out, overwrite=force)
    summary = {
        "design": target.design,
        "out": str(out),
        "points": target.n,
        "shoulder_deg": [float(target.shoulder_deg.min()), float(target.shoulder_deg.max())],
        "radius_deg": [float(target.radius_deg.min()), float(target.radius_deg.max())],
        "radius_swing_deg": target.radius_swing_deg,
    }
    if as_json:
        print_json(summary)
    else:
        lo, hi = summary["shoulder_deg"]
        rlo, rhi = summary["radius_deg"]
        note(
            f"wrote {out}: the {target.design} wingbeat, {target.n} samples; shoulder "
            f"{lo:.1f}° … {hi:.1f}°, radius {rlo:.1f}° … {rhi:.1f}° "
            f"(swing {target.radius_swing_deg:.1f}°)"
        )


def fit_cmd(
    template: Annotated[
        str,
        typer.Option(
            "--template",
            "-t",
            metavar="NAME|PATH",
            help="Design whose topology is kept and whose values are the start.",
            show_default=False,
        ),
    ],
    target: Annotated[
        Path,
        typer.Option(
            "--target",
            metavar="FILE.json",
            help="Wingbeat to fit to (aerobat design target).",
            show_default=False,
        ),
    ],
    out: Annotated[
        Path,
        typer.Option(
            "--out", "-o", metavar="FILE.toml", help="Fitted design to write.", show_default=False
        ),
    ],
    free: Annotated[
        list[str] | None,
        typer.Option(
            "--free",
            metavar="NAME",
            help="A free parameter: lengths.NAME, fdcs.NAME (bounds keep their ratios), "
            "stationary.JOINT[.y_mm|.z_mm], cranks.K.phase_deg (K ≥ 1), "
            "links.LINK.POINT.LENGTH (a direction), or a glob ('lengths.*'); repeat for "
            "several. Default: every length, FDC, stationary joint, crank phase and link shape "
            "but the wing's bones, the shoulder, the input crank and the cranks' lengths.",
            show_default=False,
        ),
    ] = None,
    seed: Annotated[int, typer.Option("--seed", metavar="S", help="Seed of the starts.")] = 0,
    budget: Annotated[
        int | None,
        typer.Option(
            "--budget",
            metavar="N",
            help="Objective evaluations (residuals and Jacobians) of all starts "
            f"[{synthesis.DEFAULT_BUDGET}].",
            show_default=False,
        ),
    ] = None,
    starts: Annotated[
        int | None,
        typer.Option(
            "--starts",
            metavar="N",
            help="Starts: the template's values, then perturbed draws "
            f"[{synthesis.DEFAULT_STARTS}].",
            show_default=False,
        ),
    ] = None,
    spread: Annotated[
        float | None,
        typer.Option(
            "--spread",
            metavar="F",
            help="How far the perturbed starts reach, as a fraction of each parameter's range "
            f"[{synthesis.DEFAULT_SPREAD:g}].",
            show_default=False,
        ),
    ] = None,
    min_radius_swing_deg: Annotated[
        float | None,
        typer.Option(
            "--min-radius-swing-deg",
            metavar="DEG",
            help="Also ask the absolute radius angle to swing at least this [no bound].",
            show_default=False,
        ),
    ] = None,
    force: ForceOpt = False,
    as_json: JsonOpt = False,
) -> None:
    """Fit a template design's dimensions so its wingbeat follows a target: least squares of
    the shoulder and absolute radius RMS after the best crank shift, every low/nominal/high
    FDC corner revolving, transmission ≥ 5° and rod levers ≥ 3.16 mm at every corner, the
    design's reference FDC lengths inside its bounds; multi-start, deterministic for a seed;
    every fitted number is written with its source. The design with the smallest combined
    RMS that meets every criterion is written (exit 0); when none does, nothing is written
    (exit 3: the answer is no).

    JSON keys: template, target, free, seed, budget, evaluations, ok, criteria,
    shoulder_rms_deg, radius_rms_deg, shift_deg, radius_swing_deg, corners_total, corners_ok,
    failed_corners, min_transmission_deg, min_transmission_at, min_rod_lever_mm,
    reference_inside_bounds, template_check (the same for the template), candidates, wall_s,
    out.
    """
    from aerobat.design import load_design
    from aerobat.io import check_output_path

    with bad_input_exits(synthesis.FitInputError):
        check_output_path(out, overwrite=force)
        design = load_design(template)
        wanted = synthesis.load_target(target)
        criteria = synthesis.Criteria(radius_swing_min_deg=min_radius_swing_deg)
        options = {
            "budget": synthesis.DEFAULT_BUDGET if budget is None else budget,
            "starts": synthesis.DEFAULT_STARTS if starts is None else starts,
            "spread": synthesis.DEFAULT_SPREAD if spread is None else spread,
        }
        synthesis.check_fit_options(**options, seed=seed)
        synthesis.select_parameters(design, free)  # names checked before the long work
        result = _fit(design, wanted, free, seed, criteria, options, target)
        if result.ok:
            synthesis.write_design(result, out, overwrite=force)
    summary = result.summary() | {"out": str(out) if result.ok else None}
    if as_json:
        print_json(summary)
    else:
        _print(summary, result)
    if result.ok:
        note(f"wrote {out}")
    else:
        check = result.check
        failed = [check.describe(k) for k, v in check.ok.items() if not v] if check else []
        why = ", ".join(failed) if failed else "no start gave a design that assembles"
        answer_no(
            f"no candidate meets every criterion ({why}); nothing written. "
            "Try more --budget or --starts, a smaller --spread, or other --free parameters."
        )


def _fit(design, wanted, free, seed, criteria, options, target_path):
    """The fit with a progress bar on stderr (on a terminal)."""
    from rich.progress import BarColumn, Progress, TextColumn

    err = console(stderr=True)
    columns = (TextColumn("{task.description}"), BarColumn(), TextColumn("{task.fields[info]}"))
    with Progress(*columns, console=err, transient=True, disable=not err.is_terminal) as bar:
        task = bar.add_task(f"fitting {design.name}", total=options["budget"], info="")

        def show(p):
            if p.phase == "fitting":
                cost = "" if p.best_cost is None else f", best {p.best_cost:.4g}"
                bar.update(
                    task,
                    completed=p.done,
                    info=f"start {p.start + 1}/{p.starts}{cost}",
                )
            else:
                bar.update(
                    task,
                    description=f"checking {design.name}",
                    completed=options["budget"],
                    info=f"candidate {min(p.done + 1, p.total)}/{p.total} with the solver",
                )

        provenance = (
            f"fitted by aerobat design fit to {Path(target_path).name} "
            f"(the {wanted.design} wingbeat; seed {seed})"
        )
        return synthesis.fit_design(
            design,
            wanted,
            free=free,
            seed=seed,
            criteria=criteria,
            progress=show,
            provenance=provenance,
            **options,
        )


def _print(s: dict, result) -> None:
    t = s["template_check"]
    table = Table(
        title=f"{s['template']} fitted to the {s['target']} wingbeat: "
        f"{len(s['free'])} free parameters, {s['evaluations']} evaluations, {s['wall_s']:.0f} s"
    )
    table.add_column("criterion")
    table.add_column("template", justify="right")
    table.add_column("fitted", justify="right")

    def lever(numbers):
        levers = [v["lever_mm"] for v in numbers["min_rod_lever_mm"].values() if v]
        return f"{min(levers):.2f} mm" if levers else "—"

    def mu(numbers):
        v = numbers["min_transmission_deg"]
        return "—" if v is None else f"{v:.2f}°"

    fitted = s if "shoulder_rms_deg" in s else None
    rows = [
        ("shoulder RMS", lambda n: f"{n['shoulder_rms_deg']:.2f}°"),
        ("radius RMS", lambda n: f"{n['radius_rms_deg']:.2f}°"),
        ("radius swing", lambda n: f"{n['radius_swing_deg']:.1f}°"),
        ("corners that revolve", lambda n: f"{n['corners_ok']}/{n['corners_total']}"),
        ("smallest transmission", mu),
        ("smallest rod lever", lever),
    ]
    for name, cell in rows:
        table.add_row(name, cell(t), cell(fitted) if fitted else "—")
    console().print(table)
    if result.check is not None:
        for key, met in result.check.ok.items():
            console().print(f"{'ok  ' if met else 'FAIL'} {result.check.describe(key)}")
