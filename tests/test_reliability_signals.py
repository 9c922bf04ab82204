"""Ctrl-C and SIGTERM keep what was computed: the flight so far is written marked interrupted,
an optimisation saves its generation and says how to continue, workers and temporary files do
not outlive the command, and the exit code is 128 + the signal."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass

import pytest
from typer.testing import CliRunner

from aerobat.cli import app
from aerobat.cli.common import StopRequest, stop_signals
from aerobat.design.settings import Settings
from aerobat.flight import Trajectory, simulate
from aerobat.optimize import (
    Budget,
    Evaluation,
    EvaluatorError,
    PoolEvaluator,
    SerialEvaluator,
    SphereProblem,
    gait_problem,
    run_cmaes,
)
from aerobat.optimize.cmaes import Interrupted

SPHERE = SphereProblem(centre=(0.3, -0.2, 0.7), lower=(-1.0, -1.0, -1.0), upper=(1.0, 1.0, 1.0))
EXIT = {signal.SIGINT: 130, signal.SIGTERM: 143}


def leftovers(folder) -> list[str]:
    """Temporary and probe files left in a folder."""
    return sorted(p.name for p in folder.iterdir() if p.name.startswith("."))


def children(pid: int) -> list[int]:
    """Processes whose parent is pid (Linux /proc)."""
    out = []
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                stat = open(f"/proc/{entry}/stat").read()
            except OSError:
                continue
            if int(stat.rsplit(")", 1)[1].split()[1]) == pid:
                out.append(int(entry))
    return out


def running(pid: int) -> bool:
    """Alive and not a zombie (a zombie has exited; only its exit status waits to be read)."""
    try:
        return open(f"/proc/{pid}/stat").read().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


def aerobat(*args: str) -> list[str]:
    return [sys.executable, "-m", "aerobat", *args]


#: aerobat's own entry point, run once one library function is wrapped to create a marker file
#: when the work is under way: "flight", when simulate has computed its first piece; "trim",
#: when a clamped run on trim's thread pool has returned (the others run on). The tests signal
#: then, not after a fixed sleep that a loaded machine's start-up can outlast
WATCHED = """
import pathlib, sys
marker, what = pathlib.Path(sys.argv.pop(1)), sys.argv.pop(1)
if what == "flight":
    import aerobat.flight as module
    real = module.simulate
    def simulate(*args, progress=None, **kwargs):
        def told(fraction):
            if fraction > 0:
                marker.touch()
            if progress is not None:
                progress(fraction)
        return real(*args, progress=told, **kwargs)
    module.simulate = simulate
else:
    import aerobat.trim as module
    real = module.loadcell
    def loadcell(*args, **kwargs):
        cell = real(*args, **kwargs)
        marker.touch()
        return cell
    module.loadcell = loadcell
sys.argv[0] = "aerobat"
from aerobat.__main__ import main
main()
"""


def watched(marker, what: str, *args: str) -> list[str]:
    """``aerobat *args`` that creates ``marker`` once its work (``what``) is under way."""
    return [sys.executable, "-c", WATCHED, str(marker), what, *args]


def wait_for(marker, proc: subprocess.Popen, timeout_s: float = 240.0) -> None:
    """Until ``marker`` exists (the child is at work); the child's stderr if it ended first."""
    deadline = time.time() + timeout_s
    while not marker.exists() and proc.poll() is None and time.time() < deadline:
        time.sleep(0.01)
    assert marker.exists(), proc.stderr.read() if proc.poll() is not None else "timeout"


# ---------------------------------------------------------------------------------------------
# in-process: the stop request, the flight and the optimiser


def test_the_first_signal_is_a_request_and_a_second_stops_at_once():
    stop = StopRequest()
    assert stop.reason() is None
    stop.handle(signal.SIGTERM, None)
    assert stop.reason() == "interrupted by SIGTERM" and stop.exit_code == 143
    with pytest.raises(KeyboardInterrupt, match="second signal"):
        stop.handle(signal.SIGINT, None)
    ctrl_c = StopRequest()
    ctrl_c.handle(signal.SIGINT, None)
    assert ctrl_c.exit_code == 130 and "Ctrl-C" in ctrl_c.reason()


def test_a_real_sigterm_inside_stop_signals_is_recorded_not_fatal():
    before = signal.getsignal(signal.SIGTERM)
    with stop_signals() as stop:
        os.kill(os.getpid(), signal.SIGTERM)
        time.sleep(0.01)  # the handler runs between bytecodes
        assert stop.reason() == "interrupted by SIGTERM"
    assert signal.getsignal(signal.SIGTERM) is before


def test_simulate_stops_when_asked_and_keeps_the_samples_so_far():
    settings = Settings().with_overrides(sim={"t_end_s": 0.05})
    calls = []

    def stop_after_two():
        calls.append(1)
        return "interrupted by a test" if len(calls) == 2 else None

    traj = simulate("mimic", settings, chunks=5, should_stop=stop_after_two)
    assert traj.status == "interrupted" and not traj.ok
    assert traj.reason == "stopped at t = 0.0200 s of 0.05 s: interrupted by a test"
    assert traj["t"][-1] == pytest.approx(0.02) and traj["t"].shape == (21,)
    whole = simulate("mimic", settings, chunks=5)
    assert (whole["x_W"][:21] == traj["x_W"]).all()  # the same samples, cut


def test_run_cmaes_writes_an_interrupted_result_with_the_best_so_far(tmp_path):
    asked = iter([None, None, "interrupted by a test"])
    with pytest.raises(Interrupted, match="after generation 3"):
        run_cmaes(
            SPHERE,
            SerialEvaluator(),
            tmp_path,
            Budget(evaluations=60, popsize=6),
            should_stop=lambda: next(asked),
        )
    result = json.loads((tmp_path / "result.json").read_text())
    assert result["status"] == "interrupted" and "a test after generation 3" in result["reason"]
    assert result["evaluations"] == 18 and result["parameters"] is not None
    resumed = run_cmaes(
        SPHERE, SerialEvaluator(), tmp_path, Budget(evaluations=60, popsize=6), resume=True
    )
    assert resumed["status"] == "ok" and resumed["evaluations"] == 60


@dataclass(frozen=True)
class SlowProblem:
    """Each evaluation sleeps (a rollout that takes long)."""

    seconds: float = 30.0
    kind: str = "slow"
    lower: tuple = (0.0,)
    upper: tuple = (1.0,)

    def evaluate(self, x) -> Evaluation:
        time.sleep(self.seconds)
        return Evaluation(tuple(x), 0.0, "ok", "", self.seconds)


def test_cancelling_a_busy_pool_kills_its_workers_at_once():
    pool = PoolEvaluator(2)
    workers = []
    outcome = {}

    def evaluate():
        try:
            pool.map(SlowProblem(), [(0.1,), (0.2,)])
        except EvaluatorError as err:
            outcome["error"] = err

    thread = threading.Thread(target=evaluate)
    thread.start()
    deadline = time.time() + 60
    while len(workers) < 2 and time.time() < deadline:
        workers = list(pool._pool._processes or {})
        time.sleep(0.1)
    time.sleep(1.0)  # the workers are asleep in their evaluations
    start = time.perf_counter()
    pool.close(cancel=True)
    thread.join(timeout=30)
    assert time.perf_counter() - start < 10  # not the 30 s of the evaluations
    assert not thread.is_alive() and "worker process died" in str(outcome.get("error"))
    assert workers and not any(running(pid) for pid in workers)


# ---------------------------------------------------------------------------------------------
# real signals to real processes


@pytest.mark.slow
@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM])
def test_a_signal_during_simulate_writes_the_flight_so_far_marked_interrupted(tmp_path, signum):
    out = tmp_path / "flight.h5"
    flying = tmp_path / "flying"
    proc = subprocess.Popen(
        watched(flying, "flight", "simulate", "-d", "mimic", "--t-end", "60", "--out", str(out)),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    wait_for(flying, proc)  # the first of the flight's 50 pieces (1.2 s) is done: 58.8 s to go
    assert proc.poll() is None, proc.stderr.read()
    proc.send_signal(signum)
    _, err = proc.communicate(timeout=60)  # stopped at the next piece: t < t_end below
    assert proc.returncode == EXIT[signum], err
    assert "Traceback" not in err and "interrupted" in err
    traj = Trajectory.load(out)
    assert traj.status == "interrupted"
    assert signal.Signals(signum).name in traj.reason and "stopped at t =" in traj.reason
    assert 0.0 < traj["t"][-1] < 60.0
    assert leftovers(tmp_path) == []


@pytest.mark.slow
def test_sigterm_on_optimize_shuts_the_pool_down_saves_and_resumes_exactly(tmp_path):
    cfg = tmp_path / "short.toml"
    cfg.write_text("[sim]\nt_end_s = 0.02\n")
    out = tmp_path / "gait"
    args = ["optimize", "gait", "-d", "mimic", "--config", str(cfg), "--budget", "48"]
    proc = subprocess.Popen(
        aerobat(*args, "--workers", "2", "--out", str(out)),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    deadline = time.time() + 240
    while not (out / "checkpoint.json").exists() and time.time() < deadline:
        time.sleep(0.01)
    kids = children(proc.pid)
    assert len(kids) >= 2, kids  # two workers (and the resource tracker)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 143, err
    assert "Traceback" not in err and "interrupted by SIGTERM after generation" in err
    time.sleep(1.0)
    assert not [pid for pid in kids if running(pid)]
    assert leftovers(out) == []
    result = json.loads((out / "result.json").read_text())
    assert result["status"] == "interrupted" and "SIGTERM" in result["reason"]
    again = err.split("continue with: ")[1].split()
    assert again[:3] == ["aerobat", "optimize", "gait"] and again[-1] == "--resume"
    # the command it printed, word for word, run in this process (no second start-up)
    done = CliRunner().invoke(app, again[1:], prog_name="aerobat")
    assert done.exit_code == 0, done.output
    resumed = json.loads((out / "result.json").read_text())
    problem = gait_problem("mimic", Settings().with_overrides(sim={"t_end_s": 0.02}))
    whole = run_cmaes(problem, SerialEvaluator(), tmp_path / "whole", Budget(evaluations=48))
    assert resumed["status"] == "ok" and resumed["evaluations"] == 48
    assert resumed["parameters"] == whole["parameters"] and resumed["cost"] == whole["cost"]


@pytest.mark.slow
def test_a_second_ctrl_c_stops_optimize_at_once_and_the_last_generation_stays(tmp_path):
    cfg = tmp_path / "slow.toml"
    # a generation of 8 rollouts of 1 s (about 0.35 s of CPU each) keeps both workers busy for
    # about 1.4 s, long after the two signals below (0.15 s and 0.25 s into it)
    cfg.write_text("[sim]\nt_end_s = 1.0\n")
    out = tmp_path / "gait"
    args = ["optimize", "gait", "-d", "mimic", "--config", str(cfg), "--budget", "400"]
    proc = subprocess.Popen(
        aerobat(*args, "--workers", "2", "--out", str(out)),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    deadline = time.time() + 240
    while not (out / "checkpoint.json").exists() and time.time() < deadline:
        time.sleep(0.01)
    kids = children(proc.pid)
    time.sleep(0.15)  # inside generation 2 (it starts within a millisecond of the checkpoint)
    proc.send_signal(signal.SIGINT)
    time.sleep(0.1)
    sent = time.perf_counter()
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert time.perf_counter() - sent < 5
    assert proc.returncode == 130, err
    assert "stopped at once by a second signal" in err and "Traceback" not in err
    assert json.loads((out / "checkpoint.json").read_text())["generations"] == 1
    time.sleep(1.0)
    assert not [pid for pid in kids if running(pid)]
    assert leftovers(out) == []


@pytest.mark.slow
def test_ctrl_c_inside_compiled_code_is_an_interruption_not_a_traceback(tmp_path):
    """A command without a stop handler (trim) interrupted while the kernel runs on threads:
    Python reports that as a SystemError chained to the KeyboardInterrupt; the CLI says it was
    interrupted, in one line, with exit code 130."""
    trimming = tmp_path / "trimming"
    proc = subprocess.Popen(
        watched(trimming, "trim", "trim", "--design", "mimic"),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        # a suite started in the background (`make test &`) inherits SIGINT ignored, and Python
        # keeps an ignored SIGINT ignored: give the child Python's default handler
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    wait_for(trimming, proc)  # the first clamped run is back; the grid's others run
    assert proc.poll() is None, proc.stderr.read()
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=30)
    assert proc.returncode == 130, err
    assert "interrupted" in err and "Traceback" not in err
