"""Signals at any moment: during the start-up imports, while the workers start, just after the
work finished. Every case exits 130 (SIGINT) or 143 (SIGTERM) without a traceback, keeps what
was finished, and says what is true.

The assertions hold whenever the signal lands, so the tests do not depend on timing: where a
moment cannot be hit exactly (the workers' imports), signals are sent throughout it."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time

import pytest
from tests.test_reliability_signals import children, leftovers
from typer.testing import CliRunner

from aerobat.cli import app
from aerobat.flight import Trajectory
from aerobat.optimize import PoolEvaluator, SphereProblem

runner = CliRunner()
EXIT = {signal.SIGINT: 130, signal.SIGTERM: 143}
SPHERE = SphereProblem(centre=(0.3, -0.2), lower=(-1.0, -1.0), upper=(1.0, 1.0))


def aerobat(*args: str) -> list[str]:
    return [sys.executable, "-m", "aerobat", *args]


def in_own_group(**kwargs) -> subprocess.Popen:
    """A child in a process group of its own (as a terminal's foreground job), SIGINT at its
    default (a suite started in the background inherits it ignored)."""
    return subprocess.Popen(
        kwargs.pop("args"),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
        **kwargs,
    )


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM])
def test_workers_started_under_a_rain_of_signals_survive_it(signum):
    """The pool's workers are signalled every few milliseconds from their fork through their
    start-up imports (a second) to their first results: they hold the signals back until they
    ignore them, so none dies (a Ctrl-C there used to kill one: "a worker process died")."""
    pool = PoolEvaluator(2)
    done = threading.Event()
    hit = set()

    def rain():
        while not done.is_set():
            for pid in list(pool._pool._processes or {}):
                try:
                    os.kill(pid, signum)
                    hit.add(pid)
                except ProcessLookupError:
                    pass
            time.sleep(0.003)

    thread = threading.Thread(target=rain)
    thread.start()
    try:
        results = pool.map(SPHERE, [(0.1, 0.2), (0.3, 0.4), (0.5, 0.6), (0.7, 0.8)])
    finally:
        done.set()
        thread.join()
        pool.close()
    assert [r.status for r in results] == ["ok"] * 4
    assert len(hit) == 2


def test_a_sigterm_just_after_the_flight_finished_exits_143_and_says_the_file_is_whole(
    tmp_path, monkeypatch
):
    """The signal comes after the last step: the flight is complete and written (status ok),
    the command says so and exits 143 (it used to exit 0, or die with 143 and say nothing)."""
    import aerobat.cli.simulate as cli

    fly = cli._fly

    def fly_then_sigterm(*args):
        traj = fly(*args)
        os.kill(os.getpid(), signal.SIGTERM)  # inside stop_signals: a request, recorded
        time.sleep(0.01)
        return traj

    monkeypatch.setattr(cli, "_fly", fly_then_sigterm)
    out = tmp_path / "flight.h5"
    result = runner.invoke(
        app, ["simulate", "-d", "mimic", "--t-end", "0.002", "--out", str(out)], prog_name="a"
    )
    assert result.exit_code == 143, result.output
    assert "after the flight finished" in result.stderr and "status ok" in result.stderr
    assert Trajectory.load(out).status == "ok" and leftovers(tmp_path) == []


def test_a_sigterm_after_the_best_rollout_is_written_says_the_run_is_complete(
    tmp_path, monkeypatch
):
    import aerobat.cli.optimize as cli

    write_best = cli._write_best

    def write_best_then_sigterm(*args):
        write_best(*args)
        os.kill(os.getpid(), signal.SIGTERM)  # inside stop_signals: a request, recorded
        time.sleep(0.01)

    monkeypatch.setattr(cli, "_write_best", write_best_then_sigterm)
    cfg = tmp_path / "short.toml"
    cfg.write_text("[sim]\nt_end_s = 0.002\n")
    out = tmp_path / "gait"
    args = ["optimize", "gait", "-d", "mimic", "--config", str(cfg), "--budget", "8"]
    result = runner.invoke(app, [*args, "--workers", "1", "--out", str(out)], prog_name="a")
    assert result.exit_code == 143, result.output
    assert "after the run finished; its results in" in result.stderr
    assert json.loads((out / "result.json").read_text())["status"] == "ok"
    assert (out / "best.h5").exists()


def test_a_signal_before_the_first_generation_saves_nothing_and_says_so(tmp_path, monkeypatch):
    import aerobat.optimize as opt

    make = opt.make_evaluator

    def make_then_ctrl_c(*args):
        evaluator = make(*args)
        os.kill(os.getpid(), signal.SIGINT)  # inside stop_signals: a request, recorded
        time.sleep(0.01)
        return evaluator

    monkeypatch.setattr(opt, "make_evaluator", make_then_ctrl_c)
    out = tmp_path / "gait"
    result = runner.invoke(
        app,
        ["optimize", "gait", "-d", "mimic", "--workers", "1", "--out", str(out)],
        prog_name="aerobat",
    )
    assert result.exit_code == 130, result.output
    err = result.stderr
    assert "before the first generation" in err and "nothing (the run had not started)" in err
    assert "start it again with: aerobat optimize gait" in err and "--resume" not in err
    assert not (out / "run.json").exists()


def importing_numpy(pid: int) -> bool:
    """Whether the process has begun to import numpy (its compiled core is mapped): aerobat's
    entry point, which sets the signal handlers first, is then running the start-up imports."""
    try:
        with open(f"/proc/{pid}/maps") as maps:
            return "_multiarray_umath" in maps.read()
    except OSError:
        return False


@pytest.mark.slow
@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM])
def test_a_signal_at_any_moment_of_start_up_is_one_line_and_128_plus_it(tmp_path, signum):
    """From the start-up imports (numpy, numba, typer, the library: about a second) through the
    checks to the flight: whenever the signal lands, one line, no traceback, 128 + the signal.
    The clock starts when the child imports numpy, i.e. once aerobat's entry point runs (the
    interpreter's own first instants, importing its site module, are CPython's: a Ctrl-C there
    is CPython's "Fatal Python error", docs/reliability.md §3)."""
    for k, delay in enumerate((0.0, 0.2, 0.6, 1.2, 2.5)):
        out = tmp_path / f"flight{k}.h5"
        args = ["simulate", "-d", "mimic", "--t-end", "60", "--out", str(out)]
        proc = in_own_group(args=aerobat(*args))
        deadline = time.time() + 60
        while not importing_numpy(proc.pid) and time.time() < deadline:
            time.sleep(0.002)
        time.sleep(delay)
        os.killpg(proc.pid, signum)
        _, err = proc.communicate(timeout=120)
        assert proc.returncode == EXIT[signum], (delay, err)
        assert "Traceback" not in err and "interrupted" in err, (delay, err)
        assert len(err.strip().splitlines()) <= 2, (delay, err)
        if out.exists():  # the flight had begun: the samples so far, marked interrupted
            assert Trajectory.load(out).status == "interrupted"
        assert leftovers(tmp_path) == []


@pytest.mark.slow
def test_ctrl_c_to_the_group_while_the_workers_start_is_an_interruption(tmp_path):
    """SIGINT to the whole process group (as a terminal sends it) the moment the two workers
    exist, i.e. while they import: exit 130 after the generation in hand, no worker traceback,
    no "worker process died", and every file the message lists is there."""
    cfg = tmp_path / "short.toml"
    cfg.write_text("[sim]\nt_end_s = 0.002\n")
    out = tmp_path / "gait"
    args = ["optimize", "gait", "-d", "mimic", "--config", str(cfg), "--budget", "16"]
    proc = in_own_group(args=aerobat(*args, "--workers", "2", "--out", str(out)))
    deadline = time.time() + 240
    while len(children(proc.pid)) < 3 and time.time() < deadline:  # 2 workers and the tracker
        time.sleep(0.01)
    os.killpg(proc.pid, signal.SIGINT)
    _, err = proc.communicate(timeout=240)
    assert proc.returncode == 130, err
    assert "Traceback" not in err and "worker process died" not in err
    assert "interrupted by SIGINT (Ctrl-C)" in err
    saved = err.split("saved in ")[1].split("; ")[0]
    for name in ("run.json", "checkpoint.json", "history.jsonl", "result.json"):
        if name in saved:
            assert (out / name).exists(), (name, err)
    if "checkpoint.json" in saved:
        generations = json.loads((out / "checkpoint.json").read_text())["generations"]
        assert f"generation {generations}," in saved
    assert leftovers(out) == []
