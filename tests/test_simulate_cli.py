"""``aerobat simulate`` and ``aerobat plot flight``: files, datasets, bad input."""

from __future__ import annotations

import json

import h5py
import numpy as np
import pytest
from typer.testing import CliRunner

from aerobat.cli import EXIT_ANSWER_NO, EXIT_BAD_INPUT, app
from aerobat.flight import DATASETS, Trajectory
from aerobat.so3 import rot_y

runner = CliRunner()


def invoke(*args: str):
    return runner.invoke(app, list(args), prog_name="aerobat")


@pytest.fixture(scope="module")
def run_file(tmp_path_factory):
    out = tmp_path_factory.mktemp("sim") / "run.h5"
    result = invoke(
        "simulate", "--design", "mimic", "--t-end", "0.05", "--pitch-deg", "33", "--out", str(out)
    )
    assert result.exit_code == 0, result.output
    return out


def test_simulate_writes_every_named_dataset_with_units(run_file):
    with h5py.File(run_file) as f:
        n = f["t"].shape[0]
        assert n == 51  # 0.05 s at dt 1e-4, every 10th step and the start
        shapes = {
            "x_W": (n, 3),
            "R_WB": (n, 3, 3),
            "pitch": (n,),
            "theta_shoulder": (n, 2),
            "crank_angle": (n, 2),
            "fdc_length": (n, 2, 4),
            "energy": (n,),
            "angular_momentum_W": (n, 3),
            "loop_residual": (n,),
        }
        for name, shape in shapes.items():
            assert f[name].shape == shape
        for name, (units, _) in DATASETS.items():
            assert f[name].attrs["units"] == units
        assert f.attrs["status"] == "ok"
        config = json.loads(f.attrs["config"])
        assert config["aero"]["wind_m_s"] == [-2.0, 0.0, 0.0]
        assert config["sim"]["pitch_deg"] == 33.0
        assert f.attrs["version"]
        assert np.max(f["loop_residual"][:]) <= 1e-9
        assert f["pitch"][0] == pytest.approx(np.radians(33.0))


def test_pitch_is_positive_nose_down_as_in_the_labs_simulators(run_file):
    """--pitch-deg 33 starts the robot 33° nose-down: body x points below the horizon, and the
    attitude is the right-handed rotation about body y (z up) by +33°."""
    with h5py.File(run_file) as f:
        r0 = f["R_WB"][0]
    nose_W = r0[:, 0]
    assert nose_W[2] == pytest.approx(-np.sin(np.radians(33.0)))
    assert np.allclose(r0, rot_y(np.radians(33.0)), atol=1e-15)


def test_simulate_refuses_to_overwrite_without_force(run_file):
    before = run_file.read_bytes()
    result = invoke("simulate", "--design", "mimic", "--t-end", "0.01", "--out", str(run_file))
    assert result.exit_code == EXIT_BAD_INPUT
    assert "--force" in result.output
    assert run_file.read_bytes() == before


def test_trajectory_load_round_trips(run_file):
    traj = Trajectory.load(run_file)
    assert traj.ok and traj.design == "mimic"
    assert traj.fdc_names == ("l3b", "l3c", "l8b", "l10b")
    assert traj.settings.sim.t_end_s == 0.05
    assert traj["x_W"].shape[1] == 3
    from aerobat.design import Design, load_design

    assert Design.model_validate_json(traj.design_json) == load_design("mimic")


def test_plot_flight_draws_a_png(run_file, tmp_path):
    out = tmp_path / "flight.png"
    result = invoke("plot", "flight", str(run_file), "--out", str(out))
    assert result.exit_code == 0, result.output
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_closed_loop_flags_reach_the_settings(tmp_path):
    out = tmp_path / "closed.h5"
    result = invoke(
        "simulate",
        "--design",
        "mimic",
        "--t-end",
        "0.01",
        "--controller",
        "pitch",
        "--kc-mm-per-deg",
        "0.42,-0.26,-0.38,-0.097",
        "--pitch-ref-deg",
        "30",
        "--wind-ms",
        "-1,0,0",
        "--flap-hz",
        "8",
        "--fdc",
        "l3b=7.8",
        "--no-aero",
        "--out",
        str(out),
    )
    assert result.exit_code == 0, result.output
    traj = Trajectory.load(out)
    c = traj.settings.control
    assert c.controller == "pitch" and c.kc_mm_per_deg == (0.42, -0.26, -0.38, -0.097)
    assert c.pitch_ref_deg == 30 and c.flap_hz == 8 and c.fdc_ref_mm == {"l3b": 7.8}
    assert traj.settings.aero.wind_m_s == (-1.0, 0.0, 0.0) and not traj.settings.aero.enabled
    assert traj["fdc_length"][0, 0, 0] == pytest.approx(7.8e-3)


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--wind-ms", "1,2"], "3 comma-separated"),
        (["--kc-mm-per-deg", "1,2,3"], "4 comma-separated"),
        (["--controller", "pid"], "'open', 'pitch' or 'attitude'"),
        (["--fdc", "l3b=99"], "outside the bounds"),
        (["--dt", "0.5"], "dt_s"),
        (["--design", "nope"], "unknown design"),
    ],
)
def test_bad_simulate_input_exits_2_with_a_message(tmp_path, args, message):
    out = tmp_path / "bad.h5"
    base = ["simulate", "--t-end", "0.01", "--out", str(out)]
    if "--design" not in args:
        base += ["--design", "mimic"]
    result = invoke(*base, *args)
    assert result.exit_code == EXIT_BAD_INPUT, result.output
    assert message in result.output
    assert "Traceback" not in result.output
    assert not out.exists()


def test_bad_config_file_is_rejected_naming_the_key(tmp_path):
    cfg = tmp_path / "bad.toml"
    cfg.write_text("[aero]\nn_span = 0\n")
    result = invoke(
        "simulate", "--design", "mimic", "--config", str(cfg), "--out", str(tmp_path / "x.h5")
    )
    assert result.exit_code == EXIT_BAD_INPUT
    assert "aero.n_span" in result.output
    cfg.write_text("[aero]\nstrips = 3\n")
    result = invoke(
        "simulate", "--design", "mimic", "--config", str(cfg), "--out", str(tmp_path / "x.h5")
    )
    assert result.exit_code == EXIT_BAD_INPUT and "aero.strips" in result.output


def test_a_failed_flight_is_written_marked_failed_and_exits_3(tmp_path):
    cfg = tmp_path / "stiff.toml"
    # a rod allowed to stretch 10 µm only: the run stops at its first wingbeats
    cfg.write_text("[springs]\nrod_stretch_limit_m = 1e-5\n")
    out = tmp_path / "failed.h5"
    result = invoke(
        "simulate", "--design", "mimic", "--config", str(cfg), "--t-end", "0.05", "--out", str(out)
    )
    assert result.exit_code == EXIT_ANSWER_NO, result.output
    assert "no: the flight failed: stopped at t =" in result.stderr
    traj = Trajectory.load(out)
    assert traj.status == "failed" and "rod" in traj.reason


def test_plot_flight_of_a_missing_file_exits_2(tmp_path):
    result = invoke("plot", "flight", str(tmp_path / "none.h5"), "--out", str(tmp_path / "f.png"))
    assert result.exit_code == EXIT_BAD_INPUT and "no such trajectory file" in result.output
