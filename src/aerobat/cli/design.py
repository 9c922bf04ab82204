"""``aerobat design``: a KS design before it flies: ``check`` it, take its wingbeat as a fit
target (``target``), fit a design's dimensions to a target (``fit``)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer
from rich.markup import escape
from rich.table import Table

from aerobat.cli import design_fit
from aerobat.cli.common import answer_no, bad_input_exits, console, print_json
from aerobat.design import shipped_designs

app = typer.Typer(
    help="Work on a KS design before it flies: check it, take its wingbeat as a fit target, "
    "fit a design's dimensions to a target.",
    no_args_is_help=True,
    rich_markup_mode="markdown",
)


def _fdcs(values: dict) -> str:
    return ", ".join(f"{n} = {v:g}" for n, v in values.items()) + " mm"


def _corner(r, values: dict) -> str:
    """An FDC setting by where each FDC sits in its bounds: 'l3b max, l3c nom, l8b min'."""
    words = []
    for n, v in values.items():
        f = r.fdcs[n]
        near = min(("min", "nominal", "max"), key=lambda k: abs(f[f"{k}_mm"] - v))
        word = {"min": "min", "nominal": "nom", "max": "max"}[near]
        words.append(f"{n} {word}" if abs(f[f"{near}_mm"] - v) < 1e-6 else f"{n} {v:g}")
    return ", ".join(words)


def _step(x: float | None) -> str:
    return "—" if x is None else f"{x:.3g} s"


@app.command("check")
def check_cmd(
    design: Annotated[
        str,
        typer.Argument(
            metavar="NAME|PATH",
            help=f"Shipped design name ({', '.join(shipped_designs())}) or path of a design "
            "TOML file.",
            show_default=False,
        ),
    ],
    config: Annotated[
        Path | None,
        typer.Option(
            "--config",
            metavar="FILE.toml",
            help="Settings file: the masses, planform and springs (rod overrides) the rods' "
            "modes depend on [defaults].",
            show_default=False,
        ),
    ] = None,
    as_json: Annotated[bool, typer.Option("--json", help="Print JSON instead of tables.")] = False,
) -> None:
    """Everything knowable about a design before it flies: a whole crank revolution at the
    nominal FDC lengths and at every low/nominal/high corner of the FDC bounds (3ⁿ), the
    smallest transmission angle of every loop and rod, every rod's stiffness and damping, the
    fastest mode it makes with the massed link it drives (Hz) and the largest RK4 step that mode
    allows, the step a flight takes by default, and a verdict (aerobat.check).

    Exit code 0 when the design is ok, 3 when it is not (the findings say why; stderr says
    ``no: …``), 2 for bad input (no such design, a malformed file).

    JSON keys: design, fdcs, corners_total, corners_ok, failed_corners, nominal_ok,
    min_transmission_deg, loops, rods (name, k_n_m, b_ns_m, mode_hz, zeta, max_dt_s, symmetry,
    crank_deg, fdc_mm), max_stable_dt_s, max_stable_dt_symmetric_s, auto_dt_s, step_margin,
    ok, findings, notes.
    """
    from aerobat.check import design_check
    from aerobat.design import load_design
    from aerobat.design.settings import load_settings

    with bad_input_exits():
        d = load_design(design)
        settings = load_settings(config)
    result = design_check(d, settings)
    if as_json:
        print_json(result.to_json())
    else:
        _print(result)
    if not result.ok:
        more = len(result.findings) - 1
        answer_no(
            f"design {result.design} is not ok: {result.findings[0]}"
            + (f" (and {more} more finding{'s' if more > 1 else ''})" if more > 0 else "")
        )


def _print(r) -> None:
    out = console()
    verdict = "[bold green]ok[/]" if r.ok else "[bold red]not ok[/]"
    out.print(f"design [bold]{escape(r.design)}[/]: {verdict}")
    nominal = "revolves" if r.nominal_ok else f"does not revolve ({escape(r.nominal_reason)})"
    nominal_mm = _fdcs({n: f["nominal_mm"] for n, f in r.fdcs.items()})
    out.print(
        f"assembly: the nominal FDCs ({escape(nominal_mm)}) {nominal}; {r.corners_ok} of "
        f"{r.corners_total} low/nominal/high corners revolve"
    )
    for c in r.failed_corners:
        out.print(f"  [red]fails[/] at {escape(_corner(r, c['fdc_mm']))}: {escape(c['reason'])}")
    if r.loops:
        table = Table(title="smallest transmission angle (over the revolutions that assemble)")
        for col in ("loop (closing joint)", "kind", "min (°)", "where"):
            table.add_column(col, justify="right" if "(°)" in col else "left")
        for lp in r.loops:
            table.add_row(
                f"{lp.name} ({lp.closes_at})",
                lp.kind,
                f"{lp.min_transmission_deg:.2f}",
                escape(f"crank {lp.crank_deg:.0f}°, {_corner(r, lp.fdc_mm)}"),
            )
        out.print(table)
    if r.rods:
        table = Table(title="rods: the fastest mode each makes with the massed link it drives")
        for col in ("rod", "k (N/m)", "b (N·s/m)", "mode (Hz)", "ζ", "motion", "max dt (s)"):
            table.add_column(col, justify="left" if col in ("rod", "motion") else "right")
        for rod in r.rods:
            table.add_row(
                rod.name,
                f"{rod.k_n_m:.3g}",
                f"{rod.b_ns_m:.3g}",
                f"{rod.mode_hz:.0f}",
                f"{rod.zeta:.2f}",
                "sym" if rod.symmetry == "symmetric" else "antisym",
                f"{rod.max_dt_s:.3g}",
            )
        out.print(table)
        for rod in r.rods:
            out.print(
                escape(
                    f"  {rod.name}: at crank {rod.crank_deg:.0f}° with "
                    f"{_corner(r, rod.fdc_mm)} ({rod.symmetry}: the body "
                    f"{'heaves and pitches' if rod.symmetry == 'symmetric' else 'rolls and yaws'}"
                    " against the wings)"
                )
            )
        out.print(
            f"step: every mode allows RK4 up to {_step(r.max_stable_dt_s)} (the symmetric ones "
            f"alone {_step(r.max_stable_dt_symmetric_s)}); a flight without --dt takes "
            f"{_step(r.auto_dt_s)} (the largest 1e-4/k s within the limit over the margin 1.25)"
        )
    for f in r.findings:
        out.print(f"[bold red]finding:[/] {escape(f)}")
    for n in r.notes:
        out.print(f"[yellow]note:[/] {escape(n)}")


app.command("target")(design_fit.target_cmd)
app.command("fit")(design_fit.fit_cmd)
