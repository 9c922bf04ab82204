"""One exit-code scheme for every command (aerobat.outcome, docs/reliability.md §0): 0 ok, 1 the
machine's fault, 2 bad input refused before any work, 3 the work ran and its answer is no,
130/143 a signal.

A 3 is an answer about the robot: a design check not ok, a flight that failed (here a rod
allowed to stretch 10 µm only, so every flight of mimic fails within its first wingbeats),
a settling or clamped run that failed inside an analysis. It used to be 1 (as a full disk) or,
inside an analysis, 2 (as a typo), with "error: …". The machine's faults keep 1
(tests/test_reliability_faults.py), bad input keeps 2 (tests/test_reliability_inputs.py)."""

from __future__ import annotations

import errno
import os
import tomllib
from pathlib import Path

import pytest
import typer
from typer.testing import CliRunner

import aerobat.cli as cli
from aerobat.cli import EXIT_ANSWER_NO, EXIT_BAD_INPUT, EXIT_MACHINE_FAULT, app
from aerobat.cli.common import bad_input_exits
from aerobat.design import DesignError
from aerobat.floquet import FloquetError
from aerobat.linkage import LinkageError
from aerobat.outcome import AnswerIsNo, FlightFailed, NotStabilisable
from aerobat.synthesis import dump_design_toml

runner = CliRunner()
NEW_USER = Path(__file__).parent / "data" / "designs" / "new_user_two_fourbars.toml"
#: the message of a flight that fails by the stretch limit of STIFF
ROD_STRETCHED = "a rod stretched past the stretch limit"


def invoke(*args: str):
    return runner.invoke(app, list(args), prog_name="aerobat")


def one_answer_no(result, *words: str) -> None:
    """Exit 3 with one line on stderr, ``no: …``, holding ``words``: no traceback, no
    ``error:`` (the input was valid)."""
    assert result.exit_code == EXIT_ANSWER_NO, result.output
    lines = result.stderr.strip().splitlines()
    answer = [line for line in lines if line.startswith("no: ")]
    assert len(answer) == 1, result.stderr
    assert all(w in answer[0] for w in words), answer[0]
    assert "error:" not in result.stderr and "Traceback" not in result.output


@pytest.fixture(scope="module")
def stiff(tmp_path_factory) -> Path:
    """A config whose rods may stretch 10 µm only: every flight of mimic fails at once."""
    path = tmp_path_factory.mktemp("stiff") / "stiff.toml"
    path.write_text("[springs]\nrod_stretch_limit_m = 1e-5\n")
    return path


@pytest.fixture
def short_coupler(tmp_path) -> Path:
    """The new user's design with a coupler too short for the crank to turn: its shoulder
    loop cannot close at nominal (a crank-rocker needs l2 ≥ 30.5 mm; tests/test_check.py)."""
    raw = tomllib.loads(NEW_USER.read_text(encoding="utf-8"))
    raw["fdcs"]["l2"].update(nominal_mm=28.0, min_mm=27.0, max_mm=29.0)
    raw["design"]["name"] = "short_coupler"
    path = tmp_path / "short_coupler.toml"
    path.write_text(dump_design_toml(raw), encoding="utf-8")
    return path


# ---------------------------------------------------------------------------------------------
# one mapping, in every command


@pytest.mark.parametrize(
    ("err", "code"),
    [
        (FlightFailed("the clamped run failed: a rod stretched"), EXIT_ANSWER_NO),
        (FloquetError("no first guess of the orbit gives a Jacobian"), EXIT_ANSWER_NO),
        (NotStabilisable("no gain stabilises: PBH σ = 0"), EXIT_ANSWER_NO),
        (DesignError("key 'x' = 1: bad"), EXIT_BAD_INPUT),
        (LinkageError("loop 2 cannot close"), EXIT_BAD_INPUT),
        (OSError(errno.ENOSPC, os.strerror(errno.ENOSPC)), EXIT_MACHINE_FAULT),
    ],
)
def test_each_class_of_ending_gets_its_own_exit_code(err, code, capsys):
    with pytest.raises(typer.Exit) as stop, bad_input_exits():
        raise err
    assert stop.value.exit_code == code
    err_text = capsys.readouterr().err
    prefix = {EXIT_ANSWER_NO: "no: ", EXIT_BAD_INPUT: "error: ", EXIT_MACHINE_FAULT: "failed: "}
    assert err_text.startswith(prefix[code]) and len(err_text.strip().splitlines()) == 1


def test_an_answer_that_is_no_exits_3_even_where_runtime_errors_are_listed_as_input(capsys):
    """An AnswerIsNo is a RuntimeError: a command that lists RuntimeError (or ValueError) among
    its input errors still reports it as an answer, never as bad input."""
    with pytest.raises(typer.Exit) as stop, bad_input_exits(RuntimeError, ValueError):
        raise FlightFailed("the settling run failed")
    assert stop.value.exit_code == EXIT_ANSWER_NO
    assert capsys.readouterr().err.startswith("no: the settling run failed")


def test_an_internal_error_is_not_reported_as_bad_input():
    """A plain RuntimeError (a bug, not an answer) keeps its traceback: exit 1, never 2."""
    with pytest.raises(RuntimeError, match="call settle"), bad_input_exits():
        raise RuntimeError("WingbeatMap.sections continues a flight: call settle() first")


def test_an_answer_that_escapes_a_command_exits_3_in_one_line(monkeypatch, capsys):
    """The entry point's net below every command (each maps AnswerIsNo itself)."""

    def fails(**_):
        raise FlightFailed("the clamped run of mimic failed: a rod stretched")

    monkeypatch.setattr(cli, "app", fails)
    with pytest.raises(SystemExit) as stop:
        cli.main()
    assert stop.value.code == EXIT_ANSWER_NO
    assert capsys.readouterr().err == "no: the clamped run of mimic failed: a rod stretched\n"


def test_the_help_names_every_exit_code():
    result = runner.invoke(app, ["--help"], prog_name="aerobat", terminal_width=200)
    text = " ".join(result.stdout.split())
    assert result.exit_code == 0
    for words in (
        "Exit codes: 0 ok",
        "1 the machine's fault",
        "2 bad input",
        "3 the work ran and its answer is no",
        "130/143",
    ):
        assert words in text, text


def test_the_answer_is_no_is_a_runtime_error_for_the_library_callers():
    """Library callers that catch RuntimeError (a clamped run that fails) keep working."""
    assert issubclass(FlightFailed, AnswerIsNo) and issubclass(AnswerIsNo, RuntimeError)
    assert issubclass(FloquetError, AnswerIsNo)


# ---------------------------------------------------------------------------------------------
# each command class


def test_a_design_check_that_is_not_ok_exits_3(short_coupler):
    result = invoke("design", "check", str(short_coupler))
    one_answer_no(result, "design short_coupler is not ok", "does not revolve")
    assert "not ok" in result.stdout  # the verdict and its findings, as before


def test_a_design_check_that_is_ok_exits_0():
    assert invoke("design", "check", str(NEW_USER)).exit_code == 0


def test_a_failed_flight_exits_3_and_is_written_marked_failed(stiff, tmp_path):
    out = tmp_path / "failed.h5"
    result = invoke(
        "simulate", "-d", "mimic", "--config", str(stiff), "--t-end", "0.05", "--out", str(out)
    )
    one_answer_no(result, "the flight failed", "stopped at t =", ROD_STRETCHED)
    assert out.exists()


def test_a_failed_clamped_run_exits_3_not_1(stiff):
    """loadcell: its clamped run failed (it exited 1, as a full disk)."""
    one_answer_no(invoke("loadcell", "-d", "mimic", "--config", str(stiff)), ROD_STRETCHED)


def test_a_failed_flight_inside_the_trim_exits_3_not_2(stiff):
    one_answer_no(invoke("trim", "-d", "mimic", "--config", str(stiff)), ROD_STRETCHED)


@pytest.mark.parametrize(
    "command",
    [("stability", "--symmetric"), ("synthesize", "kc"), ("synthesize", "attitude")],
    ids=" ".join,
)
def test_a_failed_flight_inside_an_analysis_exits_3_not_2(command, stiff):
    """The wingbeat map's settling run fails: the analysis's answer, not bad input."""
    result = invoke(*command, "-d", "mimic", "--config", str(stiff))
    one_answer_no(result, "the 20-wingbeat settling run failed", ROD_STRETCHED)


@pytest.mark.slow  # about 25 s: ks7's orbit, its lifted linearisation and the gain search
def test_synthesize_kc_of_ks7_at_its_defaults_answers_no_with_the_controllability_evidence():
    """The case that was reported (exit 2, "error: the 20-wingbeat settling run failed", the
    check's closed loop flown from rest): ks7's two free FDCs cannot stabilise its pitch mode
    (|λ| 2.2 a wingbeat) by feedback of the pitch alone within their travel. The command says
    so in one line with the PBH evidence, exit 3, and writes no gain."""
    result = invoke("synthesize", "kc", "--design", "ks7")
    one_answer_no(result, "no pitch-only K_c stabilises", "PBH σ", "No gain written")


def test_a_pipeline_whose_stage_answers_no_exits_3_not_2(monkeypatch, tmp_path):
    """A stage's answer that reaches the pipeline (a trim whose clamped run failed: the
    stability and synthesis stages record theirs in the report) is not bad input."""
    import aerobat.pipeline

    def stage_fails(*args, **kwargs):
        raise FlightFailed("the clamped run of mimic failed: " + ROD_STRETCHED)

    monkeypatch.setattr(aerobat.pipeline, "run_pipeline", stage_fails)
    result = invoke("pipeline", "-d", "mimic", "--quick", "--out", str(tmp_path / "run"))
    one_answer_no(result, "the clamped run of mimic failed", ROD_STRETCHED)


@pytest.mark.parametrize(
    "args",
    [
        ("synthesize", "kc", "-d", "mimic", "--q-pitch", "0"),
        ("stability", "-d", "no_such_design"),
        ("trim", "-d", "mimic", "--fdc", "l3b=99"),
        ("loadcell", "-d", "mimic", "--beats", "0"),
        ("design", "check", "no_such_design.toml"),
    ],
    ids=" ".join,
)
def test_bad_input_still_exits_2_before_any_work(args):
    result = invoke(*args)
    assert result.exit_code == EXIT_BAD_INPUT, result.output
    assert result.stderr.startswith("error: ") and "no: " not in result.stderr


def test_a_reader_that_closes_the_output_gets_141_and_one_line_not_a_machine_fault():
    """`aerobat design check mimic | head -1`: click and rich exit 1 on EPIPE, which the scheme
    reserves for the machine's faults; the shell's own code for a writer whose reader left is
    128 + SIGPIPE."""
    import subprocess
    import sys

    proc = subprocess.Popen(
        [sys.executable, "-m", "aerobat", "design", "check", "mimic"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
    )
    proc.stdout.close()  # the reader leaves before the first line
    err = proc.stderr.read().decode()
    assert proc.wait() == cli.EXIT_PIPE_CLOSED == 141
    assert len(err.strip().splitlines()) == 1 and "closed it" in err, err
