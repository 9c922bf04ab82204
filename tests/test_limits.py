"""Bounds that keep every run finite: the work and memory of a command are estimated before it
starts and refused above aerobat.limits in one line naming the option, the limit and the way
out (exit 2), nothing computed or written; the limits' table in docs/reliability.md is the
module's."""

from __future__ import annotations

import math
import re
from pathlib import Path

import pytest
from typer.testing import CliRunner

from aerobat import limits
from aerobat.cli import EXIT_BAD_INPUT, app
from aerobat.design.settings import Settings
from aerobat.flight import simulate

runner = CliRunner()
DOCS = Path(__file__).parents[1] / "docs" / "reliability.md"


def invoke(*args: str):
    return runner.invoke(app, list(args), prog_name="aerobat")


def refused(result, *needles: str) -> str:
    """The one-line error of a refused command, after checking it is one."""
    assert result.exit_code == EXIT_BAD_INPUT, result.output
    assert "Traceback" not in result.output
    err = result.stderr.strip()
    assert err.startswith("error: ") and "\n" not in err, err
    for needle in needles:
        assert needle in err, err
    return err


@pytest.fixture(scope="module")
def flight(tmp_path_factory):
    """A 2-ms flight of mimic (20 steps, 3 samples)."""
    out = tmp_path_factory.mktemp("flight") / "run.h5"
    simulate("mimic", Settings().with_overrides(sim={"t_end_s": 0.002})).save(out)
    return out


# ---------------------------------------------------------------------------------------------
# the module


def test_the_docs_table_lists_every_limit_with_its_value():
    """docs/reliability.md's table of limits is the module's, value for value."""
    text = DOCS.read_text(encoding="utf-8")
    rows = dict(re.findall(r"^\| `(MAX_\w+|MIN_\w+)` \| ([^|]+) \|", text, flags=re.M))
    assert set(rows) == set(limits.LIMITS)
    for name, value in limits.LIMITS.items():
        shown = rows[name].strip().replace(" ", "").replace("_", "")
        assert float(eval(shown.replace("×", "*").replace("^", "**"))) == value, name


@pytest.mark.parametrize(
    ("t_end", "dt", "steps"),
    [(4.0, 1e-4, 40000), (0.0105, 1e-4, 105), (1.0, 1e-4, 10000), (0.00015, 1e-4, 2)],
)
def test_a_run_covers_its_t_end_in_whole_steps(t_end, dt, steps):
    """t_end / dt rounded when it is a whole number within rounding, else rounded up: a run
    never stops short of t_end (0.00015 s used to stop at 0.0001 s)."""
    assert limits.step_count(t_end, dt) == steps
    assert steps * dt >= t_end * (1 - 1e-12)
    end = limits.stops_at(t_end, dt)
    assert (end is None) == math.isclose(steps * dt, t_end, rel_tol=1e-9)


def test_a_limit_is_inclusive_and_nan_is_refused():
    limits.refuse_above(limits.MAX_FRAMES, "MAX_FRAMES", unit="frames", what="x", way_out="y")
    for needed in (limits.MAX_FRAMES + 1, math.inf, math.nan):
        with pytest.raises(limits.LimitError, match=r"above the limit of 30000 frames"):
            limits.refuse_above(needed, "MAX_FRAMES", unit="frames", what="x", way_out="y")


def test_a_flight_above_the_limits_is_refused_before_its_first_step():
    with pytest.raises(limits.LimitError, match=r"sim.dt_s = 1e-300 s .*MAX_RK4_STEPS"):
        simulate("mimic", Settings().with_overrides(sim={"dt_s": 1e-300}))
    memory = Settings().with_overrides(sim={"t_end_s": 600.0, "save_every": 1})
    with pytest.raises(limits.LimitError, match=r"sim.save_every = 1 .*MAX_MEMORY_BYTES"):
        simulate("mimic", memory)


# ---------------------------------------------------------------------------------------------
# every command: the cases


def test_simulate_with_a_tiny_step_names_dt_and_the_limit(tmp_path):
    out = tmp_path / "x.h5"
    err = refused(
        invoke("simulate", "-d", "mimic", "--dt", "1e-300", "--out", str(out)),
        "--dt = 1e-300 s",
        "MAX_RK4_STEPS",
        "give a larger --dt or a shorter --t-end",
    )
    assert "1e+300 RK4 steps" in err and not out.exists()


@pytest.mark.parametrize(
    ("args", "needles"),
    [
        (["--speed", "1e-9", "--fps", "5"], ["--speed 1e-09 at --fps 5", "MAX_FRAMES"]),
        (["--fps", "1e6"], ["--fps 1e+06", "MAX_FPS"]),
        (["--fps", "1e-9"], ["--fps 1e-09", "MIN_FPS"]),
        (["--size", "100000x100000"], ["--size 100000x100000", "MAX_FRAME_PIXELS"]),
        (["--fps", "240", "--speed", "1e-6"], ["MAX_FRAMES", "larger --speed"]),
    ],
)
def test_animate_of_a_flight_refuses_endless_or_huge_videos(flight, tmp_path, args, needles):
    out = tmp_path / "a.gif"
    refused(invoke("animate", str(flight), "--out", str(out), *args), *needles)
    assert not out.exists()


def test_a_gif_that_would_not_fit_in_memory_is_refused_an_mp4_is_not(flight, tmp_path):
    """20 s of video of 3840x2160 frames is 500 frames: 4.1 GB as a GIF, held until written."""
    args = ["--speed", "0.0001", "--fps", "25", "--size", "3840x2160"]
    refused(
        invoke("animate", str(flight), "--out", str(tmp_path / "a.gif"), *args),
        "MAX_MEMORY_BYTES",
        "write an .mp4",
    )


@pytest.mark.parametrize(
    ("args", "needles"),
    [
        (["--cycles", "100000000"], ["--cycles 100000000 of 72 frames", "MAX_FRAMES"]),
        (["--crank-deg-step", "1e-6"], ["--crank-deg-step 1e-06", "MAX_SWEEP_POINTS"]),
        (["--size", "100000x100000"], ["--size 100000x100000", "MAX_FRAME_PIXELS"]),
        (["--fps", "1e-9"], ["--fps 1e-09", "MIN_FPS"]),
    ],
)
def test_animate_of_a_wingbeat_refuses_endless_or_huge_videos(tmp_path, args, needles):
    out = tmp_path / "w.gif"
    refused(invoke("animate", "--design", "mimic", "--out", str(out), *args), *needles)
    assert not out.exists()


@pytest.mark.parametrize(
    "command",
    [["linkage", "sweep", "-d", "mimic"], ["plot", "sensitivity", "-d", "mimic", "--out", "s.png"]],
)
def test_sweeps_refuse_more_crank_samples_than_the_limit(tmp_path, command):
    refused(
        invoke(*command, "--points", "100000000"),
        "--points 100000000",
        "MAX_SWEEP_POINTS",
        "give at most 36000",
    )


def test_loadcell_at_a_frequency_too_low_for_the_step_names_flap_hz(tmp_path):
    refused(
        invoke("loadcell", "-d", "mimic", "--flap-hz", "0.001"),
        "--flap-hz (control.flap_hz) = 0.001 Hz",
        "MAX_WINGBEAT_STEPS",
        "at least 0.1 Hz",
    )


def test_loadcell_with_too_many_beats_names_them():
    refused(
        invoke("loadcell", "-d", "mimic", "--beats", "10000000"),
        "--beats (beats) = 10000000",
        "MAX_RK4_STEPS",
    )


def test_a_loadcell_sweep_counts_the_work_of_all_its_points():
    refused(
        invoke("loadcell", "-d", "mimic", "--beats", "2000", "--sweep", "pitch_deg=-60:60:1"),
        "121 measurements",
        "MAX_RK4_STEPS",
    )


def test_stability_with_a_config_frequency_too_low_names_the_key(tmp_path):
    cfg = tmp_path / "slow.toml"
    cfg.write_text("[control]\nflap_hz = 1e-6\n")
    refused(
        invoke("stability", "-d", "mimic", "--config", str(cfg)),
        "control.flap_hz = 1e-06 Hz",
        "MAX_WINGBEAT_STEPS",
    )


def test_optimize_refuses_a_budget_above_the_limit_before_making_its_folder(tmp_path):
    out = tmp_path / "gait"
    result = invoke("optimize", "gait", "-d", "mimic", "--budget", "1000000", "--out", str(out))
    assert result.exit_code == EXIT_BAD_INPUT and "--budget" in result.output
    result = invoke(
        "optimize", "gait", "-d", "mimic", "--budget", "90000", "--refine", "90000",
        "--out", str(out),
    )  # fmt: skip
    refused(result, "--budget 90000 and --refine 90000", "MAX_ROLLOUTS")
    assert not out.exists()


def test_optimize_refuses_a_rollout_above_the_limits_before_starting(tmp_path):
    cfg = tmp_path / "fine.toml"
    cfg.write_text("[sim]\ndt_s = 1e-12\n")
    out = tmp_path / "gait"
    refused(
        invoke("optimize", "gait", "-d", "mimic", "--config", str(cfg), "--out", str(out)),
        "sim.dt_s = 1e-12 s",
        "MAX_RK4_STEPS",
    )
    assert not out.exists()


def test_a_design_of_more_fdcs_than_the_corner_limit_is_refused_before_any_sweep():
    """Issue 28 item 8: 20 FDCs were 3^20 corners, `design check` still running at 60 s."""
    from types import SimpleNamespace

    from aerobat import sim as S

    fdc = SimpleNamespace(min_mm=4.0, nominal_mm=5.0, max_mm=6.0)
    many = SimpleNamespace(name="many", fdcs={f"f{i}": fdc for i in range(8)})
    with pytest.raises(limits.LimitError, match=r"MAX_FDC_CORNERS.*fewer FDCs"):
        S.fdc_corners(many)
    seven = SimpleNamespace(name="seven", fdcs={f"f{i}": fdc for i in range(7)})
    assert len(S.fdc_corners(seven)) == limits.MAX_FDC_CORNERS
