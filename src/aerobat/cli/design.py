"""``aerobat design``: a KS design before it flies (its wingbeat as a target, fitting it)."""

from __future__ import annotations

import typer

from aerobat.cli import design_fit

app = typer.Typer(
    help="Work on a KS design before it flies: its wingbeat as a fit target, and fitting a "
    "design's dimensions to a target.",
    no_args_is_help=True,
)
app.command("target")(design_fit.target_cmd)
app.command("fit")(design_fit.fit_cmd)
