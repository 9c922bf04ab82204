"""What every ``aerobat`` command shares: options, input parsing, errors and printing.

Every command ends with one of the exit codes of :mod:`aerobat.outcome` (docs/reliability.md §0):
0 ok, 1 the machine's fault, 2 bad input, 3 the work ran and its answer is no, 130/143 a signal.

Bad input (unknown design, malformed design or config file, FDC out of bounds or malformed, a
loop that cannot close, an existing output file, an output path that cannot take a file, work
above a limit of :mod:`aerobat.limits`) prints one paragraph to stderr and exits with code
:data:`EXIT_BAD_INPUT`, never a traceback; click's own usage errors use the same code. The
machine's faults (a full disk, an I/O error, a write that fails once the checks passed:
:func:`aerobat.io.is_input_error` tells them apart) exit with :data:`EXIT_MACHINE_FAULT`.
Printed text never goes through rich's markup or emoji codes: echoed input stays as typed.
"""

from __future__ import annotations

import inspect
import json
import math
import re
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
from aerobat.design.settings import Settings
from aerobat.io import OutputExistsError, OutputPathError, is_input_error
from aerobat.limits import MAX_ROLLOUTS, MAX_SWEEP_POINTS, LimitError
from aerobat.linkage import LinkageError
from aerobat.optimize.cmaes import GAIT_ROLLOUTS, PITCH_ROLLOUTS
from aerobat.outcome import EXIT_ANSWER_NO as EXIT_ANSWER_NO
from aerobat.outcome import EXIT_BAD_INPUT as EXIT_BAD_INPUT
from aerobat.outcome import EXIT_MACHINE_FAULT as EXIT_MACHINE_FAULT
from aerobat.outcome import AnswerIsNo

# the signal handling lives in aerobat.signals (light, for the entry point); re-exported here
from aerobat.signals import STOP_SIGNALS as STOP_SIGNALS
from aerobat.signals import Interrupted as Interrupted
from aerobat.signals import StopRequest as StopRequest
from aerobat.signals import stop_signals as stop_signals

#: the settings every default a help text shows is read from (one home: aerobat.design.settings)
DEFAULTS = Settings()


def shown(value) -> str:
    """A default as a help text shows it: -2,0,0 or 33 or 0.01."""
    if isinstance(value, tuple | list):
        return ",".join(f"{v:g}" for v in value)
    return f"{value:g}"


def defaults_of(func) -> dict:
    """The keyword defaults of a library function, for the options that pass them on (one
    home: the function's signature)."""
    return {
        name: p.default
        for name, p in inspect.signature(func).parameters.items()
        if p.default is not inspect.Parameter.empty
    }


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


def _floats_are_finite() -> None:
    """Every float option refuses NaN and ±inf at parsing (exit 2), in one line that says so:
    ``Invalid value for '--q-pitch': Input should be a finite number``.

    NaN passes a range check (every comparison with it is false; pydantic's ``ge=0`` then says
    "should be greater than or equal to 0", which misleads), and ``inf`` passes ``min=0``: so
    ``--kc-bound-mm-per-deg inf`` reached the library and ±Infinity its run.json. No option of
    aerobat takes an infinite or undefined value; this checks them all in one place. typer
    from 0.2x parses numbers through pydantic TypeAdapters (``typer._adapters``), where a float
    gets ``allow_inf_nan=False`` (checked before the range); earlier typer parsed them through
    click's ``FloatParamType``, checked the same way.
    """
    try:
        from typer import _adapters
    except ImportError:  # click-based typer
        _adapters = None
    if _adapters is not None and hasattr(_adapters, "_build_number_adapter"):
        build = _adapters._build_number_adapter
        if getattr(build, "finite_only", False):
            return
        from pydantic import BeforeValidator, Field, TypeAdapter

        def build_finite(number_class, *, min, max, clamp):  # typer's keyword names
            if number_class is not float or clamp:
                return build(number_class, min=min, max=max, clamp=clamp)
            bounds = {"ge": min, "le": max}
            field = Field(allow_inf_nan=False, **{k: v for k, v in bounds.items() if v is not None})
            return TypeAdapter(Annotated[float, BeforeValidator(_finite_value), field])

        build_finite.finite_only = True
        _adapters._build_number_adapter = build_finite
        return
    import click  # typer before 0.2x: click's own float type

    convert = click.types.FloatParamType.convert
    if getattr(convert, "finite_only", False):
        return

    def convert_finite(self, value, param, ctx):
        number = convert(self, value, param, ctx)
        if isinstance(number, float) and not math.isfinite(number):
            self.fail(f"{value!r} is not a finite number", param, ctx)
        return number

    convert_finite.finite_only = True
    click.types.FloatParamType.convert = convert_finite


def _finite_value(value):
    """A float option's value, or the error that names it (``inf is not a finite number``)."""
    try:
        number = float(value)
    except (TypeError, ValueError):
        return value  # pydantic's own "not a valid number"
    if not math.isfinite(number):
        raise ValueError(f"{value} is not a finite number")
    return number


_floats_are_finite()


def _usage_errors_in_one_line() -> None:
    """A usage error (an option's value that does not parse, a missing option) is one line on
    stderr, ``error: Invalid value for '--q-pitch': … (aerobat synthesize kc --help)``, exit 2 —
    as every other bad input (the house rule), not typer's usage line and a boxed panel."""
    from typer import rich_utils

    if getattr(rich_utils.rich_format_error, "one_line", False):
        return

    def one_line(self) -> None:
        if self.__class__.__name__ == "NoArgsIsHelpError":  # typer's own: help was printed
            return
        ctx = getattr(self, "ctx", None)
        # pydantic's prefix of a validator's own message says nothing to a user
        text = " ".join(self.format_message().replace("Value error, ", "").split())
        if ctx is not None:
            text += f" (see {ctx.command_path} --help)"
        console(stderr=True).print(f"[bold red]error:[/] {escape(text)}")

    one_line.one_line = True
    rich_utils.rich_format_error = one_line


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
        help="Set one FDC length in mm, e.g. --fdc l3b=7.8 (mimic's FDCs: l3b, l3c, l8b, l10b; "
        "ks7's: L3b, …, as the design names them); repeat for several. FDCs not set take their "
        "nominal length; every value must lie within the design's bounds.",
        show_default=False,
    ),
]
PointsOpt = Annotated[
    int,
    typer.Option(
        "--points",
        min=3,
        help=f"Samples per crank revolution (crank step 360°/N), at most {MAX_SWEEP_POINTS}.",
        metavar="N",
    ),
]


class BadInput(ValueError):
    """A command-line value that is well-formed for click but not usable."""


def console(stderr: bool = False) -> Console:
    # soft_wrap: no hard line breaks inside messages, so they stay one paragraph when piped;
    # emoji off: echoed input such as "0:100:50" must not print as "0💯50"
    return Console(stderr=stderr, soft_wrap=True, highlight=False, emoji=False)


_usage_errors_in_one_line()


def fail(message: str) -> None:
    """Bad input: ``error: …`` on stderr, exit :data:`EXIT_BAD_INPUT`."""
    console(stderr=True).print(f"[bold red]error:[/] {escape(message)}")
    raise typer.Exit(EXIT_BAD_INPUT)


def machine_fault(message: str) -> None:
    """The machine's fault (a full disk, an I/O error): ``failed: …`` on stderr, exit
    :data:`EXIT_MACHINE_FAULT`."""
    console(stderr=True).print(f"[bold red]failed:[/] {escape(message)}")
    raise typer.Exit(EXIT_MACHINE_FAULT)


def answer_no(message: str) -> None:
    """The work ran and its answer is no (a design not ok, a flight that failed, no orbit):
    ``no: …`` on stderr in one line, exit :data:`EXIT_ANSWER_NO`."""
    console(stderr=True).print(f"[bold red]no:[/] {escape(message)}")
    raise typer.Exit(EXIT_ANSWER_NO)


def os_error_text(err: OSError) -> str:
    """An OSError in one line: ``path: No space left on device`` (not ``[Errno 28] …``)."""
    if type(err).__str__ is not OSError.__str__:  # WriteError and others word their own
        return str(err)
    where = f"{err.filename}: " if err.filename else ""
    return f"{where}{err.strerror or err}"


@contextmanager
def bad_input_exits(*more: type[Exception]) -> Iterator[None]:
    """Turn the errors a user can cause (and ``more``) into one paragraph on stderr, exit 2,
    the machine's faults (:func:`aerobat.io.is_input_error`) into one, exit 1, and an answer
    that is no (:class:`aerobat.outcome.AnswerIsNo`: a flight that failed inside an analysis,
    no periodic orbit) into one line, exit 3.

    ``more`` names input errors only: an analysis's failure is an :class:`AnswerIsNo` (a
    ``RuntimeError``), never bad input, so ``RuntimeError`` does not belong in it. An
    :class:`AnswerIsNo` is mapped first, whatever ``more`` holds.
    """
    try:
        yield
    except AnswerIsNo as err:
        answer_no(str(err))
    except OutputExistsError as err:
        fail(f"{err.path} already exists; pass --force to overwrite it")
    except OSError as err:
        (fail if is_input_error(err) else machine_fault)(os_error_text(err))
    except (DesignError, LinkageError, BadInput, OutputPathError, LimitError, *more) as err:
        text = str(err)
        fail(name_flags(text) if text.startswith("overrides: ") else text)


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
                "(e.g. --fdc l3b=7.8)"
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
        help="Figure file (an existing one is replaced only with --force; parent folders are "
        "created).",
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


def with_flags(message: str, flags: dict[str, str]) -> str:
    """A library message naming settings keys or parameters (``control.flap_hz``, ``beats``)
    in the words of the command line: each key followed by the flag that set it,
    ``--flap-hz (control.flap_hz)``; keys of ``flags`` only (the flags the user gave)."""
    for key, flag in flags.items():
        message = re.sub(rf"(?<![\w.-]){re.escape(key)}(?![\w])", f"{flag} ({key})", message)
    return message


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
        max=MAX_ROLLOUTS,
        metavar="N",
        help="CMA-ES rollouts at most (the last generation is trimmed to fit) [gait "
        f"{GAIT_ROLLOUTS}, pitch {PITCH_ROLLOUTS}]; with --resume the run's own, and a larger "
        "one extends the run.",
        show_default=False,
    ),
]
#: the seeds numpy's generator (and so CMA-ES) takes: 0 … 2³² − 1
SEED_MAX = 2**32 - 1
SeedOpt = Annotated[
    int,
    typer.Option("--seed", metavar="S", min=0, max=SEED_MAX, help=f"CMA-ES seed, 0 to {SEED_MAX}."),
]
RunSeedOpt = Annotated[
    int | None,
    typer.Option(
        "--seed",
        metavar="S",
        min=0,
        max=SEED_MAX,
        help=f"CMA-ES seed, 0 to {SEED_MAX} [1]; with --resume the run's own.",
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
        max=MAX_ROLLOUTS,
        metavar="N",
        help="Then at most N rollouts of a bounded local search (Powell) from the CMA-ES best "
        "[0]; with --resume the run's own.",
        show_default=False,
    ),
]
