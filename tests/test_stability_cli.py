"""``aerobat stability`` and ``aerobat synthesize kc``: bad input gets one line naming the value
and exit 2, before any wingbeat is flown."""

from __future__ import annotations

import pytest
from typer.testing import CliRunner

from aerobat.cli import EXIT_BAD_INPUT, app

runner = CliRunner()


def bad(*args: str) -> str:
    result = runner.invoke(app, list(args), prog_name="aerobat")
    assert result.exit_code == EXIT_BAD_INPUT, result.output
    message = result.output.strip()
    assert message.count("\n") == 0, message  # one line
    assert "Traceback" not in message
    return message


def test_a_gain_of_the_wrong_length_is_named():
    msg = bad("stability", "--design", "mimic", "--controller", "pitch", "--kc-mm-per-deg", "1,2,3")
    assert "--kc-mm-per-deg" in msg and "'1,2,3'" in msg and "4" in msg


@pytest.mark.parametrize("value", ["inf", "nan"])
@pytest.mark.parametrize("flag", ["--q-pitch", "--r-fdc", "--kc-bound-mm-per-deg"])
def test_a_non_finite_weight_is_not_finite(flag, value):
    msg = bad("synthesize", "kc", "--design", "mimic", flag, value)
    assert f"'{flag}'" in msg and f"{value} is not a finite number" in msg


@pytest.mark.parametrize("value", ["95", "-90", "nan"])
def test_a_pitch_reference_beyond_89_degrees_is_named(value):
    msg = bad("stability", "--design", "mimic", "--controller", "pitch", "--pitch-ref-deg", value)
    assert "--pitch-ref-deg" in msg
    assert ("±89" in msg) if value != "nan" else ("nan is not a finite number" in msg)


def test_an_initial_pitch_beyond_89_degrees_is_named():
    msg = bad("synthesize", "kc", "--design", "mimic", "--pitch-deg", "120")
    assert "--pitch-deg" in msg and "120" in msg


@pytest.mark.parametrize(
    ("args", "words"),
    [
        (("--aero-model", "wavy"), ("--aero-model", "'wavy'", "seed", "smooth")),
        (("--smooth-width-m-s", "0"), ("--smooth-width-m-s", "0")),
        (("--smooth-width-m-s", "inf"), ("--smooth-width-m-s", "inf is not a finite number")),
        (("--symmetric", "--wind-ms", "-2,0.5,0"), ("--symmetric", "side")),
        (("--controller", "yaw"), ("--controller", "'yaw'")),
    ],
)
def test_other_bad_stability_options_are_named(args, words):
    msg = bad("stability", "--design", "mimic", *args)
    for w in words:
        assert w in msg, msg


@pytest.mark.parametrize("value", ["0", "-1"])
@pytest.mark.parametrize("flag", ["--q-pitch", "--r-fdc", "--kc-bound-mm-per-deg"])
def test_weights_and_bounds_must_be_positive(flag, value):
    assert f"{flag} {value}: give" in bad("synthesize", "kc", "--design", "mimic", flag, value)
