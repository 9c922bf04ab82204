"""The MIMIC pipeline for any design (``aerobat pipeline``): its stage graph and keys, the
reference stages only where the design has a reference, quick mode on a design the project has
never seen, reuse by key, --force and its manifest, interrupted optimisations resumed.

The new design (:func:`serial_fourbars`) is what a new user would write: two four-bars in series
(crank → coupler → humerus; humerus → radius → a rocker to the body), zero-length bushing rods
as in ks7, 2 FDCs. Its rods are softened as ks7's are (3e4 N/m, 5 N·s/m, in the design file) so
that it flies at the default step dt = 1e-4 s.
"""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import pytest
from typer.testing import CliRunner

from aerobat.cli import EXIT_BAD_INPUT, app
from aerobat.design import DesignError, design_from_dict, load_design
from aerobat.design.settings import Settings
from aerobat.flight import Trajectory
from aerobat.outcome import Status
from aerobat.pipeline import (
    QUICK,
    QUICK_SEARCH_ROLLOUTS,
    Budgets,
    PipelineInputError,
    PipelineInterrupted,
    _Run,
    pipeline_stages,
    quick_budgets,
    run_pipeline,
)
from aerobat.stages import MANIFEST, Manifest, planned_files, stage_keys
from aerobat.summary import outcome_of, unlisted_keys
from aerobat.synthesis import dump_design_toml

SRC = "a new user's design (tests/test_pipeline.py)"


def serial_fourbars() -> dict:
    """Two four-bars in series, 2 FDCs (the coupler ``b`` and the radius rocker ``e``, ±10 %),
    zero-length bushing rods; every one of its 9 FDC corners revolves (checked by the test
    below). KS plane: y outward, z up, mm; the crank and shoulder pivots are ks7's."""

    def length(mm):
        return {"value_mm": mm, "source": SRC}

    def fdc(mm):
        return {
            "nominal_mm": mm,
            "min_mm": 0.9 * mm,
            "max_mm": 1.1 * mm,
            "source": SRC,
            "bounds_source": SRC,
        }

    def rod(name, ks_link, massed_link, point):
        return {
            "name": name,
            "ks_link": ks_link,
            "ks_point": point,
            "massed_link": massed_link,
            "massed_point": point,
            "k_n_m": 3.0e4,  # ks7's: the default rods need a smaller step (the `check` branch)
            "b_ns_m": 5.0,
            "source": SRC,
        }

    return {
        "design": {"name": "serial_fourbars", "description": "two four-bars in series, 2 FDCs"},
        "lengths": {n: length(v) for n, v in {"a": 7.5, "r": 15.0, "h": 50.0, "p": 25.0}.items()}
        | {"s": length(90.0)},
        "fdcs": {"b": fdc(35.0), "e": fdc(50.0)},
        "stationary": {
            "j1": {"y_mm": -10.0, "z_mm": -9.8, "source": SRC},
            "j5": {"y_mm": 20.67, "z_mm": 7.52, "source": SRC},
            "j7": {"y_mm": 20.0, "z_mm": 25.0, "source": SRC},
        },
        "links": {
            "L1": {"angle": "t1", "points": {"j1": [], "j2": [["a", 0.0]]}, "source": SRC},
            "L2": {"angle": "t2", "points": {"j2": [], "j4": [["b", 0.0]]}, "source": SRC},
            "L3": {
                "angle": "t3",
                "points": {"j5": [], "j4": [["r", 280.0]], "j6": [["h", 0.0]]},
                "source": SRC,
            },
            "L4": {
                "angle": "t4",
                "points": {"j6": [], "j8": [["p", 150.0]], "tip": [["s", 0.0]]},
                "source": SRC,
            },
            "L5": {"angle": "t5", "points": {"j7": [], "j8": [["e", 0.0]]}, "source": SRC},
        },
        "joints": {
            "j1": ["ground", "L1"],
            "j2": ["L1", "L2"],
            "j4": ["L2", "L3"],
            "j5": ["ground", "L3"],
            "j6": ["L3", "L4"],
            "j7": ["ground", "L5"],
            "j8": ["L4", "L5"],
        },
        "loops": [{"name": "loop1", "closes_at": "j4"}, {"name": "loop2", "closes_at": "j8"}],
        "cranks": [{"link": "L1", "joint": "j1", "phase_deg": 0.0, "source": SRC}],
        "assembly": {
            "crank_deg": -90.0,
            "guess_deg": {"t2": 16.76, "t3": 0.93, "t4": 80.46, "t5": -45.97},
            "source": SRC,
        },
        "wing": {"humerus": "L3", "radius": "L4", "tip": "tip"},
        "rods": [rod("humerus_drive", "L2", "L3", "j4"), rod("radius_drive", "L5", "L4", "j8")],
    }


@pytest.fixture(scope="module")
def new_design(tmp_path_factory):
    path = tmp_path_factory.mktemp("designs") / "serial_fourbars.toml"
    path.write_text(dump_design_toml(serial_fourbars(), header="a new user's design"))
    return str(path)


def stages_of(design: str, budgets: Budgets, seed: int = 1):
    run = _Run(design, load_design(design), Settings(), budgets, seed, 1, None)
    stages = pipeline_stages(run)
    return stages, stage_keys(stages, "d" * 64)


def downstream(stages, name: str) -> set[str]:
    """Every stage that reads ``name``, directly or through another."""
    out: set[str] = set()
    for s in stages:
        if name in s.reads or out & set(s.reads):
            out.add(s.name)
    return out


# -- the graph --------------------------------------------------------------------------------


def test_every_corner_of_the_new_design_revolves():
    import itertools

    from aerobat import analysis

    d = design_from_dict(serial_fourbars())
    wl = analysis.wing_linkages(d)
    levels = [(f.min_mm, f.nominal_mm, f.max_mm) for f in d.fdcs.values()]
    for corner in itertools.product(*levels):
        sw = analysis.sweep_wing(wl, wl.fdc_vector(dict(zip(d.fdcs, corner, strict=True))), 72)
        assert sw.shoulder.max() - sw.shoulder.min() > 0.5  # rad: it flaps


def test_the_reference_stages_exist_only_for_a_design_with_a_reference(new_design):
    with_ref, _ = stages_of("mimic", QUICK)
    without, _ = stages_of(new_design, quick_budgets(load_design(new_design)))
    ref_stages = {"reference_gait_open_loop_4s", "trim_reference_gait"}
    ref_stages.add("trim_reference_gait_reference_wind")
    assert ref_stages <= {s.name for s in with_ref}
    assert not any(s.name.startswith(("reference", "trim_reference")) for s in without)
    assert {s.name for s in with_ref} - ref_stages == {s.name for s in without}


def test_quick_mode_flies_the_reference_gait_or_searches_briefly_without_one(new_design):
    assert quick_budgets(load_design("mimic")) == QUICK and QUICK.gait == 0
    quick = quick_budgets(load_design(new_design))
    assert quick.gait == QUICK_SEARCH_ROLLOUTS and replace(quick, gait=0) == QUICK


def test_a_quick_folder_resumed_as_a_full_run_recomputes_every_stage_that_depends_on_the_gait():
    stages, quick = stages_of("mimic", QUICK)
    _, full = stages_of("mimic", Budgets())
    changed = {n for n in quick if quick[n] != full[n]}
    assert downstream(stages, "gait") | {"gait"} <= changed
    # the reference gait's flight is the same flight: reused
    assert "reference_gait_open_loop_4s" not in changed
    assert "trim_reference_gait_reference_wind" not in changed


def test_a_key_follows_the_budgets_and_seed_a_stage_uses_and_nothing_else():
    stages, base = stages_of("mimic", Budgets())
    _, more_pitch = stages_of("mimic", replace(Budgets(), pitch=300))
    _, other_seed = stages_of("mimic", Budgets(), seed=2)
    assert {n for n in base if base[n] != more_pitch[n]} == {"pitch"} | downstream(stages, "pitch")
    seeded = {"gait", "pitch", "pitch_robust"}
    affected = seeded | set().union(*(downstream(stages, n) for n in seeded))
    assert {n for n in base if base[n] != other_seed[n]} == affected
    # the quick run flies no search: its gait does not depend on the seed
    _, q1 = stages_of("mimic", QUICK)
    _, q2 = stages_of("mimic", QUICK, seed=2)
    assert q1["gait"] == q2["gait"] and q1["pitch"] != q2["pitch"]


def test_k_c_has_one_entry_per_fdc_for_a_two_fdc_design(new_design):
    stages, _ = stages_of(new_design, QUICK)
    names = [s.name for s in stages]
    assert names.index("gait") < names.index("pitch") < names.index("closed_loop_cmaes_4s")
    from aerobat.optimize import pitch_problem

    assert pitch_problem(new_design, Settings()).names == ("kc_b", "kc_e")


# -- bad input, before anything is written or removed -----------------------------------------

runner = CliRunner()


def invoke(*args):
    return runner.invoke(app, list(args), prog_name="aerobat")


def test_reproduce_refuses_a_design_without_a_reference_pointing_at_pipeline(tmp_path):
    result = invoke("reproduce", "--design", "ks7", "--quick", "--out", str(tmp_path / "r"))
    assert result.exit_code == EXIT_BAD_INPUT
    assert "no [reference] table" in result.stderr
    assert "aerobat pipeline --design ks7" in result.stderr
    assert not (tmp_path / "r").exists()


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--out", ""], "--out '' is empty"),
        (["--out", "{tmp}/o", "--resume", "--force"], "give one"),
        (["--out", "{tmp}/o", "--design", "{tmp}/nope.toml"], "no such design file"),
        (["--out", "{tmp}/file.txt"], "is not a folder"),
    ],
)
def test_bad_input_is_one_line_and_writes_nothing(tmp_path, args, message):
    (tmp_path / "file.txt").write_text("x")
    args = [a.replace("{tmp}", str(tmp_path)) for a in args]
    if "--design" not in args:
        args += ["--design", "ks7"]
    result = invoke("pipeline", "--quick", *args)
    assert result.exit_code == EXIT_BAD_INPUT, result.output
    assert message in result.stderr and result.stderr.strip().count("\n") == 0
    assert "Traceback" not in result.output
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file.txt"]


def test_budgets_that_cannot_run_are_refused_before_the_folder_is_touched(tmp_path):
    with pytest.raises(PipelineInputError, match="pitch = 0"):
        run_pipeline(tmp_path / "o", "ks7", replace(QUICK, pitch=0), log=lambda m: None)
    assert not (tmp_path / "o").exists()


def test_fdc_bounds_that_do_not_revolve_are_refused_before_the_folder_is_touched(tmp_path):
    """Refused by the gait stage once, after the folder and its manifest were made."""
    text = (Path(__file__).parent / "data" / "designs" / "new_user_two_fourbars.toml").read_text()
    bad = text.replace("min_mm = 31.5\nmax_mm = 38.5", "min_mm = 31.5\nmax_mm = 45.0")
    assert bad != text
    (tmp_path / "bad.toml").write_text(bad)
    with pytest.raises(DesignError, match=r"fdcs\.l2 reach a setting that does not revolve"):
        run_pipeline(tmp_path / "o", str(tmp_path / "bad.toml"), QUICK, log=lambda m: None)
    assert not (tmp_path / "o").exists()


# -- a quick run of a design the project has never seen ---------------------------------------


#: the third shipped example design (issue 18 item 6: CI runs it through the quick pipeline):
#: one four-bar with a ternary coupler and rocker driving finite rods, 3 FDCs
ONELOOP = str(Path(__file__).parents[1] / "examples" / "designs" / "oneloop.toml")


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory):
    """``aerobat pipeline --quick`` on the third example design (one worker: CI has two cores)."""
    out = tmp_path_factory.mktemp("pipeline") / "run"
    args = ["pipeline", "--design", ONELOOP, "--quick", "--workers", "1", "--out", str(out)]
    result = invoke(*args)
    assert result.exit_code == 0, result.output
    return out, args


@pytest.mark.slow
def test_the_quick_run_of_the_example_design_writes_a_report_without_reference_columns(
    quick_run,
):
    out, _ = quick_run
    summary = json.loads((out / "summary.json").read_text())
    report = (out / "report.md").read_text()
    assert summary["reference"] is None and summary["fdcs"] == ["l3", "l2b", "l3c"]
    assert "no reference" in report.splitlines()[2]
    assert "| quantity | ours |" in report and "| quantity | reference | ours |" not in report
    assert "## The reference gait" not in report
    assert not list(out.glob("*reference*"))
    assert summary["gait"]["evaluations"] == QUICK_SEARCH_ROLLOUTS
    assert len(summary["closed_loop"]["cmaes"]["k_c_mm_per_deg"]) == 3
    # every gain it reports flown from the quick run's disturbed starts, the robust cost's too
    assert summary["pitch_robust"]["cost_name"] != summary["pitch"]["cost_name"]
    assert summary["pitch_robust"]["evaluations"] == QUICK.robust_pitch
    # the quick gait's orbit: no pitch-only K_c within the FDCs' travel stabilises it (its
    # pitch mode |λ| 1.88, the best gain 1.83): the synthesis says so and writes no gain, and
    # the disturbed starts of that gain are skipped with the synthesis's answer
    synth = summary["synthesis"]
    tags = ["open", "cmaes", "robust"]
    if synth["outcome"]["status"] == "ok":
        tags.append("synth")
    else:
        assert "NotStabilisable" in synth["outcome"]["reason"]
        assert "PBH σ" in synth["outcome"]["reason"]
        skipped = summary["disturbance"]["synth"]["outcome"]
        assert skipped["status"] == "skipped" and "no K_c" in skipped["reason"]
    for tag in tags:
        flights = summary["disturbance"][tag]["flights"]
        assert set(flights) == {*QUICK.disturbance_starts, "worst"}
        for start in QUICK.disturbance_starts:
            assert flights[start]["t_end_s"] == pytest.approx(QUICK.disturbance_t_end_s)
            assert 0.0 <= flights[start]["saturation"] <= 1.0
    assert "## Return from disturbed starts" in report
    # the attitude stage is left out of the quick run, its reason in the report
    attitude = outcome_of(summary["attitude"])
    assert attitude.status is Status.SKIPPED and "quick" in attitude.reason
    assert "## Full attitude from the FDCs (beyond the seed)" in report
    assert f"Not computed: {attitude.reason}." in report
    # every other stage ended ok — but the synthesis, where it answered no, and the stages
    # that fly its gain, skipped — and every key written is in the summary's table
    no_gain = synth["outcome"]["status"] != "ok"
    after_synth = {
        "closed_loop_synth_4s",
        "closed_loop_synth_10s",
        "stability_closed_synth",
        "disturbance_synth",
    }

    def expected(stage):
        if stage == "attitude" or (no_gain and stage in after_synth):
            return Status.SKIPPED
        return Status.FAILED if (no_gain and stage == "synthesis") else Status.OK

    assert {x["stage"]: outcome_of(x).status for x in summary["stages"]} == {
        x["stage"]: expected(x["stage"]) for x in summary["stages"]
    }
    assert unlisted_keys(summary) == []
    assert not (out / "attitude_gain.json").exists()
    assert "K_c by CMA-ES, the robust cost" in report
    assert {x["status"] for x in summary["stages"]} == {"computed"}
    assert (out / "fig4_open_loop.png").stat().st_size > 0
    # the manifest lists what was made, and only that
    made = set(Manifest.read(out).files)
    assert {"summary.json", "report.md", "gait.json", "gait/run.json", "open_loop_4s.h5"} <= made
    on_disk = {str(p.relative_to(out)) for p in out.rglob("*") if p.is_file()}
    assert on_disk - made == {MANIFEST}


@pytest.mark.slow
def test_resuming_reuses_every_stage_and_says_so(quick_run):
    out, args = quick_run
    before = json.loads((out / "summary.json").read_text())
    result = invoke(*args, "--resume")
    assert result.exit_code == 0, result.output
    summary = json.loads((out / "summary.json").read_text())
    assert {x["status"] for x in summary["stages"]} == {"reused"}
    assert "| reused |" in (out / "report.md").read_text()
    strip = ("stages", "wall_time_s")
    assert {k: v for k, v in summary.items() if k not in strip} == {
        k: v for k, v in before.items() if k not in strip
    }


@pytest.mark.slow
def test_a_run_into_a_folder_that_holds_results_needs_resume_or_force(quick_run):
    _, args = quick_run
    result = invoke(*args)
    assert result.exit_code == EXIT_BAD_INPUT
    assert "--resume" in result.stderr and "--force" in result.stderr


@pytest.mark.slow
def test_force_with_a_bad_design_removes_nothing(quick_run, tmp_path):
    out, _ = quick_run
    before = sorted(str(p) for p in out.rglob("*"))
    bad = tmp_path / "bad.toml"
    raw = serial_fourbars()
    raw["fdcs"]["b"]["min_mm"] = 40.0  # above its nominal
    bad.write_text(dump_design_toml(raw))
    result = invoke("pipeline", "--design", str(bad), "--quick", "--out", str(out), "--force")
    assert result.exit_code == EXIT_BAD_INPUT and "fdcs.b" in result.stderr
    assert sorted(str(p) for p in out.rglob("*")) == before


@pytest.mark.slow
def test_force_removes_only_the_files_the_pipeline_made(quick_run):
    from aerobat.pipeline import prepare_folder

    out, _ = quick_run
    (out / "notes.txt").write_text("the user's")
    (out / "gait" / "notes").mkdir()
    (out / "gait" / "notes" / "n.txt").write_text("the user's too")
    stages, _ = stages_of(ONELOOP, quick_budgets(load_design(ONELOOP)))
    prepare_folder(out, planned_files(stages), force=True)  # what --force does before the run
    left = sorted(str(p.relative_to(out)) for p in out.rglob("*"))
    assert left == ["gait", "gait/notes", "gait/notes/n.txt", "notes.txt"]


# -- an interrupted optimisation -------------------------------------------------------------


def stop_once_written(path):
    """A stop request once ``path`` (a stage's record) is written anew in this run."""
    before = path.stat().st_mtime_ns if path.exists() else None
    return lambda: "stop" if path.exists() and path.stat().st_mtime_ns != before else None


def stop_after_rows(history, rows: int):
    """A stop request (as Ctrl-C gives) once ``rows`` rollouts are in an optimiser's history."""

    def stop():
        n = len(history.read_text().splitlines()) if history.exists() else 0
        return "interrupted by SIGINT (Ctrl-C)" if n >= rows else None

    return stop


@pytest.mark.slow
def test_an_interrupted_gait_search_continues_from_its_checkpoint_when_its_key_matches(
    new_design, tmp_path
):
    budgets = replace(quick_budgets(load_design(new_design)), gait=12)
    notes: list[str] = []

    def go(out, stop, seed=1):
        with pytest.raises(PipelineInterrupted):
            run_pipeline(
                out, new_design, budgets, workers=1, seed=seed, log=notes.append,
                resume=True, should_stop=stop,
            )  # fmt: skip

    whole = tmp_path / "whole"
    go(whole, stop_once_written(whole / "gait.json"))
    cut = tmp_path / "cut"
    go(cut, stop_after_rows(cut / "gait" / "history.jsonl", 1))  # after the first generation
    assert json.loads((cut / "gait" / "checkpoint.json").read_text())["generations"] == 1
    assert not (cut / "gait.json").exists()
    notes.clear()
    go(cut, stop_once_written(cut / "gait.json"))
    assert any("resuming after generation 1" in n for n in notes)
    result = json.loads((cut / "gait.json").read_text())["result"]
    assert (
        result["parameters"]
        == json.loads((whole / "gait.json").read_text())["result"]["parameters"]
    )
    # another seed is another key: its search starts afresh, not from this checkpoint
    notes.clear()
    other = json.loads((cut / "gait" / "stage.json").read_text())["key"]
    go(cut, stop_once_written(cut / "gait.json"), seed=2)
    assert not any("resuming" in n for n in notes)
    assert json.loads((cut / "gait" / "stage.json").read_text())["key"] != other


@pytest.mark.slow
def test_the_open_loop_flight_of_a_resumed_run_flies_the_new_gait(new_design, tmp_path):
    out = tmp_path / "run"
    quick = quick_budgets(load_design(new_design))

    def go(budgets):
        with pytest.raises(PipelineInterrupted):
            run_pipeline(
                out, new_design, budgets, workers=1, log=lambda m: None, resume=True,
                should_stop=stop_once_written(out / "open_loop_4s.json"),
            )  # fmt: skip
        return json.loads((out / "gait.json").read_text())["result"]["parameters"]

    go(quick)
    first = Trajectory.load(out / "open_loop_4s.h5").settings
    params = go(replace(quick, gait=12))
    flown = Trajectory.load(out / "open_loop_4s.h5").settings
    assert flown.control.fdc_ref_mm == {k: v for k, v in params.items() if k != "pitch_deg"}
    assert flown.sim.pitch_deg == params["pitch_deg"]
    assert flown != first


@pytest.mark.slow
def test_sigterm_stops_the_pipeline_with_143_and_the_command_that_resumes_it(new_design, tmp_path):
    import signal
    import subprocess
    import sys
    import time

    out = tmp_path / "run"
    args = ["pipeline", "--design", new_design, "--quick", "--workers", "1", "--out", str(out)]
    proc = subprocess.Popen(
        [sys.executable, "-m", "aerobat", *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    deadline = time.time() + 600
    while not (out / "gait" / "stage.json").exists() and time.time() < deadline:
        time.sleep(0.05)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=300)
    assert proc.returncode == 143, err
    assert "Traceback" not in err and "interrupted by SIGTERM" in err
    again = err.split("continue with: ")[1].split()
    assert again[:2] == ["aerobat", "pipeline"] and "--resume" in again and "--quick" in again
    assert not (out / "report.md").exists()
