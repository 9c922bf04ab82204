"""The ``aerobat`` command line: parsing and printing only, one module per command group.

The work is done by the library (:mod:`aerobat.analysis`, :mod:`aerobat.flight`,
:mod:`aerobat.loadcell`, :mod:`aerobat.optimize`, :mod:`aerobat.pipeline`, :mod:`aerobat.report`,
:mod:`aerobat.plots`) with the same Python API. Degrees and millimetres live here, at the edge
(STYLE.md). Bad input prints one paragraph to stderr and exits with code
:data:`EXIT_BAD_INPUT` (:mod:`aerobat.cli.common`).
"""

from __future__ import annotations

import sys

import typer

from aerobat.cli import (
    animate,
    linkage,
    loadcell,
    optimize,
    pipeline,
    plot,
    reproduce,
    simulate,
    stability,
    trim,
)
from aerobat.cli.common import EXIT_BAD_INPUT

app = typer.Typer(
    name="aerobat",
    help="Simulate and analyse flapping-wing robots driven by kinetic sculptures (KS).",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    # markdown: help paragraphs are re-flowed and "[assembly]", "[min, max]" stay literal
    rich_markup_mode="markdown",
)
app.add_typer(linkage.app, name="linkage")
app.add_typer(plot.app, name="plot")
app.command("simulate")(simulate.simulate_cmd)
app.command("animate")(animate.animate_cmd)
app.command("loadcell")(loadcell.loadcell_cmd)
app.command("trim")(trim.trim_cmd)
app.command("stability")(stability.stability_cmd)
app.add_typer(stability.app, name="synthesize")
app.add_typer(optimize.app, name="optimize")
app.command("pipeline")(pipeline.pipeline_cmd)
app.command("reproduce")(reproduce.reproduce_cmd)

__all__ = ["EXIT_BAD_INPUT", "app", "main"]


def main() -> None:
    """Entry point of the ``aerobat`` script and ``python -m aerobat``.

    ``simulate``, ``optimize``, ``pipeline`` and ``reproduce`` turn SIGINT and SIGTERM into a
    request to stop and save (:func:`aerobat.cli.common.stop_signals`). Elsewhere Ctrl-C
    interrupts at once; when it lands inside compiled code Python reports it as a
    ``SystemError`` chained to the ``KeyboardInterrupt``: that is an interruption, said in one
    line (exit 130), not a crash.
    """
    try:
        app(prog_name="aerobat")
    except SystemError as err:
        interrupt = _keyboard_interrupt(err)
        if interrupt is None:
            raise
        # a second signal's KeyboardInterrupt says why ("stopped at once by a second signal")
        print(str(interrupt) or "interrupted (Ctrl-C)", file=sys.stderr)
        raise SystemExit(130) from None
    except SystemExit as err:
        interrupt = _keyboard_interrupt(err)
        if err.code == 130 and interrupt is not None:  # typer's silent exit on Ctrl-C
            print(str(interrupt) or "interrupted (Ctrl-C)", file=sys.stderr)
        raise


def _keyboard_interrupt(err: BaseException) -> KeyboardInterrupt | None:
    """The KeyboardInterrupt down err's chain of causes, if there is one."""
    seen = set()
    while err is not None and id(err) not in seen:
        if isinstance(err, KeyboardInterrupt):
            return err
        seen.add(id(err))
        err = err.__cause__ or err.__context__
    return None
