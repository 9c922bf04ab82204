"""Bad input is one line naming the value and the way out (exit 2), never a traceback nor a
silent wrong result; the messages say what the thing is and echo it as typed."""

from __future__ import annotations

import json
import os
import shutil
import time

import h5py
import numpy as np
import pytest
import typer
from typer.testing import CliRunner

from aerobat.cli import EXIT_BAD_INPUT, app
from aerobat.cli.common import bad_input_exits
from aerobat.design import DesignError
from aerobat.design.settings import Settings
from aerobat.flight import Trajectory, simulate
from aerobat.optimize import (
    DEFAULT_ROLLOUTS,
    GAIT_ROLLOUTS,
    PITCH_ROLLOUTS,
    Budget,
    RayAddressError,
    SerialEvaluator,
    SphereProblem,
    check_ray_address,
    run_cmaes,
)
from aerobat.optimize.cmaes import RunFolderError, read_run

runner = CliRunner()
MIMIC_FDCS = ("l3b", "l3c", "l8b", "l10b")


def invoke(*args: str):
    return runner.invoke(app, list(args), prog_name="aerobat")


def refused(result, *needles: str, absent: tuple[str, ...] = ()) -> str:
    assert result.exit_code == EXIT_BAD_INPUT, result.output
    assert "Traceback" not in result.output
    err = result.stderr.strip()
    assert err.startswith("error: ") and "\n" not in err, err
    for needle in needles:
        assert needle in err, err
    for needle in absent:
        assert needle not in err, err
    return err


@pytest.fixture(scope="module")
def flight(tmp_path_factory):
    out = tmp_path_factory.mktemp("flight") / "run.h5"
    simulate("mimic", Settings().with_overrides(sim={"t_end_s": 0.002})).save(out)
    return out


def edited(flight, tmp_path, change):
    path = tmp_path / "edited.h5"
    shutil.copy(flight, path)
    with h5py.File(path, "r+") as f:
        change(f)
    return str(path)


# ---------------------------------------------------------------------------------------------
# tracebacks


@pytest.mark.parametrize("seed", ["-1", "99999999999999999999", "4294967296"])
def test_optimize_refuses_a_seed_numpy_cannot_take_and_makes_no_folder(tmp_path, seed):
    out = tmp_path / "gait"
    result = invoke("optimize", "gait", "-d", "mimic", "--seed", seed, "--out", str(out))
    assert result.exit_code == EXIT_BAD_INPUT, result.output
    assert "--seed" in result.output and "Traceback" not in result.output
    assert not out.exists()


def test_reproduce_refuses_a_bad_seed_at_once(tmp_path):
    out = tmp_path / "rep"
    start = time.perf_counter()
    result = invoke("reproduce", "--seed", "-1", "--out", str(out))
    assert result.exit_code == EXIT_BAD_INPUT and "--seed" in result.output
    assert time.perf_counter() - start < 5 and not out.exists()


def no_samples(f):
    for name in list(f):
        data = f[name][()]
        del f[name]
        f[name] = data[:0]


@pytest.mark.parametrize(
    "command",
    [["animate", "{path}", "--out", "a.gif"], ["plot", "flight", "{path}", "--out", "f.png"]],
)
def test_a_trajectory_without_samples_is_refused_not_drawn(flight, tmp_path, command):
    path = edited(flight, tmp_path, no_samples)
    args = [path if a == "{path}" else str(tmp_path / a) if "." in a else a for a in command]
    refused(invoke(*args), path, "has no samples")
    assert not (tmp_path / "a.gif").exists() and not (tmp_path / "f.png").exists()


def test_a_number_no_flight_reaches_is_refused_with_its_dataset(flight, tmp_path):
    def huge(f):
        x = f["x_W"][()]
        x[1, 0] = 1e308
        f["x_W"][...] = x

    path = edited(flight, tmp_path, huge)
    refused(
        invoke("plot", "flight", path, "--out", str(tmp_path / "f.png")),
        "dataset 'x_W' holds 1e+308 (m) at sample 1",
        absent=("arange",),
    )


# ---------------------------------------------------------------------------------------------
# silent wrong results


def test_optimize_refuses_the_current_folder_as_its_run_folder(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    for out in ("", "."):
        refused(invoke("optimize", "gait", "-d", "mimic", "--out", out), "the current folder")
    assert list(tmp_path.iterdir()) == []


def gait_file(tmp_path, parameters, design="mimic", run=None):
    folder = tmp_path / "gait"
    folder.mkdir(exist_ok=True)
    path = folder / "result.json"
    path.write_text(json.dumps({"kind": "gait", "design": design, "parameters": parameters}))
    if run is not None:
        (folder / "run.json").write_text(json.dumps(run))
    return str(path)


def pitch_with(gait, tmp_path, *more):
    out = tmp_path / "pitch"
    return invoke("optimize", "pitch", "-d", "mimic", "--gait", gait, "--out", str(out), *more)


def test_a_gait_result_missing_an_fdc_is_refused(tmp_path):
    gait = gait_file(tmp_path, {"l3b": 7.8, "pitch_deg": 30.0})
    refused(pitch_with(gait, tmp_path), "no value for l3c, l8b, l10b", "design mimic's FDCs")


def test_a_gait_result_of_another_design_is_refused(tmp_path):
    ks7 = {"L3b": 7.0, "L3c": 10.0, "L5a": 6.0, "L5b": 7.0, "pitch_deg": 30.0}
    refused(pitch_with(gait_file(tmp_path, ks7, "ks7"), tmp_path), "values for L3b", "'ks7'")
    same_names = {n: 7.5 for n in MIMIC_FDCS} | {"pitch_deg": 30.0}
    run = {"problem": {"design": "other.toml", "design_sha256": "0" * 64}}
    gait = gait_file(tmp_path, same_names, "other.toml", run)
    refused(pitch_with(gait, tmp_path), "made for design 'other.toml'", "not design mimic")


def test_a_gait_result_with_nan_names_the_file_and_the_key(tmp_path):
    params = {n: 7.5 for n in MIMIC_FDCS} | {"pitch_deg": float("nan")}
    gait = gait_file(tmp_path, params)
    refused(pitch_with(gait, tmp_path), gait, "'parameters.pitch_deg' = nan", absent=("overrides",))


def test_an_infinite_bound_is_refused_at_parsing(tmp_path):
    params = {n: 7.5 for n in MIMIC_FDCS} | {"pitch_deg": 30.0}
    result = pitch_with(gait_file(tmp_path, params), tmp_path, "--kc-bound-mm-per-deg", "inf")
    assert result.exit_code == EXIT_BAD_INPUT and "finite number" in result.output
    assert not (tmp_path / "pitch").exists()


@pytest.mark.parametrize(
    ("args", "end", "steps"),
    [(["--t-end", "0.00015"], 0.0002, 2), (["--t-end", "0.00012", "--dt", "5e-05"], 0.00015, 3)],
)
def test_a_t_end_between_steps_runs_to_the_next_step_and_says_so(tmp_path, args, end, steps):
    out = tmp_path / "x.h5"
    result = invoke("simulate", "-d", "mimic", *args, "--out", str(out))
    assert result.exit_code == 0, result.output
    assert f"the flight ran {steps} whole steps, to t = {end:g} s" in result.stderr
    assert Trajectory.load(out)["t"][-1] == pytest.approx(end, abs=1e-15)


def test_a_resume_without_the_checkpoint_json_is_refused_not_restarted(tmp_path):
    sphere = SphereProblem(centre=(0.3, -0.2), lower=(-1.0, -1.0), upper=(1.0, 1.0))
    run_cmaes(sphere, SerialEvaluator(), tmp_path, Budget(evaluations=12, popsize=6))
    (tmp_path / "checkpoint.json").unlink()
    with pytest.raises(RunFolderError, match=r"checkpoint.npz is there but .*checkpoint.json"):
        run_cmaes(
            sphere, SerialEvaluator(), tmp_path, Budget(evaluations=18, popsize=6), resume=True
        )


# ---------------------------------------------------------------------------------------------
# messages


def test_echoed_input_is_not_turned_into_emoji():
    err = refused(invoke("loadcell", "-d", "mimic", "--sweep", "pitch_deg=0:100:50"), "±89°")
    assert "'pitch_deg=0:100:50'" in err and "💯" not in err


@pytest.mark.parametrize(
    ("budget", "needle"),
    [("x", "is not a table"), ({"evaluations": "8"}, "has evaluations = '8'"), (None, "missing")],
)
def test_a_damaged_budget_says_what_is_wrong_with_it(tmp_path, budget, needle):
    record = {"format_version": 1, "problem": {}, "seed": 1}
    if budget is not None:
        record["budget"] = budget
    (tmp_path / "run.json").write_text(json.dumps(record))
    with pytest.raises(RunFolderError) as err:
        read_run(tmp_path)
    assert needle in str(err.value) and "format version" not in str(err.value)


def test_an_override_error_names_the_flag_and_key(capsys):
    err = DesignError("overrides: key 'sim.pitch_deg' = nan: Input should be a finite number")
    with pytest.raises(typer.Exit) as stop, bad_input_exits():
        raise err
    assert stop.value.exit_code == EXIT_BAD_INPUT
    said = capsys.readouterr().err.strip()
    assert said == (
        "error: --pitch-deg nan (settings key sim.pitch_deg): Input should be a finite number"
    )


def test_a_nan_option_is_not_finite_not_out_of_range():
    result = invoke("synthesize", "kc", "-d", "mimic", "--q-pitch", "nan")
    assert result.exit_code == EXIT_BAD_INPUT
    assert "finite number" in result.output and "greater than" not in result.output


def special_inputs(tmp_path):
    folder = tmp_path / "folder.toml"
    folder.mkdir()
    fifo = tmp_path / "pipe.toml"
    os.mkfifo(fifo)
    return {"a folder": str(folder), "a FIFO (named pipe)": str(fifo)}


@pytest.mark.parametrize("kind", ["a folder", "a FIFO (named pipe)"])
def test_a_special_file_given_as_input_is_named_for_what_it_is(tmp_path, kind):
    path = special_inputs(tmp_path)[kind]
    x_h5 = str(tmp_path / "x.h5")
    cases = [
        (["linkage", "sweep", "-d", path], "design file"),
        (["simulate", "-d", "mimic", "--config", path, "--out", x_h5], "config file"),
        (["plot", "flight", path, "--out", str(tmp_path / "f.png")], "trajectory file"),
        (["animate", path, "--out", str(tmp_path / "a.gif")], "trajectory file"),
        (["optimize", "pitch", "-d", "mimic", "--gait", path, "--out", str(tmp_path / "p")],
         "result file"),
    ]  # fmt: skip
    for args, what in cases:
        refused(invoke(*args), f"{path} is {kind}, not a {what}", absent=("no such",))


def option_help(command: tuple[str, ...], option: str) -> str:
    """The help text of an option of a command, as --help shows it."""
    import typer.main

    group = typer.main.get_command(app)
    for name in command:
        group = group.commands[name]
    (param,) = [p for p in group.params if option in p.opts]
    return param.help


def test_the_fdc_example_of_the_help_works_on_the_default_design():
    assert "--fdc l3b=7.8" in option_help(("linkage", "solve"), "--fdc")
    result = invoke("linkage", "solve", "-d", "mimic", "--crank-deg", "0", "--fdc", "l3b=7.8")
    assert result.exit_code == 0, result.output


def test_animate_errors_are_one_line_and_echo_the_window_as_given(flight, tmp_path):
    result = invoke(
        "animate", str(flight), "--out", str(tmp_path / "a.gif"), "--t-start", "5",
        "--t-end", "10",
    )  # fmt: skip
    refused(result, "time window [5, 10] s is empty or outside the flight (0–0.002 s)")
    assert result.stderr.startswith("error: ")


def test_the_budget_defaults_have_one_home(tmp_path):
    assert Budget().evaluations == GAIT_ROLLOUTS
    assert DEFAULT_ROLLOUTS == {"gait": GAIT_ROLLOUTS, "pitch": PITCH_ROLLOUTS}
    for kind in ("gait", "pitch"):
        text = option_help(("optimize", kind), "--budget")
        assert f"[gait {GAIT_ROLLOUTS}, pitch {PITCH_ROLLOUTS}]" in text
    from aerobat.cli.optimize import _prepare

    for kind, n in DEFAULT_ROLLOUTS.items():
        out = tmp_path / kind
        budget, seed, refine = _prepare(out, False, False, None, None, None, kind, None)
        assert (budget, seed, refine) == (n, 1, 0) and not out.exists()


def test_a_ray_address_that_does_not_answer_fails_within_seconds(tmp_path):
    start = time.perf_counter()
    out = tmp_path / "gait"
    refused(
        invoke("optimize", "gait", "-d", "mimic", "--ray", "bogus:1234", "--out", str(out)),
        "--ray bogus:1234: no Ray cluster answers there (no such host",
    )
    assert time.perf_counter() - start < 30 and not out.exists()
    with pytest.raises(RayAddressError, match="Connection refused"):
        check_ray_address("127.0.0.1:1")
    with pytest.raises(RayAddressError, match="is not HOST:PORT"):
        check_ray_address("nonsense")


def test_a_ray_cluster_that_never_answers_is_given_up_on(monkeypatch):
    from aerobat.optimize.evaluators import _init_within

    class Stuck:
        @staticmethod
        def init(**kwargs):
            time.sleep(60)

    start = time.perf_counter()
    with pytest.raises(RayAddressError, match=r"no Ray cluster answered within 0\.2 s"):
        _init_within(Stuck, 0.2, "10.0.0.1:6379")
    assert time.perf_counter() - start < 5


def test_nothing_non_finite_reaches_a_run_record(tmp_path):
    sphere = SphereProblem(centre=(0.3, -0.2), lower=(-1.0, -1.0), upper=(1.0, 1.0))
    run_cmaes(sphere, SerialEvaluator(), tmp_path, Budget(evaluations=6, popsize=6))

    def refuse(constant):
        raise AssertionError(f"a run record holds {constant}")

    for name in ("run.json", "result.json", "checkpoint.json"):
        text = (tmp_path / name).read_text()
        assert "Infinity" not in text and "NaN" not in text
        json.loads(text, parse_constant=refuse)
    assert np.isfinite(json.loads((tmp_path / "result.json").read_text())["cost"])
