"""Resume integrity: the run folder records what defines a run, --resume refuses another run,
the checkpoint is JSON + .npz (never a pickle) and checked, the budget is at most."""

from __future__ import annotations

import json
import pickle

import numpy as np
import pytest
from typer.testing import CliRunner

from aerobat.cli import EXIT_BAD_INPUT, app
from aerobat.optimize import Budget, SerialEvaluator, SphereProblem, run_cmaes
from aerobat.optimize.cmaes import FORMAT_VERSION, RunFolderError

SPHERE = SphereProblem(centre=(0.3, -0.2, 0.7), lower=(-1.0, -1.0, -1.0), upper=(1.0, 1.0, 1.0))
BUDGET = Budget(evaluations=36, popsize=6)

runner = CliRunner()


def invoke(*args: str):
    return runner.invoke(app, list(args), prog_name="aerobat")


def rows(folder) -> list[dict]:
    return [json.loads(x) for x in (folder / "history.jsonl").read_text().splitlines()]


def without_wall(lines: list[dict]) -> list[dict]:
    return [{k: v for k, v in r.items() if k != "wall_s"} for r in lines]


class Interrupt(Exception):
    pass


class StopAfter(SerialEvaluator):
    """Evaluates k generations, then raises (a crash in the middle of generation k + 1)."""

    def __init__(self, k):
        self.left = k

    def map(self, problem, xs):
        if self.left == 0:
            raise Interrupt
        self.left -= 1
        return super().map(problem, xs)


@pytest.fixture()
def cut_run(tmp_path):
    """A sphere run stopped after 2 of its 6 generations."""
    out = tmp_path / "cut"
    with pytest.raises(Interrupt):
        run_cmaes(SPHERE, StopAfter(2), out, BUDGET, seed=4)
    return out


def test_the_run_folder_records_what_defines_the_run(cut_run):
    run = json.loads((cut_run / "run.json").read_text())
    assert run["format_version"] == FORMAT_VERSION
    assert run["problem"] == {
        "kind": "sphere",
        "centre": [0.3, -0.2, 0.7],
        "lower": [-1.0] * 3,
        "upper": [1.0] * 3,
    }
    assert run["seed"] == 4 and run["budget"]["evaluations"] == 36 and run["x0"] is None
    assert run["budget"]["popsize"] == 6


def test_a_gait_run_records_its_design_and_settings_digests(tmp_path):
    from aerobat.design.settings import Settings
    from aerobat.optimize import gait_problem

    a = gait_problem("mimic", Settings()).definition()
    b = gait_problem("ks7", Settings()).definition()
    c = gait_problem("mimic", Settings().with_overrides(sim={"t_end_s": 0.2})).definition()
    assert a["kind"] == "gait" and len(a["design_sha256"]) == 64
    assert a["design_sha256"] != b["design_sha256"]
    assert a["settings_sha256"] != c["settings_sha256"]
    assert a["design_sha256"] == c["design_sha256"]


def test_the_checkpoint_is_json_and_npz_and_loads_without_pickle(cut_run):
    meta = json.loads((cut_run / "checkpoint.json").read_text())
    assert meta["format_version"] == FORMAT_VERSION and meta["generations"] == 2
    assert meta["evaluations"] == 12
    with np.load(cut_run / "checkpoint.npz", allow_pickle=False) as f:
        assert f["z"].shape == (2, 6, 3) and f["cost"].shape == (2, 6)
        assert f["rng_keys"].shape == (3, 624)
    assert not (cut_run / "checkpoint.pkl").exists()


def test_resume_is_exact_after_a_crash(cut_run, tmp_path):
    whole = run_cmaes(SPHERE, SerialEvaluator(), tmp_path / "whole", BUDGET, seed=4)
    resumed = run_cmaes(SPHERE, SerialEvaluator(), cut_run, BUDGET, seed=4, resume=True)
    assert resumed["parameters"] == whole["parameters"] and resumed["cost"] == whole["cost"]
    assert without_wall(rows(cut_run)) == without_wall(rows(tmp_path / "whole"))


class Marker:
    """Unpickling this creates a file: proof that a pickle was loaded."""

    def __init__(self, path):
        self.path = path

    def __reduce__(self):
        return (open, (str(self.path), "w"))


def test_a_legacy_pickle_checkpoint_is_never_loaded(tmp_path):
    out = tmp_path / "old"
    out.mkdir()
    marker = tmp_path / "pickle-was-loaded"
    (out / "checkpoint.pkl").write_bytes(pickle.dumps(Marker(marker)))
    with pytest.raises(RunFolderError, match="older aerobat, a pickle"):
        run_cmaes(SPHERE, SerialEvaluator(), out, BUDGET, resume=True)
    assert not marker.exists()


@pytest.mark.parametrize(
    ("change", "field"),
    [
        ({"seed": 5}, "seed"),
        ({"budget": Budget(evaluations=36, popsize=8)}, "population size"),
        ({"budget": Budget(evaluations=36, popsize=6, sigma0=0.3)}, "initial step"),
        ({"budget": Budget(evaluations=36, popsize=6, refine=4)}, "refinement budget"),
        ({"x0": (0.0, 0.0, 0.0)}, "start point"),
        ({"problem": SphereProblem((0.1, 0.1, 0.1), (-1.0,) * 3, (1.0,) * 3)}, "centre"),
        ({"budget": Budget(evaluations=24, popsize=6)}, "--budget 24 is smaller"),
    ],
)
def test_resume_refuses_another_run_naming_the_field(cut_run, change, field):
    args = {"problem": SPHERE, "budget": BUDGET, "seed": 4, "x0": None, **change}
    before = (cut_run / "history.jsonl").read_bytes()
    with pytest.raises(RunFolderError, match=field):
        run_cmaes(
            args["problem"],
            SerialEvaluator(),
            cut_run,
            args["budget"],
            seed=args["seed"],
            x0=args["x0"],
            resume=True,
        )
    assert (cut_run / "history.jsonl").read_bytes() == before


def test_a_larger_budget_extends_the_run_as_if_it_had_been_given_from_the_start(tmp_path):
    notes = []
    short = Budget(evaluations=15, popsize=6)  # ends inside generation 3
    run_cmaes(SPHERE, SerialEvaluator(), tmp_path / "ext", short, seed=7)
    extended = run_cmaes(
        SPHERE, SerialEvaluator(), tmp_path / "ext", BUDGET, seed=7, resume=True, log=notes.append
    )
    whole = run_cmaes(SPHERE, SerialEvaluator(), tmp_path / "whole", BUDGET, seed=7)
    assert any("extending the run's budget from 15 to 36" in n for n in notes)
    assert any("dropped 3 lines" in n for n in notes)  # the trimmed generation, run again
    assert extended["parameters"] == whole["parameters"] and extended["evaluations"] == 36
    assert without_wall(rows(tmp_path / "ext")) == without_wall(rows(tmp_path / "whole"))
    assert json.loads((tmp_path / "ext" / "run.json").read_text())["budget"]["evaluations"] == 36


def test_the_budget_is_at_most_the_last_generation_trimmed(tmp_path):
    result = run_cmaes(SPHERE, SerialEvaluator(), tmp_path, Budget(evaluations=10, popsize=6))
    assert result["evaluations"] == 10 and len(rows(tmp_path)) == 10
    assert [r["generation"] for r in rows(tmp_path)] == [0] * 6 + [1] * 4
    assert result["generations"] == 2


def test_the_refinement_is_at_most_its_budget(tmp_path):
    budget = Budget(evaluations=12, popsize=6, refine=3)
    result = run_cmaes(SPHERE, SerialEvaluator(), tmp_path, budget)
    assert sum(1 for r in rows(tmp_path) if r.get("refine")) == 3
    assert result["evaluations"] == 15


def test_a_fresh_run_in_a_folder_that_holds_a_run_is_refused_unless_overwriting(cut_run):
    before = {p.name: p.read_bytes() for p in cut_run.iterdir()}
    with pytest.raises(RunFolderError, match=r"holds a run.*--resume.*--force"):
        run_cmaes(SPHERE, SerialEvaluator(), cut_run, BUDGET, seed=4, overwrite=False)
    assert {p.name: p.read_bytes() for p in cut_run.iterdir()} == before
    result = run_cmaes(SPHERE, SerialEvaluator(), cut_run, BUDGET, seed=4, overwrite=True)
    assert result["evaluations"] == 36 and len(rows(cut_run)) == 36


def test_a_history_cut_before_the_checkpoint_is_an_error_naming_the_file(cut_run):
    data = (cut_run / "history.jsonl").read_bytes()
    (cut_run / "history.jsonl").write_bytes(data[: len(data) // 2])
    with pytest.raises(RunFolderError, match=r"history\.jsonl.*shorter"):
        run_cmaes(SPHERE, SerialEvaluator(), cut_run, BUDGET, seed=4, resume=True)


def test_a_changed_history_is_an_error_naming_the_file(cut_run):
    lines = (cut_run / "history.jsonl").read_text().splitlines()
    row = json.loads(lines[3])
    row["cost"] = 1e-9
    edited = "\n".join([*lines[:3], json.dumps(row), *lines[4:]]) + "\n"
    (cut_run / "history.jsonl").write_text(edited)
    with pytest.raises(RunFolderError, match=r"history\.jsonl"):
        run_cmaes(SPHERE, SerialEvaluator(), cut_run, BUDGET, seed=4, resume=True)


def test_a_partial_last_history_line_is_dropped_with_a_note_and_resume_stays_exact(
    cut_run, tmp_path
):
    with (cut_run / "history.jsonl").open("a") as f:
        f.write('{"generation": 2, "x": [0.1, 0.2')  # a crash in the middle of a line
    notes = []
    resumed = run_cmaes(
        SPHERE, SerialEvaluator(), cut_run, BUDGET, seed=4, resume=True, log=notes.append
    )
    whole = run_cmaes(SPHERE, SerialEvaluator(), tmp_path / "whole", BUDGET, seed=4)
    assert any("dropped 1 lines" in n and "partial" in n for n in notes)
    assert resumed["parameters"] == whole["parameters"]


@pytest.mark.parametrize(
    ("name", "damage", "message"),
    [
        ("checkpoint.npz", b"not a zip file", r"checkpoint\.npz: damaged"),
        ("checkpoint.json", b'{"format_version": 1, "genera', r"checkpoint\.json: damaged"),
        ("checkpoint.json", b'{"format_version": 99}', r"checkpoint\.json: format version 99"),
        ("run.json", b"[1, 2", r"run\.json: damaged"),
    ],
)
def test_a_damaged_checkpoint_is_an_error_naming_the_file(cut_run, name, damage, message):
    (cut_run / name).write_bytes(damage)
    with pytest.raises(RunFolderError, match=message):
        run_cmaes(SPHERE, SerialEvaluator(), cut_run, BUDGET, seed=4, resume=True)


def test_a_checkpoint_that_does_not_replay_is_refused(cut_run):
    with np.load(cut_run / "checkpoint.npz") as f:
        arrays = dict(f)
    arrays["z"][1, 0, 0] += 1e-12
    np.savez(cut_run / "checkpoint.npz", **arrays)
    with pytest.raises(RunFolderError, match="generation 1 does not replay"):
        run_cmaes(SPHERE, SerialEvaluator(), cut_run, BUDGET, seed=4, resume=True)


# ---------------------------------------------------------------------------------------------
# the command line


@pytest.fixture()
def gait_run(tmp_path):
    """`aerobat optimize gait` on mimic: 8 rollouts of 0.02 s (one generation)."""
    cfg = tmp_path / "short.toml"
    cfg.write_text("[sim]\nt_end_s = 0.02\n")
    out = tmp_path / "gait"
    args = ["optimize", "gait", "-d", "mimic", "--config", str(cfg), "--workers", "1"]
    result = invoke(*args, "--budget", "8", "--out", str(out))
    assert result.exit_code == 0, result.output
    return out, cfg, args


def test_cli_resume_with_another_design_or_config_is_refused(gait_run, tmp_path):
    out, cfg, args = gait_run
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    other = tmp_path / "other.toml"
    other.write_text("[sim]\nt_end_s = 0.03\n")
    for swap, field in (({"mimic": "ks7"}, "design"), ({str(cfg): str(other)}, "settings")):
        changed = [swap.get(a, a) for a in args]
        result = invoke(*changed, "--out", str(out), "--resume")
        assert result.exit_code == EXIT_BAD_INPUT, result.output
        assert f"its {field}" in result.stderr and "run.json" in result.stderr
        assert "Traceback" not in result.output
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before


def test_cli_a_fresh_run_needs_force_in_a_folder_that_holds_a_run(gait_run):
    out, _, args = gait_run
    before = (out / "history.jsonl").read_bytes()
    result = invoke(*args, "--budget", "8", "--out", str(out))
    assert result.exit_code == EXIT_BAD_INPUT
    assert "holds a run" in result.stderr and "--force" in result.stderr
    assert (out / "history.jsonl").read_bytes() == before
    result = invoke(*args, "--budget", "8", "--seed", "2", "--out", str(out), "--force")
    assert result.exit_code == 0, result.output
    assert json.loads((out / "run.json").read_text())["seed"] == 2


def test_cli_resume_takes_the_runs_budget_and_seed_and_a_larger_budget_extends(gait_run):
    out, _, args = gait_run
    result = invoke(*args, "--out", str(out), "--resume")
    assert result.exit_code == 0, result.output
    assert json.loads((out / "result.json").read_text())["evaluations"] == 8
    result = invoke(*args, "--out", str(out), "--resume", "--budget", "12")
    assert result.exit_code == 0, result.output
    assert "extending the run's budget from 8 to 12" in result.stderr
    assert json.loads((out / "result.json").read_text())["evaluations"] == 12
    result = invoke(*args, "--out", str(out), "--resume", "--seed", "3")
    assert result.exit_code == EXIT_BAD_INPUT and "its seed is 1" in result.stderr


def test_cli_a_damaged_checkpoint_is_one_line_on_stderr(gait_run):
    out, _, args = gait_run
    (out / "checkpoint.npz").write_bytes(b"garbage")
    result = invoke(*args, "--out", str(out), "--resume")
    assert result.exit_code == EXIT_BAD_INPUT
    assert result.stderr.startswith("error: ") and "checkpoint.npz: damaged" in result.stderr
    assert result.stderr.strip().count("\n") == 0


class RobustSphere(SphereProblem):
    """The sphere with a cost recorded as the robust pitch search records its own."""

    def definition(self) -> dict:
        return {**super().definition(), "cost": "robust", "starts": [[10.0, 0.0]]}


def test_resume_without_the_robust_cost_of_a_robust_run_is_refused_naming_the_cost(tmp_path):
    """Issue 28 item 4: a --robust pitch search resumed without --robust went on with the
    other cost (only the fields of the command line's problem were compared)."""
    out = tmp_path / "robust"
    robust = RobustSphere(SPHERE.centre, SPHERE.lower, SPHERE.upper)
    with pytest.raises(Interrupt):
        run_cmaes(robust, StopAfter(2), out, BUDGET, seed=4)
    before = (out / "run.json").read_bytes()
    with pytest.raises(RunFolderError, match=r"its cost .* is \"robust\""):
        run_cmaes(SPHERE, SerialEvaluator(), out, BUDGET, seed=4, resume=True)
    assert (out / "run.json").read_bytes() == before
