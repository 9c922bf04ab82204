"""What every ``aerobat`` command shares: options, input parsing, errors and printing.

Bad input (unknown design, malformed design or config file, FDC out of bounds or malformed, a
loop that cannot close, an existing output file, an output path that cannot take a file) prints
one paragraph to stderr and exits with code :data:`EXIT_BAD_INPUT`, never a traceback; click's
own usage errors use the same code.
"""

from __future__ import annotations

import json
import math
import re
import signal
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Annotated

import numpy as np
import typer
from rich.console import Console
from rich.markup import escape
from typer.core import TyperOption

from aerobat import analysis
from aerobat.design import Design, DesignError, load_design, shipped_designs
from aerobat.io import OutputExistsError, OutputPathError
from aerobat.linkage import LinkageError

EXIT_BAD_INPUT = 2  # as click's usage errors


def _flags_show_no_value_type() -> None:
    """Boolean flags as flags in ``--help`` (``--force``, not ``--force <bool>``), for every
    command and ``--help`` itself.

    typer's rich help panel (``rich_utils._print_options_panel``) prints each option's
    ``display_type_rich()``, which returns the value type ``<bool>`` for a flag too, although a
    flag takes no value; typer's plain help (``TyperOption.get_help_record``) leaves it out
    for flags. This does the same for the rich panel. A metavar on each flag would not reach
    ``--help``, which typer adds itself.
    """
    shown = TyperOption.display_type_rich

    def display_type_rich(self, ctx):
        return None if self.is_flag else shown(self, ctx)

    TyperOption.display_type_rich = display_type_rich


_flags_show_no_value_type()

DesignOpt = Annotated[
    str,
    typer.Option(
        "--design",
        "-d",
        metavar="NAME|PATH",
        help=f"Shipped design name ({', '.join(shipped_designs())}) or path of a design TOML file.",
        show_default=False,
    ),
]
FdcOpt = Annotated[
    list[str] | None,
    typer.Option(
        "--fdc",
        metavar="NAME=MM",
        help="Set one FDC length in mm, e.g. --fdc L3b=6.5; repeat for several. FDCs not set "
        "take their nominal length; every value must lie within the design's bounds.",
        show_default=False,
    ),
]
PointsOpt = Annotated[
    int,
    typer.Option(
        "--points", min=3, help="Samples per crank revolution (crank step 360°/N).", metavar="N"
    ),
]


class BadInput(ValueError):
    """A command-line value that is well-formed for click but not usable."""


def console(stderr: bool = False) -> Console:
    # soft_wrap: no hard line breaks inside messages, so they stay one paragraph when piped
    return Console(stderr=stderr, soft_wrap=True, highlight=False)


def fail(message: str) -> None:
    console(stderr=True).print(f"[bold red]error:[/] {escape(message)}")
    raise typer.Exit(EXIT_BAD_INPUT)


@contextmanager
def bad_input_exits(*more: type[Exception]) -> Iterator[None]:
    """Turn the errors a user can cause (and ``more``) into one paragraph on stderr, exit 2."""
    try:
        yield
    except OutputExistsError as err:
        fail(f"{err.path} already exists; pass --force to overwrite it")
    except (DesignError, LinkageError, BadInput, OutputPathError, OSError, *more) as err:
        fail(str(err))


#: the signals that ask a command to stop, with how the messages name them
STOP_SIGNALS = {signal.SIGINT: "SIGINT (Ctrl-C)", signal.SIGTERM: "SIGTERM"}


class StopRequest:
    """SIGINT (Ctrl-C) and SIGTERM, turned into a request to stop and save.

    The first signal is recorded: :meth:`reason` (the library's ``should_stop`` callback) then
    names it, and the command finishes the step in hand (a piece of a flight, a generation),
    saves what it computed and exits with :attr:`exit_code`. A second signal stops at once
    (``KeyboardInterrupt``): what was not saved by then is lost, the temporary files are not.
    """

    def __init__(self) -> None:
        self.signum: int | None = None

    def handle(self, signum: int, frame) -> None:
        if self.signum is not None:
            raise KeyboardInterrupt(f"stopped at once by a second signal, {STOP_SIGNALS[signum]}")
        self.signum = signum

    def reason(self) -> str | None:
        """``"interrupted by SIGINT (Ctrl-C)"`` once a signal came, else None."""
        return None if self.signum is None else f"interrupted by {STOP_SIGNALS[self.signum]}"

    @property
    def exit_code(self) -> int:
        """128 + the signal's number, as a shell reports a process the signal ended: 130 for
        SIGINT, 143 for SIGTERM."""
        return 128 + (self.signum or signal.SIGINT)


@contextmanager
def stop_signals() -> Iterator[StopRequest]:
    """Handle SIGINT and SIGTERM with a :class:`StopRequest` inside the block."""
    stop = StopRequest()
    previous = {s: signal.signal(s, stop.handle) for s in STOP_SIGNALS}
    try:
        yield stop
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)


def parse_fdc(items: list[str] | None) -> dict[str, float]:
    """``["L3b=6.5", ...]`` -> ``{"L3b": 6.5}`` (mm); raises BadInput."""
    out: dict[str, float] = {}
    for item in items or []:
        name, sep, value = item.partition("=")
        name, value = name.strip(), value.strip()
        try:
            mm = float(value)
        except ValueError:
            mm = math.nan
        if not sep or not name or not math.isfinite(mm):
            raise BadInput(
                f"--fdc {item!r} is not of the form NAME=MM with a finite length in mm "
                "(e.g. --fdc L3b=6.5)"
            )
        if name in out:
            raise BadInput(
                f"--fdc {name} is given twice ({out[name]:g} and {mm:g} mm); give it once"
            )
        out[name] = mm
    return out


def wing(design: str, fdc: list[str] | None):
    """Load a design, build its linkages and resolve --fdc: (WingLinkages, fdc (m,) m)."""
    fdc_mm = parse_fdc(fdc)
    wl = analysis.wing_linkages(load_design(design))
    return wl, wl.fdc_vector(fdc_mm)


#: a wing whose shoulder turns less than this over a crank revolution does not flap
MIN_FLAP_DEG = 1.0
#: crank samples of the check that a design flaps (the continuation between them still steps
#: by at most 2°, so a lock anywhere in the revolution is found)
FLAP_CHECK_POINTS = 36


def check_flaps(design: Design, fdc_mm: dict[str, float] | None = None) -> None:
    """Refuse, before a flight, a design that cannot flap at these FDC lengths (mm; missing ones
    nominal): its loops must close over a whole crank revolution and its shoulder must move.

    Raises
    ------
    BadInput
        Naming the loop and crank angle where the linkage locks, or the shoulder's range.
    """
    wl = analysis.wing_linkages(design)
    fdc_m = wl.fdc_vector(fdc_mm or {})
    try:
        sw = analysis.sweep_wing(wl, fdc_m, points=FLAP_CHECK_POINTS)
    except LinkageError as err:
        why = str(err).removeprefix(f"design {design.name}: ")
        raise BadInput(f"design {design.name} cannot flap: {why}") from None
    span_deg = math.degrees(float(np.ptp(sw.shoulder)))
    if span_deg < MIN_FLAP_DEG:
        raise BadInput(
            f"design {design.name} cannot flap: its shoulder turns {span_deg:.3g}° over a crank "
            f"revolution (less than {MIN_FLAP_DEG:g}°); check the crank and coupler lengths"
        )


def print_json(obj: dict) -> None:
    typer.echo(json.dumps(obj, indent=2))


def note(message: str) -> None:
    """A status line on stderr (stdout stays the command's result, e.g. pure JSON)."""
    console(stderr=True).print(escape(message))


OutOpt = Annotated[
    Path,
    typer.Option(
        "--out",
        "-o",
        metavar="FILE.png",
        help="Figure file (overwritten; parent folders are created).",
        show_default=False,
    ),
]
DpiOpt = Annotated[int, typer.Option("--dpi", min=30, max=1200, help="Resolution, dots per inch.")]


def floats(text: str | None, n: int, flag: str, unit: str) -> tuple[float, ...] | None:
    if text is None:
        return None
    try:
        values = tuple(float(v) for v in text.split(","))
    except ValueError:
        values = ()
    if len(values) != n or not all(math.isfinite(v) for v in values):
        raise BadInput(f"{flag} {text!r} needs {n} comma-separated finite numbers in {unit}")
    return values


#: settings keys and the simulate flags that set them (for error messages)
FLAG_OF_KEY = {
    "sim.t_end_s": "--t-end",
    "sim.dt_s": "--dt",
    "sim.pitch_deg": "--pitch-deg",
    "sim.roll_deg": "--roll-deg",
    "sim.yaw_rate_rad_s": "--yaw-rate",
    "sim.save_every": "--save-every",
    "aero.wind_m_s": "--wind-ms",
    "control.flap_hz": "--flap-hz",
    "control.pitch_ref_deg": "--pitch-ref-deg",
    "control.kc_mm_per_deg": "--kc-mm-per-deg",
    "control.fdc_ref_mm": "--fdc",
}


def name_flags(message: str) -> str:
    """An override error in the words of the command line: '--t-end (sim.t_end_s)'."""
    for key, flag in FLAG_OF_KEY.items():
        message = re.sub(
            rf"key '{re.escape(key)}[^']*' = (.*?): ", rf"{flag} \1 (settings key {key}): ", message
        )
    return message.replace("overrides: ", "")


OutDirOpt = Annotated[
    Path,
    typer.Option(
        "--out",
        "-o",
        metavar="DIR",
        help="Folder of the run: run.json, history.jsonl, checkpoint.json and .npz, result.json "
        "and best.h5 (created).",
        show_default=False,
    ),
]
ConfigOpt = Annotated[
    Path | None,
    typer.Option(
        "--config",
        metavar="FILE.toml",
        help="Settings file (see aerobat simulate).",
        show_default=False,
    ),
]
BudgetOpt = Annotated[
    int | None,
    typer.Option(
        "--budget",
        min=2,
        metavar="N",
        help="CMA-ES rollouts at most (the last generation is trimmed to fit) [gait 300, pitch "
        "200]; with --resume the run's own, and a larger one extends the run.",
        show_default=False,
    ),
]
SeedOpt = Annotated[int, typer.Option("--seed", metavar="S", help="CMA-ES seed.")]
RunSeedOpt = Annotated[
    int | None,
    typer.Option(
        "--seed",
        metavar="S",
        help="CMA-ES seed [1]; with --resume the run's own.",
        show_default=False,
    ),
]
ForceOpt = Annotated[
    bool,
    typer.Option(
        "--force", help="Start afresh in a folder that holds a run (its files are deleted)."
    ),
]
WorkersOpt = Annotated[
    int | None,
    typer.Option(
        "--workers",
        min=1,
        metavar="N",
        help="Local processes [all cores]; 1: serial.",
        show_default=False,
    ),
]
RayOpt = Annotated[
    str | None,
    typer.Option(
        "--ray",
        metavar="ADDR",
        help="Evaluate on Ray: 'auto', 'local' or an address (needs the optional ray package).",
        show_default=False,
    ),
]
ResumeOpt = Annotated[
    bool,
    typer.Option(
        "--resume",
        help="Continue the run in DIR from its last full generation; the design, config and "
        "options must be the run's (DIR/run.json).",
    ),
]
RefineOpt = Annotated[
    int | None,
    typer.Option(
        "--refine",
        min=0,
        metavar="N",
        help="Then at most N rollouts of a bounded local search (Powell) from the CMA-ES best "
        "[0]; with --resume the run's own.",
        show_default=False,
    ),
]
