"""CMA-ES with every evaluator on a cheap analytic problem, resume equivalence, and failed
rollouts recorded in the history instead of crashing the run."""

from __future__ import annotations

import json

import numpy as np
import pytest

from aerobat.design.settings import Settings
from aerobat.optimize import (
    FAIL_PENALTY,
    Budget,
    PoolEvaluator,
    SerialEvaluator,
    SphereProblem,
    gait_problem,
    run_cmaes,
    seed_cost,
)

SPHERE = SphereProblem(centre=(0.3, -0.2, 0.7), lower=(-1.0, -1.0, -1.0), upper=(1.0, 1.0, 1.0))
BUDGET = Budget(evaluations=120, popsize=6)


def test_cmaes_finds_the_sphere_minimum(tmp_path):
    result = run_cmaes(SPHERE, SerialEvaluator(), tmp_path, BUDGET, seed=3)
    best = np.array(list(result["parameters"].values()))
    assert np.abs(best - SPHERE.centre).max() < 0.05
    assert result["evaluations"] >= 100
    lines = (tmp_path / "history.jsonl").read_text().splitlines()
    assert len(lines) == result["evaluations"]
    assert json.loads((tmp_path / "result.json").read_text())["cost"] == result["cost"]


def test_cmaes_searches_one_parameter_and_resumes_it_exactly(tmp_path):
    # the pitch gain of a design with one FDC
    line = SphereProblem(centre=(0.3,), lower=(-1.0,), upper=(1.0,))
    result = run_cmaes(line, SerialEvaluator(), tmp_path / "whole", Budget(evaluations=80), seed=2)
    assert abs(result["parameters"]["x0"] - 0.3) < 1e-3 and result["evaluations"] == 80
    run_cmaes(line, SerialEvaluator(), tmp_path / "cut", Budget(evaluations=40), seed=2)
    resumed = run_cmaes(
        line, SerialEvaluator(), tmp_path / "cut", Budget(evaluations=80), seed=2, resume=True
    )
    assert resumed["parameters"] == result["parameters"]


def test_pool_evaluator_gives_the_serial_result(tmp_path):
    serial = run_cmaes(SPHERE, SerialEvaluator(), tmp_path / "s", BUDGET, seed=5)
    pool = PoolEvaluator(2)
    try:
        pooled = run_cmaes(SPHERE, pool, tmp_path / "p", BUDGET, seed=5)
    finally:
        pool.close()
    assert pooled["parameters"] == serial["parameters"]
    assert pooled["cost"] == serial["cost"]


class Interrupt(Exception):
    pass


class StopAfter(SerialEvaluator):
    """Evaluates k generations, then raises (a Ctrl-C in the middle of generation k + 1)."""

    def __init__(self, k):
        self.left = k

    def map(self, problem, xs):
        if self.left == 0:
            raise Interrupt
        self.left -= 1
        return super().map(problem, xs)


def test_resume_reaches_the_uninterrupted_result(tmp_path):
    whole = run_cmaes(SPHERE, SerialEvaluator(), tmp_path / "whole", BUDGET, seed=9)
    with pytest.raises(Interrupt):
        run_cmaes(SPHERE, StopAfter(4), tmp_path / "cut", BUDGET, seed=9)
    resumed = run_cmaes(SPHERE, SerialEvaluator(), tmp_path / "cut", BUDGET, seed=9, resume=True)
    assert resumed["parameters"] == whole["parameters"]
    assert resumed["evaluations"] == whole["evaluations"]
    a = (tmp_path / "whole" / "history.jsonl").read_text().splitlines()
    b = (tmp_path / "cut" / "history.jsonl").read_text().splitlines()
    strip = [{k: v for k, v in json.loads(x).items() if k != "wall_s"} for x in a]
    strip_b = [{k: v for k, v in json.loads(x).items() if k != "wall_s"} for x in b]
    assert strip == strip_b


def test_resume_without_a_checkpoint_says_so(tmp_path):
    with pytest.raises(ValueError, match="no checkpoint"):
        run_cmaes(SPHERE, SerialEvaluator(), tmp_path, BUDGET, resume=True)


def test_failed_rollouts_get_a_penalty_and_their_reason(tmp_path):
    # a rod allowed to stretch 1 µm only: every rollout stops early
    base = Settings().with_overrides(sim={"t_end_s": 0.02}, springs={"rod_stretch_limit_m": 1e-6})
    problem = gait_problem("mimic", base)
    result = run_cmaes(problem, SerialEvaluator(), tmp_path, Budget(evaluations=4, popsize=2))
    rows = [json.loads(x) for x in (tmp_path / "history.jsonl").read_text().splitlines()]
    assert rows and all(r["status"] == "failed" for r in rows)
    assert all("rod" in r["reason"] for r in rows)
    assert all(FAIL_PENALTY / 2 <= r["cost"] <= FAIL_PENALTY for r in rows)
    assert np.isfinite(result["cost"])


def test_seed_cost_sums_the_weighted_integrand():
    t = np.linspace(0, 1, 11)
    data = {
        "t": t,
        "angular_momentum_W": np.tile([0.0, 1e-2, 0.0], (11, 1)),
        "v_W": np.tile([2.0, 0.0, 0.0], (11, 1)),
        "pitch": np.full(11, 0.5),
    }
    from aerobat.optimize import Weights

    w = Weights(w1=10.0, w2=1.0, w3=4.0)
    assert seed_cost(data, w) == pytest.approx((10 * 1e-4 + 4.0) * 1.0)
    assert seed_cost(data, w, pitch_ref=0.0) == pytest.approx((1e-3 + 4.0 + 4 * 0.25) * 1.0)


@pytest.mark.slow
def test_ray_evaluator_gives_the_serial_result(tmp_path):
    ray = pytest.importorskip("ray")
    from aerobat.optimize import RayEvaluator

    serial = run_cmaes(SPHERE, SerialEvaluator(), tmp_path / "s", BUDGET, seed=5)
    evaluator = RayEvaluator("local", num_cpus=2)  # a local Ray instance started by the test
    try:
        assert ray.is_initialized()
        remote = run_cmaes(SPHERE, evaluator, tmp_path / "r", BUDGET, seed=5)
    finally:
        ray.shutdown()
    assert remote["parameters"] == serial["parameters"]
    assert remote["cost"] == serial["cost"]


def test_local_refinement_improves_on_cmaes_and_is_recorded(tmp_path):
    short = Budget(evaluations=12, popsize=6)
    plain = run_cmaes(SPHERE, SerialEvaluator(), tmp_path / "plain", short, seed=2)
    refined = run_cmaes(
        SPHERE,
        SerialEvaluator(),
        tmp_path / "refined",
        Budget(evaluations=12, popsize=6, refine=60),
        seed=2,
    )
    assert refined["cost"] < plain["cost"]
    assert refined["evaluations"] > plain["evaluations"]
    rows = [
        json.loads(x) for x in (tmp_path / "refined" / "history.jsonl").read_text().splitlines()
    ]
    assert sum(1 for r in rows if r.get("refine")) == refined["evaluations"] - plain["evaluations"]


@pytest.mark.slow
def test_ctrl_c_keeps_the_checkpoint_and_resume_finishes(tmp_path):
    """SIGINT to `aerobat optimize gait` after a generation: exit 130, the checkpoint stays
    and --resume (with the run's own budget) completes the run."""
    import signal
    import subprocess
    import sys
    import time

    out = tmp_path / "gait"
    cfg = tmp_path / "short.toml"
    cfg.write_text("[sim]\nt_end_s = 0.02\n")
    cmd = [
        sys.executable,
        "-m",
        "aerobat",
        "optimize",
        "gait",
        "--design",
        "mimic",
        "--config",
        str(cfg),
        "--workers",
        "1",
        "--out",
        str(out),
    ]
    proc = subprocess.Popen(
        [*cmd, "--budget", "80"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )
    deadline = time.time() + 240
    while not (out / "checkpoint.json").exists() and time.time() < deadline:
        time.sleep(0.01)
    assert (out / "checkpoint.json").exists(), proc.stderr.read() if proc.poll() else "timeout"
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert "--resume" in err
    # the resume in this process (the same command line, without a second start-up)
    from typer.testing import CliRunner

    from aerobat.cli import app

    done = CliRunner().invoke(app, [*cmd[3:], "--resume"])
    assert done.exit_code == 0, done.output
    assert json.loads((out / "result.json").read_text())["evaluations"] == 80


def test_cli_gait_writes_result_history_and_best_rollout_with_refinement(tmp_path):
    from typer.testing import CliRunner

    from aerobat.cli import app

    cfg = tmp_path / "short.toml"
    cfg.write_text("[sim]\nt_end_s = 0.02\n")
    out = tmp_path / "gait"
    result = CliRunner().invoke(
        app,
        [
            "optimize",
            "gait",
            "--design",
            "mimic",
            "--config",
            str(cfg),
            "--budget",
            "8",
            "--refine",
            "5",
            "--workers",
            "1",
            "--out",
            str(out),
        ],
    )
    assert result.exit_code == 0, result.output
    saved = json.loads((out / "result.json").read_text())
    rows = [json.loads(x) for x in (out / "history.jsonl").read_text().splitlines()]
    n_refine = sum(1 for r in rows if r.get("refine"))
    assert 1 <= n_refine <= 6 and saved["evaluations"] == len(rows)
    assert set(saved["parameters"]) == {"l3b", "l3c", "l8b", "l10b", "pitch_deg"}
    assert (out / "best.h5").stat().st_size > 0
