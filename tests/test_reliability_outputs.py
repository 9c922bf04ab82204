"""Every output path of every command: an existing file is replaced only with --force, and the
refusal comes before any work (exit 2, the file as it was; the work itself is replaced by a
function that fails, so a refusal that came after it would show)."""

from __future__ import annotations

import pytest
from typer.testing import CliRunner

from aerobat.cli import EXIT_BAD_INPUT, app
from aerobat.design.settings import Settings
from aerobat.flight import simulate

runner = CliRunner()
EARLIER = b"the earlier file"


def invoke(*args: str):
    return runner.invoke(app, list(args), prog_name="aerobat")


@pytest.fixture(scope="module")
def flight(tmp_path_factory):
    out = tmp_path_factory.mktemp("flight") / "run.h5"
    simulate("mimic", Settings().with_overrides(sim={"t_end_s": 0.002})).save(out)
    return str(out)


SWEEP = ["loadcell", "-d", "mimic", "--sweep", "pitch_deg=0:10:10"]
#: command -> (its arguments before the existing file's path, the file's suffix)
COMMANDS = {
    "loadcell --plot": ([*SWEEP, "--plot"], ".png"),
    "trim --plot": (["trim", "-d", "mimic", "--plot"], ".png"),
    "stability --plot": (["stability", "-d", "mimic", "--plot"], ".png"),
    "plot wingbeat": (["plot", "wingbeat", "-d", "mimic", "--out"], ".png"),
    "plot sensitivity": (["plot", "sensitivity", "-d", "mimic", "--out"], ".png"),
    "plot flight": (["plot", "flight", "{flight}", "--out"], ".png"),
    "animate a wingbeat": (["animate", "--design", "mimic", "--out"], ".gif"),
    "animate a flight": (["animate", "{flight}", "--out"], ".gif"),
    "linkage sweep": (["linkage", "sweep", "-d", "mimic", "--out"], ".h5"),
    "loadcell --out": ([*SWEEP, "--out"], ".csv"),
    "simulate": (["simulate", "-d", "mimic", "--out"], ".h5"),
}  # fmt: skip


def no_work(*args, **kwargs):
    raise AssertionError("the command started its work before refusing its output path")


@pytest.mark.parametrize("command", list(COMMANDS))
def test_an_existing_output_is_kept_without_force(flight, tmp_path, monkeypatch, command):
    for work in (
        "aerobat.trim.trim",
        "aerobat.stability.stability",
        "aerobat.loadcell.loadcell_sweep",
        "aerobat.analysis.sweep_wing",
        "aerobat.analysis.fdc_sensitivity",
        "aerobat.flight.simulate",
        "aerobat.plots.animation.animate_trajectory",
    ):
        monkeypatch.setattr(work, no_work)
    args, suffix = COMMANDS[command]
    path = tmp_path / f"precious{suffix}"
    path.write_bytes(EARLIER)
    args = [flight if a == "{flight}" else a for a in args]
    result = invoke(*args, str(path))
    assert result.exit_code == EXIT_BAD_INPUT, result.output
    assert result.stderr.strip() == (f"error: {path} already exists; pass --force to overwrite it")
    assert path.read_bytes() == EARLIER


@pytest.mark.parametrize("command", ["plot wingbeat", "animate a flight"])
def test_force_replaces_an_existing_output(flight, tmp_path, command):
    args, suffix = COMMANDS[command]
    path = tmp_path / f"precious{suffix}"
    path.write_bytes(EARLIER)
    args = [flight if a == "{flight}" else a for a in args]
    result = invoke(*args, str(path), "--force")
    assert result.exit_code == 0, result.output
    assert path.read_bytes() != EARLIER and f"wrote {path}" in result.stderr


def test_every_command_that_writes_has_force():
    """Every command with an output path (--out, --plot) takes --force."""
    from tests.test_reliability_messages import all_commands

    for command in all_commands():
        text = runner.invoke(app, [*command, "--help"], terminal_width=200).stdout
        if "--out" in text or "--plot" in text:
            assert "--force" in text, command
