"""Messages: every error names the file, key or dataset; flags that would be ignored are
refused; the final state is saved; boolean flags show as flags in --help."""

from __future__ import annotations

import json
import shutil

import h5py
import numpy as np
import pytest
from typer.testing import CliRunner

from aerobat.cli import EXIT_BAD_INPUT, app
from aerobat.design.settings import Settings
from aerobat.flight import DATASETS, SHAPES, Trajectory, simulate
from aerobat.optimize import Weights, seed_cost

runner = CliRunner()


def invoke(*args: str):
    return runner.invoke(app, list(args), prog_name="aerobat")


@pytest.fixture(scope="module")
def run_file(tmp_path_factory):
    out = tmp_path_factory.mktemp("flight") / "run.h5"
    result = invoke("simulate", "-d", "mimic", "--t-end", "0.01", "--out", str(out))
    assert result.exit_code == 0, result.output
    return out


def broken_copy(run_file, tmp_path, change) -> str:
    path = tmp_path / "broken.h5"
    shutil.copy(run_file, path)
    with h5py.File(path, "r+") as f:
        change(f)
    return str(path)


def drop_config(f):
    del f.attrs["config"]


def reshape_x(f):
    x = f["x_W"][()]
    del f["x_W"]
    f["x_W"] = x[:, :2]


def drop_energy(f):
    del f["energy"]


def garble_config(f):
    f.attrs["config"] = "{not json"


def nan_config(f):
    config = json.loads(f.attrs["config"])
    config["aero"]["wind_m_s"][0] = float("nan")
    f.attrs["config"] = json.dumps(config)


def odd_status(f):
    f.attrs["status"] = "fine"


@pytest.mark.parametrize(
    ("change", "needle"),
    [
        (drop_config, "attribute 'config' missing"),
        (reshape_x, "dataset 'x_W' has shape (11, 2), expected (11, 3)"),
        (drop_energy, "datasets energy missing"),
        (garble_config, "attribute 'config' is not settings JSON"),
        (nan_config, "key 'aero.wind_m_s.0'"),
        (odd_status, "attribute 'status' = 'fine'"),
    ],
)
def test_plot_flight_of_a_damaged_file_names_the_file_and_what_is_wrong(
    run_file, tmp_path, change, needle
):
    path = broken_copy(run_file, tmp_path, change)
    result = invoke("plot", "flight", path, "--out", str(tmp_path / "f.png"))
    assert result.exit_code == EXIT_BAD_INPUT, result.output
    assert path in result.stderr and needle in result.stderr
    assert "Traceback" not in result.output and not (tmp_path / "f.png").exists()


@pytest.mark.parametrize("content", [b"hello, not HDF5\n", None])
def test_plot_flight_of_a_file_that_is_not_hdf5_says_so(run_file, tmp_path, content):
    path = tmp_path / "bad.h5"
    path.write_bytes(content if content is not None else run_file.read_bytes()[:4000])
    result = invoke("plot", "flight", str(path), "--out", str(tmp_path / "f.png"))
    assert result.exit_code == EXIT_BAD_INPUT
    assert f"{path}: not a readable HDF5 file" in result.stderr


def test_every_dataset_has_a_shape_and_a_saved_run_matches_them(run_file):
    assert set(SHAPES) == set(DATASETS)
    traj = Trajectory.load(run_file)
    assert traj["fdc_length"].shape == (11, 2, 4)


GAIT_CASES = {
    "not JSON": ("{oops", "not a JSON result file"),
    "a list": ("[1, 2]", "not a gait result"),
    "a pitch result": ('{"kind": "pitch", "parameters": {}}', "'pitch' result"),
    "no parameters": ('{"kind": "gait", "cost": 1.0}', "no 'parameters'"),
    "no pitch_deg": ('{"parameters": {"l3b": 7.8}}', "no 'parameters.pitch_deg'"),
    "not numbers": ('{"parameters": {"l3b": "x", "pitch_deg": 30}}', "must be numbers"),
    "interrupted": (
        '{"status": "interrupted", "reason": "SIGINT", "parameters": null}',
        "the gait run is interrupted",
    ),
}


@pytest.mark.parametrize("case", list(GAIT_CASES))
def test_optimize_pitch_names_what_is_wrong_with_the_gait_file(tmp_path, case):
    text, needle = GAIT_CASES[case]
    gait = tmp_path / "result.json"
    gait.write_text(text)
    out = tmp_path / "pitch"
    result = invoke("optimize", "pitch", "-d", "mimic", "--gait", str(gait), "--out", str(out))
    assert result.exit_code == EXIT_BAD_INPUT, result.output
    assert str(gait) in result.stderr and needle in result.stderr
    assert "Traceback" not in result.output and not out.exists()


@pytest.mark.parametrize(
    "flags", [["--kc-mm-per-deg", "0.4,-0.3,-0.4,-0.1"], ["--pitch-ref-deg", "30"]]
)
def test_pitch_stabiliser_flags_without_the_pitch_controller_are_refused(tmp_path, flags):
    out = tmp_path / "x.h5"
    result = invoke("simulate", "-d", "mimic", "--t-end", "0.01", "--out", str(out), *flags)
    assert result.exit_code == EXIT_BAD_INPUT, result.output
    assert flags[0] in result.stderr and "--controller pitch" in result.stderr
    assert not out.exists()


def test_pitch_stabiliser_flags_with_the_pitch_controller_from_the_config_are_used(tmp_path):
    cfg = tmp_path / "closed.toml"
    cfg.write_text('[control]\ncontroller = "pitch"\n')
    out = tmp_path / "x.h5"
    kc = "0.4,-0.3,-0.4,-0.1"
    result = invoke(
        "simulate", "-d", "mimic", "--config", str(cfg), "--t-end", "0.01",
        "--kc-mm-per-deg", kc, "--out", str(out),
    )  # fmt: skip
    assert result.exit_code == 0, result.output
    assert Trajectory.load(out).settings.control.kc_mm_per_deg == (0.4, -0.3, -0.4, -0.1)


def test_the_final_state_is_saved_when_t_end_is_not_a_multiple_of_the_saving_interval():
    """0.0105 s at dt 1e-4 is 105 steps; every 10th is saved, and the 105th, the final state,
    equals the state a run saving every 5th step ends with."""
    settings = Settings().with_overrides(sim={"t_end_s": 0.0105})
    every_10 = simulate("mimic", settings)
    every_5 = simulate("mimic", settings.with_overrides(sim={"save_every": 5}))
    assert every_10["t"].shape == (12,)
    assert every_10["t"][-1] == pytest.approx(0.0105, abs=1e-15)
    assert every_10["t"][-2] == pytest.approx(0.0100, abs=1e-15)
    for name in ("x_W", "v_W", "R_WB", "crank_angle", "energy"):
        np.testing.assert_array_equal(every_10[name][-1], every_5[name][-1])


def test_the_cost_weights_the_final_state_by_its_own_shorter_interval():
    t = np.array([0.0, 0.1, 0.2, 0.25])
    data = {
        "t": t,
        "angular_momentum_W": np.zeros((4, 3)),
        "v_W": np.array([[1.0, 0, 0], [1.0, 0, 0], [2.0, 0, 0], [3.0, 0, 0]]),
        "pitch": np.zeros(4),
    }
    expected = 1.0 * 0.1 + 4.0 * 0.1 + 9.0 * 0.05
    assert seed_cost(data, Weights(w1=0.0, w2=1.0)) == pytest.approx(expected, rel=1e-12)
    even = {**data, "t": np.array([0.0, 0.1, 0.2, 0.3])}
    assert seed_cost(even, Weights(w1=0.0, w2=1.0)) == np.sum([1.0, 4.0, 9.0]) * 0.1


def all_commands(group=None, path=()):
    """Every command path of the CLI, e.g. ("linkage", "solve")."""
    import typer.main

    group = group or typer.main.get_command(app)
    for name, command in group.commands.items():
        if hasattr(command, "commands"):
            yield from all_commands(command, (*path, name))
        else:
            yield (*path, name)


@pytest.mark.parametrize("command", list(all_commands()), ids=" ".join)
def test_boolean_flags_show_as_flags_in_help(command):
    result = runner.invoke(app, [*command, "--help"], prog_name="aerobat", terminal_width=200)
    assert result.exit_code == 0
    assert "<bool>" not in result.stdout
    assert "--help" in result.stdout


def test_simulate_help_still_lists_its_flags():
    result = runner.invoke(app, ["simulate", "--help"], prog_name="aerobat", terminal_width=200)
    for flag in ("--no-aero", "--no-gravity", "--force"):
        assert flag in result.stdout
