"""The ``aerobat`` command line: parsing and printing only, one module per command group.

The work is done by the library (:mod:`aerobat.analysis`, :mod:`aerobat.flight`,
:mod:`aerobat.loadcell`, :mod:`aerobat.optimize`, :mod:`aerobat.pipeline`, :mod:`aerobat.report`,
:mod:`aerobat.plots`) with the same Python API. Degrees and millimetres live here, at the edge
(STYLE.md).

Every command ends with one exit code of the scheme of :mod:`aerobat.outcome`
(docs/reliability.md §0), shown in ``aerobat --help`` (:data:`EXIT_CODES_HELP`):

====  ======================================================================================
code  meaning
====  ======================================================================================
0     ok
1     the machine's fault (:data:`EXIT_MACHINE_FAULT`): a full disk, an I/O error, an
      internal error (with its traceback)
2     bad input (:data:`EXIT_BAD_INPUT`): one paragraph on stderr, ``error: …``, before any
      work
3     the work ran and its answer is no (:data:`EXIT_ANSWER_NO`): one line, ``no: …`` — a
      design check not ok, a flight that failed, no periodic orbit, no stabilising gain
130   interrupted by Ctrl-C; 143 terminated by SIGTERM
141   the reader of the output closed it (``aerobat … | head -1``; as the shell's SIGPIPE)
====  ======================================================================================

:mod:`aerobat.cli.common` (``bad_input_exits``, ``answer_no``) applies it in every command.
"""

from __future__ import annotations

import signal
import sys

import typer

from aerobat.cli import (
    animate,
    design,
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
from aerobat.cli.common import EXIT_ANSWER_NO, EXIT_BAD_INPUT, EXIT_MACHINE_FAULT
from aerobat.outcome import EXIT_PIPE_CLOSED, AnswerIsNo
from aerobat.signals import STOP_SIGNALS, exit_code

#: the exit codes, as ``aerobat --help`` ends (markdown: one paragraph)
EXIT_CODES_HELP = (
    "Exit codes: 0 ok; "
    f"{EXIT_MACHINE_FAULT} the machine's fault (a full disk, an I/O error, an internal error); "
    f"{EXIT_BAD_INPUT} bad input, refused before any work; "
    f"{EXIT_ANSWER_NO} the work ran and its answer is no (a design check not ok, a failed "
    "flight, no periodic orbit or stabilising gain); "
    "130/143 interrupted by Ctrl-C/SIGTERM; 141 the output's reader closed it "
    "(docs/reliability.md)."
)

app = typer.Typer(
    name="aerobat",
    help="Simulate and analyse flapping-wing robots driven by kinetic sculptures (KS).",
    epilog=EXIT_CODES_HELP,
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    # markdown: help paragraphs are re-flowed and "[assembly]", "[min, max]" stay literal
    rich_markup_mode="markdown",
)
app.add_typer(design.app, name="design")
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

__all__ = [
    "EXIT_ANSWER_NO",
    "EXIT_BAD_INPUT",
    "EXIT_MACHINE_FAULT",
    "EXIT_PIPE_CLOSED",
    "app",
    "main",
]


def main() -> None:
    """Run the command line (the ``aerobat`` script and ``python -m aerobat`` start here through
    :func:`aerobat.__main__.main`, which handles the signals from the first moment).

    ``simulate``, ``optimize``, ``pipeline`` and ``reproduce`` turn SIGINT and SIGTERM into a
    request to stop and save (:func:`aerobat.signals.stop_signals`). Elsewhere a signal stops at
    once (:class:`aerobat.signals.Interrupted`, a ``KeyboardInterrupt``); when Ctrl-C lands inside
    compiled code Python reports it as a ``SystemError`` chained to the ``KeyboardInterrupt``.
    Either way: one line saying what stopped it and what had been written, exit 128 + the
    signal (130, 143), never a traceback. Memory exhaustion, which the limits of
    :mod:`aerobat.limits` are there to prevent, is one line too, exit 1. An answer that is no
    (:class:`aerobat.outcome.AnswerIsNo`) that a command let through is one line, exit 3.
    """
    try:
        app(prog_name="aerobat")
    except KeyboardInterrupt as err:  # before click's own handling: while typer builds the app
        _stopped(err)
    except SystemError as err:
        interrupt = _keyboard_interrupt(err)
        if interrupt is None:
            raise
        _stopped(interrupt)
    except SystemExit as err:
        interrupt = _keyboard_interrupt(err)
        if err.code == 130 and interrupt is not None:  # typer's silent exit on Ctrl-C
            _stopped(interrupt)
        if err.code == EXIT_MACHINE_FAULT and (
            _in_chain(err, BrokenPipeError) is not None or _stdout_closed()
        ):
            print(
                "stopped: the reader of the output closed it (a pipe into head?); what the "
                "command wrote to files before is complete",
                file=sys.stderr,
            )
            raise SystemExit(EXIT_PIPE_CLOSED) from None
        raise
    except MemoryError:
        print(
            "failed: out of memory (a MemoryError); ask for less work (see aerobat.limits and "
            "docs/reliability.md) or free some memory",
            file=sys.stderr,
        )
        raise SystemExit(EXIT_MACHINE_FAULT) from None
    except AnswerIsNo as err:  # every command maps it itself (bad_input_exits): the net below
        print(f"no: {' '.join(str(err).split())}", file=sys.stderr)
        raise SystemExit(EXIT_ANSWER_NO) from None


def _stopped(interrupt: KeyboardInterrupt) -> None:
    """One line for a stop at once by a signal, and its exit code (raises SystemExit)."""
    from aerobat.io import written

    signum = getattr(interrupt, "signum", signal.SIGINT)
    why = str(interrupt) or f"interrupted by {STOP_SIGNALS[signal.SIGINT]}"
    files = written()
    kept = (
        f"; written before it, complete: {', '.join(map(str, files))}"
        if files
        else "; nothing was written"
    )
    print(f"interrupted: {why}, stopped at once{kept}", file=sys.stderr)
    raise SystemExit(exit_code(signum)) from None


def _stdout_closed() -> bool:
    """Whether standard output is a pipe whose reader has gone (POLLERR on its write end)."""
    import select

    try:
        poll = select.poll()
        poll.register(sys.__stdout__.fileno(), select.POLLERR)
        return any(event & select.POLLERR for _, event in poll.poll(0))
    except (AttributeError, OSError, ValueError):
        return False


def _in_chain(err: BaseException, kind: type) -> BaseException | None:
    """The exception of ``kind`` down err's chain of causes, if there is one."""
    seen = set()
    while err is not None and id(err) not in seen:
        if isinstance(err, kind):
            return err
        seen.add(id(err))
        err = err.__cause__ or err.__context__
    return None


def _keyboard_interrupt(err: BaseException) -> KeyboardInterrupt | None:
    """The KeyboardInterrupt down err's chain of causes, if there is one."""
    return _in_chain(err, KeyboardInterrupt)
