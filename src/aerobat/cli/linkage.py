"""``aerobat linkage solve|sweep``: the KS linkage of a design, one pose or a revolution."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Annotated

import typer
from rich.table import Table

from aerobat import analysis
from aerobat.cli.common import (
    BadInput,
    DesignOpt,
    FdcOpt,
    PointsOpt,
    bad_input_exits,
    console,
    note,
    print_json,
    wing,
)
from aerobat.io import check_output_path, write_h5
from aerobat.limits import check_points
from aerobat.units import deg_to_rad, m_to_mm, rad_to_deg

app = typer.Typer(
    help="Solve the KS linkage of a design: one pose, or a whole crank revolution.",
    no_args_is_help=True,
    rich_markup_mode="markdown",
)


@app.command("solve")
def linkage_solve(
    design: DesignOpt,
    crank_deg: Annotated[
        float,
        typer.Option(
            "--crank-deg",
            metavar="DEG",
            help="Input crank angle, degrees from body +y (the KS x axis), on the design's "
            "branch (reached by continuation from its [assembly] angle).",
            show_default=False,
        ),
    ],
    fdc: FdcOpt = None,
    as_json: Annotated[
        bool, typer.Option("--json", help="Print one JSON object (SI units) instead of a table.")
    ] = False,
) -> None:
    """Assemble the linkage at one crank angle: link angles, shoulder and elbow, loop residual.

    JSON keys: design, crank_deg, angles_rad (every link angle of the rigid system, wrapped to
    (-pi, pi]), lengths_m (FDC lengths), shoulder_rad, elbow_rad, residual_m.
    """
    with bad_input_exits():
        if not math.isfinite(crank_deg):
            raise BadInput(f"--crank-deg {crank_deg} is not a finite angle in degrees")
        wl, fdc_m = wing(design, fdc)
        # reduced to one turn in degrees, where fmod is exact; in radians 2π is not, and a large
        # angle would land on an arbitrary pose (1e20° is exactly 280° + a whole number of turns)
        pose = analysis.solve_pose(wl, deg_to_rad(math.fmod(crank_deg, 360.0)), fdc_m)
    report = analysis.pose_report(pose, crank_deg=crank_deg)
    if as_json:
        print_json(report)
        return
    table = Table(title=f"{report['design']} at crank {crank_deg:g}°")
    table.add_column("quantity")
    table.add_column("value", justify="right")
    table.add_column("", justify="right")
    for name, value in report["angles_rad"].items():
        table.add_row(f"angle {name}", f"{rad_to_deg(value):.4f} °", f"{value:.6f} rad")
    for name, value in report["lengths_m"].items():
        table.add_row(f"FDC {name}", f"{m_to_mm(value):.4f} mm", "")
    for key in ("shoulder", "elbow"):
        value = report[f"{key}_rad"]
        table.add_row(f"{key} angle", f"{rad_to_deg(value):.4f} °", f"{value:.6f} rad")
    table.add_row("loop residual", f"{report['residual_m']:.3e} m", "")
    console().print(table)


@app.command("sweep")
def linkage_sweep(
    design: DesignOpt,
    fdc: FdcOpt = None,
    points: PointsOpt = analysis.SWEEP_POINTS,
    as_json: Annotated[
        bool,
        typer.Option("--json", help="Print the summary as one JSON object instead of a table."),
    ] = False,
    out: Annotated[
        Path | None,
        typer.Option(
            "--out",
            "-o",
            metavar="FILE.h5",
            help="Also write every sample to an HDF5 results file (SI units as dataset "
            "attributes; parent folders are created).",
            show_default=False,
        ),
    ] = None,
    force: Annotated[
        bool, typer.Option("--force", help="Overwrite an existing --out file.")
    ] = False,
    compare: Annotated[
        str | None,
        typer.Option(
            "--compare",
            metavar="DESIGN",
            help="Also compare the wingbeat with another design's at its nominal FDCs: RMS of "
            "the shoulder and absolute radius angles after the best crank phase shift.",
            show_default=False,
        ),
    ] = None,
) -> None:
    """Sweep one crank revolution from crank 0° and summarise the wing motion.

    JSON keys: design, points, max_residual_m, shoulder_deg and elbow_deg ([min, max] of the
    unwrapped angles, degrees), lengths_m; with --compare, compare (reference, shift_deg,
    shoulder_rms_deg, radius_rms_deg, radius_swing_deg, reference_radius_swing_deg). The
    --out file holds the crank angle, every
    coordinate, every joint, the humerus and radius end-effector paths, the shoulder and elbow
    angles and the loop residual.
    """
    with bad_input_exits():
        check_points(points)
        if out is not None:
            check_output_path(out, overwrite=force)
        wl, fdc_m = wing(design, fdc)
        sw = analysis.sweep_wing(wl, fdc_m, points=points)
        if compare is not None:
            ref_wl, ref_fdc_m = wing(compare, None)
            ref = analysis.sweep_wing(ref_wl, ref_fdc_m, points=points)
        if out is not None:
            write_h5(out, *analysis.sweep_signals(sw), overwrite=force)
    summary = analysis.sweep_summary(sw)
    if compare is not None:
        summary["compare"] = analysis.compare_wingbeats(sw, ref)
    if as_json:
        print_json(summary)
    else:
        table = Table(title=f"{summary['design']}: one crank revolution, {points} samples")
        table.add_column("quantity")
        table.add_column("min", justify="right")
        table.add_column("max", justify="right")
        table.add_column("range", justify="right")
        for key in ("shoulder", "elbow"):
            lo, hi = summary[f"{key}_deg"]
            table.add_row(f"{key} angle (°)", f"{lo:.2f}", f"{hi:.2f}", f"{hi - lo:.2f}")
        table.add_row("loop residual (m)", "", f"{summary['max_residual_m']:.3e}", "")
        console().print(table)
        if compare is not None:
            c = summary["compare"]
            note(
                f"against {c['reference']} (crank shift {c['shift_deg']:.1f}°): shoulder "
                f"{c['shoulder_rms_deg']:.2f}° RMS, radius {c['radius_rms_deg']:.2f}° RMS; "
                f"radius swing {c['radius_swing_deg']:.1f}° ({c['reference']} "
                f"{c['reference_radius_swing_deg']:.1f}°)"
            )
    if out is not None:
        note(f"wrote {out}")
