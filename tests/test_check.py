"""aerobat design check, and what the commands that fly refuse before they run (issue 18)."""

from __future__ import annotations

import json
import tomllib
from pathlib import Path

import h5py
import numpy as np
import pytest
from typer.testing import CliRunner

from aerobat import dynamics as dyn
from aerobat import sim as S
from aerobat import steps
from aerobat.cli import EXIT_ANSWER_NO, EXIT_BAD_INPUT, app
from aerobat.design import DesignError, load_design
from aerobat.design.settings import NOMINAL_DT_S, Settings
from aerobat.optimize import gait_problem
from aerobat.synthesis import dump_design_toml

NEW_USER = Path(__file__).parent / "data" / "designs" / "stiff_bushing_fourbars.toml"
runner = CliRunner()

#: the JSON keys issue 18 asks of design check
KEYS = {
    "design",
    "fdcs",
    "corners_total",
    "corners_ok",
    "failed_corners",
    "min_transmission_deg",
    "rods",
    "max_stable_dt_s",
    "ok",
}
ROD_KEYS = {"name", "k_n_m", "b_ns_m", "mode_hz", "max_dt_s"}


def invoke(*args: str):
    return runner.invoke(app, list(args))


def variant(tmp_path: Path, name: str, **fdc_l2) -> Path:
    """The new user's design with its coupler FDC l2 changed (mm)."""
    raw = tomllib.loads(NEW_USER.read_text(encoding="utf-8"))
    raw["fdcs"]["l2"].update(fdc_l2)
    raw["design"]["name"] = name
    path = tmp_path / f"{name}.toml"
    path.write_text(dump_design_toml(raw), encoding="utf-8")
    return path


@pytest.fixture
def short_coupler(tmp_path) -> Path:
    """(b) a coupler too short for the crank to turn: the shoulder loop cannot close at
    nominal (a crank-rocker needs l2 ≥ 30.5 mm here)."""
    return variant(tmp_path, "short_coupler", nominal_mm=28.0, min_mm=27.0, max_mm=29.0)


@pytest.fixture
def wide_bounds(tmp_path) -> Path:
    """(c) nominal revolves, but the low bound of l2 does not."""
    return variant(tmp_path, "wide_bounds", min_mm=29.0)


def test_design_check_reports_the_new_users_design(tmp_path):
    result = invoke("design", "check", str(NEW_USER), "--json")
    assert result.exit_code == 0, result.output
    doc = json.loads(result.output)
    assert KEYS <= set(doc) and doc["ok"] is True
    assert doc["design"] == "stiff_bushing_fourbars" and set(doc["fdcs"]) == {"l2", "l4"}
    assert doc["corners_total"] == doc["corners_ok"] == 9 and doc["failed_corners"] == []
    assert [r["name"] for r in doc["rods"]] == ["humerus_drive", "radius_drive"]
    for rod in doc["rods"]:
        assert ROD_KEYS <= set(rod) and rod["k_n_m"] == 1e6 and rod["b_ns_m"] == 60.0
        assert rod["mode_hz"] > 0 and rod["max_dt_s"] >= doc["max_stable_dt_s"]
    assert {lp["name"] for lp in doc["loops"]} == {"shoulder_fourbar", "elbow_fourbar"}
    assert doc["min_transmission_deg"] == min(lp["min_transmission_deg"] for lp in doc["loops"])
    # the step a flight takes: 1e-4/k within the limit over the margin, and a note says so
    k = round(NOMINAL_DT_S / doc["auto_dt_s"])
    assert doc["auto_dt_s"] == NOMINAL_DT_S / k and k > 1
    assert doc["auto_dt_s"] <= doc["max_stable_dt_s"] / steps.STEP_MARGIN
    assert any("automatic step" in n and "radius_drive" in n for n in doc["notes"])


def test_design_check_of_mimic_is_ok_and_keeps_the_seeds_step():
    result = invoke("design", "check", "mimic")
    assert result.exit_code == 0, result.output
    assert "mimic: ok" in result.output and "81 of 81" in result.output
    assert "a flight without --dt takes 0.0001 s" in result.output


@pytest.mark.parametrize(
    ("design", "corners"),
    [
        (str(Path(__file__).parents[1] / "examples" / "designs" / "oneloop.toml"), 27),
        (str(Path(__file__).parent / "data" / "designs" / "new_user_two_fourbars.toml"), 9),
        ("ks7", 81),
    ],
)
def test_design_check_of_the_other_designs_is_ok(design, corners):
    """The third example design (which CI also runs through the quick pipeline), the guide's
    worked example and ks7: every corner revolves, every rod has a mode and a step."""
    result = invoke("design", "check", design, "--json")
    assert result.exit_code == 0, result.output
    doc = json.loads(result.output)
    assert doc["ok"] and doc["corners_total"] == doc["corners_ok"] == corners
    assert not doc["failed_corners"] and doc["min_transmission_deg"] >= 5.0
    assert len(doc["rods"]) == 2 and all(
        r["mode_hz"] > 0 and r["max_dt_s"] > 0 for r in doc["rods"]
    )
    assert 0 < doc["max_stable_dt_s"]


def test_a_loop_that_cannot_close_at_nominal_is_a_finding(short_coupler):
    result = invoke("design", "check", str(short_coupler))
    assert result.exit_code == EXIT_ANSWER_NO
    assert "not ok" in result.output and "finding:" in result.output
    assert "does not revolve at its nominal FDC lengths" in result.output
    assert "shoulder_fourbar" in result.output


def test_corners_that_do_not_revolve_are_named_by_their_fdc_values(wide_bounds):
    result = invoke("design", "check", str(wide_bounds), "--json")
    assert result.exit_code == EXIT_ANSWER_NO
    doc = json.loads(result.stdout)  # stdout stays pure JSON; the verdict's line is on stderr
    assert doc["ok"] is False and doc["corners_total"] == 9
    assert doc["corners_ok"] == 6 and len(doc["failed_corners"]) == 3
    assert all(c["fdc_mm"]["l2"] == 29.0 for c in doc["failed_corners"])
    assert {c["fdc_mm"]["l4"] for c in doc["failed_corners"]} == {66.5, 70.0, 73.5}
    assert all("fourbar (closing at j" in c["reason"] for c in doc["failed_corners"])
    assert all("cannot close at crank" in c["reason"] for c in doc["failed_corners"])
    human = invoke("design", "check", str(wide_bounds))
    assert human.exit_code == EXIT_ANSWER_NO and "fails at l2 min, l4 min" in human.output


def test_design_check_bad_input_exits_2(tmp_path):
    assert invoke("design", "check", str(tmp_path / "none.toml")).exit_code == EXIT_BAD_INPUT
    bad = tmp_path / "bad.toml"
    bad.write_text("[design]\nname = 'x'\n")
    result = invoke("design", "check", str(bad))
    assert result.exit_code == EXIT_BAD_INPUT and "Traceback" not in result.output


def test_flying_a_design_whose_corners_do_not_revolve_is_bad_input(wide_bounds, tmp_path):
    out = tmp_path / "x.h5"
    result = invoke("simulate", "--design", str(wide_bounds), "--out", str(out))
    assert result.exit_code == EXIT_BAD_INPUT
    assert "fdcs.l2" in result.output and "l2 = 29 mm (min)" in result.output
    assert "aerobat design check wide_bounds" in result.output
    assert not out.exists()
    with pytest.raises(DesignError, match=r"fdcs\.l2"):
        S.pack_model(load_design(wide_bounds), Settings())


def test_flying_a_design_that_cannot_close_at_nominal_is_bad_input(short_coupler, tmp_path):
    out = tmp_path / "x.h5"
    result = invoke("simulate", "--design", str(short_coupler), "--out", str(out))
    assert result.exit_code == EXIT_BAD_INPUT and "shoulder_fourbar" in result.output
    assert not out.exists()


def test_the_new_design_flies_at_its_automatic_step_where_the_seeds_step_fails(tmp_path):
    """Issue 18: at the default rods and dt = 1e-4 s this design over-stretched a rod within
    a tenth of a second; at the defaults it now flies at its own smaller step, recorded in the
    file, its samples still 1 ms apart."""
    design = load_design(NEW_USER)
    p = S.pack_model(design, Settings().with_overrides(sim={"t_end_s": 0.06}))
    n = round(0.06 / NOMINAL_DT_S)
    _, status, _, _, _, _ = S.rollout(p.model, p.y0, p.r0, p.q1_0, NOMINAL_DT_S, n, n, 0.0, False)
    assert status == dyn.STATUS_ROD  # the step the kernel used to take
    out = tmp_path / "new.h5"
    result = invoke("simulate", "--design", str(NEW_USER), "--t-end", "0.06", "--out", str(out))
    assert result.exit_code == 0, result.output
    assert "automatic step" in result.output and "radius_drive" in result.output
    with h5py.File(out) as f:
        assert f.attrs["dt_s"] == p.dt < NOMINAL_DT_S and f.attrs["status"] == "ok"
        assert np.allclose(np.diff(f["t"][:]), 1e-3, rtol=0, atol=1e-12)


@pytest.mark.parametrize("how", ["flag", "config"])
def test_a_step_the_rods_cannot_take_is_refused_naming_the_rod(how, tmp_path):
    out = tmp_path / "x.h5"
    args = ["simulate", "--design", str(NEW_USER), "--out", str(out), "--t-end", "0.01"]
    if how == "flag":
        args += ["--dt", "1e-4"]
    else:
        cfg = tmp_path / "c.toml"
        cfg.write_text("[sim]\ndt_s = 1e-4\n")
        args += ["--config", str(cfg)]
    result = invoke(*args)
    assert result.exit_code == EXIT_BAD_INPUT
    text = " ".join(result.output.split())
    assert "rod radius_drive" in text and "Hz" in text and "needs dt ≤" in text
    assert ("--dt 0.0001 s" in text) == (how == "flag")
    assert not out.exists()


def test_an_optimisation_refuses_a_step_before_any_rollout(tmp_path):
    with pytest.raises(DesignError, match="rod radius_drive"):
        gait_problem(str(NEW_USER), Settings().with_overrides(sim={"dt_s": 1e-4}))
    cfg = tmp_path / "c.toml"
    cfg.write_text("[sim]\ndt_s = 1e-4\n")
    out = tmp_path / "run"
    result = invoke(
        "optimize", "gait", "--design", str(NEW_USER), "--config", str(cfg), "--out", str(out)
    )
    assert result.exit_code == EXIT_BAD_INPUT and "rod radius_drive" in result.output
    assert not out.exists()
    problem = gait_problem(str(NEW_USER), Settings())
    assert problem.dt_s == S.resolve_step(load_design(NEW_USER), Settings())[0]
