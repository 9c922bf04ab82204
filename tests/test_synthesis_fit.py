"""Mechanism synthesis (aerobat.synthesis): wingbeat targets, the fit's objective and the fit.

The fit's fast objective (warm-started assembly, analytic Jacobian) is checked against the
library's independent paths: the solver's continuation sweeps (Linkage.sweep), the margins of
transmission_angles and rod_lever_arms, analysis.compare_wingbeats, and central differences.
The design of our own is tests/data/fit/fourbars.toml (two four-bars in series, zero-length
bushings as in ks7, 2 FDCs).
"""

from __future__ import annotations

import json
import math
import os
import tomllib
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from aerobat import analysis, synthesis
from aerobat.cli import EXIT_ANSWER_NO, app
from aerobat.design import design_from_dict, load_design
from aerobat.linkage import LinkageError

ROOT = Path(__file__).resolve().parent.parent
FOURBARS = ROOT / "tests" / "data" / "fit" / "fourbars.toml"
MIMIC_TARGET = ROOT / "tools" / "mimic_target.json"


@pytest.fixture(scope="module")
def ks7_target():
    return synthesis.wingbeat_target(load_design("ks7"), points=72)


@pytest.fixture(scope="module")
def fourbars():
    return load_design(FOURBARS)


def _perturbed(design, changes_mm: dict[str, float]):
    raw = design.model_dump(exclude_none=True)
    for name, delta in changes_mm.items():
        raw["lengths"][name]["value_mm"] += delta
    return design_from_dict(raw)


# ---------------------------------------------------------------------------------------------
# Targets


def test_target_round_trips_through_its_file_exactly(ks7_target, tmp_path):
    path = synthesis.write_target(ks7_target, tmp_path / "t.json")
    back = synthesis.load_target(path)
    assert back.design == "ks7" and back.n == 72 and back.crank0_deg == -90.0
    assert np.array_equal(back.shoulder_deg, ks7_target.shoulder_deg)
    assert np.array_equal(back.elbow_deg, ks7_target.elbow_deg)
    assert back.fdc_mm == ks7_target.fdc_mm
    assert back.to_json() == ks7_target.to_json()


def test_the_mimic_target_file_is_ks7s_wingbeat_at_72_points(ks7_target):
    shipped = synthesis.load_target(MIMIC_TARGET)
    assert shipped.n == 72 and shipped.design == "ks7"
    assert np.allclose(shipped.shoulder_deg, ks7_target.shoulder_deg, rtol=0, atol=1e-9)
    assert np.allclose(shipped.elbow_deg, ks7_target.elbow_deg, rtol=0, atol=1e-9)


def test_a_target_is_the_designs_own_sweep(ks7_target):
    wl = analysis.wing_linkages(load_design("ks7"))
    sw = analysis.sweep_wing(wl, points=72, crank0_rad=math.radians(-90.0))
    assert np.allclose(ks7_target.shoulder_deg, np.degrees(sw.shoulder), atol=1e-12)
    assert np.allclose(ks7_target.radius_deg, np.degrees(sw.shoulder + sw.elbow), atol=1e-12)


def test_target_interpolates_a_trigonometric_trace_exactly():
    c = np.arange(36) * (2 * math.pi / 36)
    shoulder = 40.0 * np.sin(c + 0.3) - 20.0 + 5.0 * np.cos(3 * c)
    elbow = -30.0 * np.cos(2 * c)
    t = synthesis.Target("x", 10.0, shoulder, elbow)
    wb = t.wingbeat(360)
    c360 = np.arange(360) * (2 * math.pi / 360)
    assert np.allclose(
        np.degrees(wb.shoulder), 40.0 * np.sin(c360 + 0.3) - 20.0 + 5.0 * np.cos(3 * c360)
    )
    assert np.allclose(np.degrees(wb.elbow), -30.0 * np.cos(2 * c360))
    assert wb.crank[0] == pytest.approx(math.radians(10.0))
    assert np.allclose(np.degrees(t.wingbeat().shoulder), shoulder, rtol=0, atol=1e-12)


@pytest.mark.parametrize(
    "change, key",
    [
        (lambda r: r.pop("format"), "format"),
        (lambda r: r.update(format_version=2), "format_version"),
        (lambda r: r.update(points=71), "crank_deg"),
        (lambda r: r.update(shoulder_deg=r["shoulder_deg"][:-1]), "shoulder_deg"),
        (lambda r: r.update(elbow_deg=[float("nan")] * 72), "elbow_deg"),
        (lambda r: r.update(crank_deg=[2 * v for v in r["crank_deg"]]), "crank_deg"),
        (lambda r: r.update(points=5), "points"),
        (lambda r: r.update(design=""), "design"),
    ],
)
def test_a_target_of_the_wrong_format_is_refused_naming_the_key(ks7_target, change, key):
    raw = ks7_target.to_json()
    change(raw)
    with pytest.raises(synthesis.FitInputError, match=key):
        synthesis.target_from_json(raw, where="t.json")


def test_a_file_that_is_not_a_target_is_refused(tmp_path):
    bad = tmp_path / "bad.json"
    bad.write_text("[1, 2")
    with pytest.raises(synthesis.FitInputError, match="not JSON"):
        synthesis.load_target(bad)
    bad.write_text("[1, 2]")
    with pytest.raises(synthesis.FitInputError, match="JSON object"):
        synthesis.load_target(bad)
    with pytest.raises(synthesis.FitInputError, match="not a regular file"):
        synthesis.load_target(tmp_path)  # a folder
    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    with pytest.raises(synthesis.FitInputError, match="not a regular file"):
        synthesis.load_target(fifo)  # refused, not read (which would block)
    with pytest.raises(synthesis.FitInputError, match="does not exist"):
        synthesis.load_target(tmp_path / "missing.json")


# ---------------------------------------------------------------------------------------------
# Free parameters


def test_default_free_of_mimic_is_the_reconstructions_28():
    names = synthesis.default_free(load_design("mimic"))
    lengths = {"l2", "l3a", "l4", "l5b", "l7", "l8a", "l9", "l10a", "l11", "l12b", "l12c"}
    expected = {f"lengths.{n}" for n in lengths}
    expected |= {f"fdcs.{n}" for n in ("l3b", "l3c", "l8b", "l10b")}
    expected |= {
        f"stationary.{j}.{k}" for j in ("j4", "j9", "j12", "j14") for k in ("y_mm", "z_mm")
    }
    expected |= {"cranks.1.phase_deg"}
    expected |= {"links.L3.j5.l3c", "links.L5.j6.l5b", "links.L8.j13.l8b", "links.L10.j16.l10b"}
    assert set(names) == expected and len(names) == 28


def test_free_patterns_select_by_name_prefix_and_glob(fourbars):
    pick = lambda pats: [p.name for p in synthesis.select_parameters(fourbars, pats)]  # noqa: E731
    assert pick(["lengths.b"]) == ["lengths.b"]
    assert pick(["stationary.j4"]) == ["stationary.j4.y_mm", "stationary.j4.z_mm"]
    assert set(pick(["fdcs.*"])) == {"fdcs.h", "fdcs.r"}
    with pytest.raises(synthesis.FitInputError, match=r"lengths\.nope"):
        synthesis.select_parameters(fourbars, ["lengths.nope"])
    with pytest.raises(synthesis.FitInputError, match=r"cranks\.0\.phase_deg"):
        synthesis.select_parameters(fourbars, ["cranks.0.phase_deg"])  # the input's is 0


# ---------------------------------------------------------------------------------------------
# The objective against the solver


def test_objective_margins_are_the_solvers_at_every_corner(fourbars, ks7_target):
    params = synthesis.select_parameters(fourbars)
    obj = synthesis._Objective(fourbars, ks7_target, params, synthesis.Criteria(), 72, 24)
    state = obj.evaluate(obj.x0, obj.template_state)  # warm-started Newton
    rigid = obj.rigid
    assert state["ok_nom"].all() and state["ok_cor"].all()
    for b, fdc in enumerate(synthesis.corner_settings(fourbars)):
        _, qs = rigid.sweep(fdc, points=24, crank0_rad=rigid.crank_ref)  # continuation
        assert np.allclose(state["q_cor"][b], qs, atol=1e-9)
        mu = np.degrees(synthesis.transmission_angles(rigid, qs)).T
        assert np.allclose(state["mu_deg"][b], mu, atol=1e-9)
    _, qs = rigid.sweep(points=72, crank0_rad=rigid.crank_ref)
    assert np.allclose(state["q_nom"], qs, atol=1e-9)


def test_objective_rod_levers_are_rod_lever_arms():
    mimic = load_design("mimic")
    target = synthesis.load_target(MIMIC_TARGET)
    params = synthesis.select_parameters(mimic, ["lengths.l2"])
    obj = synthesis._Objective(mimic, target, params, synthesis.Criteria(), 72, 12)
    rigid = obj.rigid
    for b in (0, 40, 80):  # all low, nominal, all high
        fdc = synthesis.corner_settings(mimic)[b]
        _, qs = rigid.sweep(fdc, points=12, crank0_rad=rigid.crank_ref)
        levers = synthesis.rod_lever_arms(rigid, qs)
        got = obj.template_state["lever_mm"][b]
        assert np.allclose(got, 1000 * np.stack([levers["L4"], levers["L11"]], axis=1), atol=1e-9)


def test_objective_traces_are_compare_wingbeats_errors(fourbars, ks7_target):
    params = synthesis.select_parameters(fourbars)
    obj = synthesis._Objective(fourbars, ks7_target, params, synthesis.Criteria(), 72, 12)
    r = obj(obj.x0)
    wl = analysis.wing_linkages(fourbars)
    sw = analysis.sweep_wing(wl, points=72, crank0_rad=wl.rigid.crank_ref)
    c = analysis.compare_wingbeats(sw, ks7_target.wingbeat(72), refine=True)
    mse = (r[:144] ** 2).reshape(2, 72).sum(axis=1)  # the residuals are errors / sqrt(N)
    assert math.sqrt(mse[0]) == pytest.approx(c["shoulder_rms_deg"], rel=1e-9)
    assert math.sqrt(mse[1]) == pytest.approx(c["radius_rms_deg"], rel=1e-9)


def test_analytic_jacobian_matches_central_differences(fourbars, ks7_target):
    # high floors make every hinge active somewhere, so each block is checked
    criteria = synthesis.Criteria(
        transmission_min_deg=40.0, radius_swing_min_deg=120.0, fdc_ref_mm={"h": 12.3, "r": 10.5}
    )
    params = synthesis.select_parameters(fourbars)
    obj = synthesis._Objective(fourbars, ks7_target, params, criteria, 72, 24)
    rng = np.random.default_rng(1)
    x = obj.x0 + 0.01 * rng.uniform(-1, 1, obj.x0.size) * (obj.upper - obj.lower) / 2
    obj(x)
    jac = obj.jacobian(x)
    h = 1e-5
    fd = np.empty_like(jac)
    for j in range(x.size):
        step = np.zeros_like(x)
        step[j] = h
        fd[:, j] = (obj(x + step) - obj(x - step)) / (2 * h)
    assert np.count_nonzero(np.abs(fd[144:-1]).sum(axis=1)) > 50  # hinges active
    assert np.allclose(jac, fd, rtol=1e-4, atol=1e-4 * np.abs(fd).max())


def test_a_template_that_does_not_revolve_is_refused(fourbars, ks7_target):
    broken = _perturbed(fourbars, {"b": 30.0})  # the coupler too long for loop 1 to close
    with pytest.raises(LinkageError):
        synthesis.fit_design(broken, ks7_target, budget=1)


# ---------------------------------------------------------------------------------------------
# The fit


def test_a_tiny_fit_recovers_a_deliberately_perturbed_design(fourbars):
    own = synthesis.wingbeat_target(fourbars, points=72)
    bent = _perturbed(fourbars, {"b": 1.5, "d": -2.0})
    result = synthesis.fit_design(bent, own, free=["lengths.b", "lengths.d"], budget=12, starts=1)
    before, after = result.template_check.numbers, result.check.numbers
    assert before["shoulder_rms_deg"] > 1.0 and before["radius_rms_deg"] > 1.0
    assert after["shoulder_rms_deg"] < 0.05 and after["radius_rms_deg"] < 0.05
    assert result.ok and after["corners_ok"] == after["corners_total"] == 9
    fitted = result.design.lengths
    assert fitted["b"].value_mm == pytest.approx(fourbars.lengths["b"].value_mm, abs=0.02)
    assert fitted["d"].value_mm == pytest.approx(fourbars.lengths["d"].value_mm, abs=0.02)


def test_a_reference_outside_the_bounds_is_brought_inside(fourbars, ks7_target):
    criteria = synthesis.Criteria(fdc_ref_mm={"h": 12.5})  # above h's 12.1 mm at nominal 11
    result = synthesis.fit_design(
        fourbars, ks7_target, free=["fdcs.h"], budget=10, starts=1, criteria=criteria
    )
    assert result.template_check.ok["reference_inside_bounds"] is False
    assert result.ok and result.check.ok["reference_inside_bounds"]
    h = result.design.fdcs["h"]
    assert h.min_mm <= 12.5 <= h.max_mm and h.max_mm / h.nominal_mm == pytest.approx(1.1)
    with pytest.raises(synthesis.FitInputError, match="nope"):
        synthesis.fit_design(
            fourbars, ks7_target, budget=1, criteria=synthesis.Criteria(fdc_ref_mm={"nope": 1})
        )


def test_the_fit_is_deterministic_for_a_seed(fourbars, ks7_target):
    runs = [
        synthesis.fit_design(fourbars, ks7_target, seed=3, budget=16, starts=2) for _ in range(2)
    ]
    assert runs[0].toml == runs[1].toml
    assert [c.cost for c in runs[0].candidates] == [c.cost for c in runs[1].candidates]


def test_the_written_design_carries_every_fitted_number_with_its_source(fourbars, ks7_target):
    result = synthesis.fit_design(
        fourbars, ks7_target, budget=6, starts=1, provenance="fitted by the test"
    )
    raw = tomllib.loads(result.toml)
    again = design_from_dict(raw)
    assert again == result.design
    for p in synthesis.select_parameters(fourbars):
        kind, name = p.name.split(".")[:2]
        if kind == "lengths":
            assert "fitted by the test" in raw["lengths"][name]["source"]
        elif kind == "fdcs":
            f = raw["fdcs"][name]
            assert "fitted by the test" in f["source"]
            assert f["min_mm"] / f["nominal_mm"] == pytest.approx(0.9)  # the ratios kept
        elif kind == "links":
            assert "fitted by the test" in raw["links"][name]["source"]
    assert "regenerate it, do not edit" in result.toml.splitlines()[0]


def test_fit_summary_has_the_json_keys(fourbars, ks7_target):
    summary = synthesis.fit_design(fourbars, ks7_target, budget=4, starts=1).summary()
    for key in (
        "shoulder_rms_deg",
        "radius_rms_deg",
        "radius_swing_deg",
        "corners_ok",
        "corners_total",
        "min_transmission_deg",
        "min_rod_lever_mm",
        "wall_s",
        "ok",
        "criteria",
        "template_check",
        "candidates",
        "free",
        "evaluations",
    ):
        assert key in summary, key
    assert summary["evaluations"] <= 4
    json.dumps(summary)  # JSON-ready


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"budget": 0}, "--budget 0"),
        ({"budget": 10**7}, "--budget 10000000"),
        ({"seed": -1}, "--seed -1"),
        ({"spread": float("nan")}, "--spread nan"),
        ({"starts": 0}, "--starts 0"),
        ({"spread": 1.5}, "--spread 1.5"),
        ({"free": ["stationary.nowhere"]}, "stationary.nowhere"),
    ],
)
def test_bad_fit_options_are_refused_naming_the_value(fourbars, ks7_target, kwargs, match):
    with pytest.raises(synthesis.FitInputError, match=match):
        synthesis.fit_design(fourbars, ks7_target, **kwargs)


def test_progress_is_reported_for_every_evaluation_and_check(fourbars, ks7_target):
    seen = []
    synthesis.fit_design(fourbars, ks7_target, budget=5, starts=1, progress=seen.append)
    fitting = [p for p in seen if p.phase == "fitting"]
    assert [p.done for p in fitting] == list(range(1, len(fitting) + 1))
    assert all(p.total == 5 for p in fitting) and fitting
    assert seen[-1].phase == "checking" and seen[-1].done == seen[-1].total == 1


# ---------------------------------------------------------------------------------------------
# The command line


runner = CliRunner()


def _run(*args):
    return runner.invoke(app, list(args))


def test_design_target_and_fit_from_the_command_line(tmp_path):
    target = tmp_path / "ks7.json"
    out = tmp_path / "fit.toml"
    r = _run("design", "target", "--design", "ks7", "--points", "36", "--out", str(target))
    assert r.exit_code == 0, r.output
    assert synthesis.load_target(target).n == 36
    args = ("design", "fit", "--template", str(FOURBARS), "--target", str(target))
    r = _run(*args, "--out", str(out), "--budget", "3", "--starts", "1", "--json")
    assert r.exit_code == 0, r.output
    summary = json.loads(r.stdout)
    assert summary["out"] == str(out) and summary["ok"]
    assert summary["corners_ok"] == summary["corners_total"] == 9
    assert load_design(out).name == "fourbars"
    r = _run(*args, "--out", str(out), "--budget", "3", "--starts", "1")  # exists, no --force
    assert r.exit_code == 2 and "--force" in r.output


def test_design_fit_writes_nothing_and_exits_3_when_no_candidate_meets_the_criteria(tmp_path):
    target = synthesis.write_target(
        synthesis.wingbeat_target(load_design("ks7"), points=24), tmp_path / "t.json"
    )
    out = tmp_path / "fit.toml"
    r = _run(
        "design",
        "fit",
        "-t",
        str(FOURBARS),
        "--target",
        str(target),
        "-o",
        str(out),
        "--budget",
        "2",
        "--starts",
        "1",
        "--min-radius-swing-deg",
        "300",
    )
    assert r.exit_code == EXIT_ANSWER_NO and "radius swing ≥ 300°" in r.output
    assert "nothing written" in r.output
    assert not out.exists()


@pytest.mark.parametrize(
    "extra, text",
    [
        (("--free", "lengths.nope"), "lengths.nope"),
        (("--budget", "0"), "--budget 0"),
        (("--starts", "-1"), "--starts -1"),
        (("--seed", "-1"), "--seed -1"),
    ],
)
def test_design_fit_bad_options_exit_2_writing_nothing(tmp_path, ks7_target, extra, text):
    target = synthesis.write_target(ks7_target, tmp_path / "t.json")
    out = tmp_path / "fit.toml"
    r = _run(
        "design",
        "fit",
        "--template",
        str(FOURBARS),
        "--target",
        str(target),
        "--out",
        str(out),
        *extra,
    )
    assert r.exit_code == 2 and text in r.output
    assert len(r.output.strip().splitlines()) == 1
    assert not out.exists()


def test_design_fit_refuses_a_target_of_another_format_and_a_broken_template(tmp_path):
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"format": "something else"}))
    out = tmp_path / "fit.toml"
    r = _run("design", "fit", "-t", str(FOURBARS), "--target", str(bad), "-o", str(out))
    assert r.exit_code == 2 and "format" in r.output and not out.exists()
    good = synthesis.write_target(
        synthesis.wingbeat_target(load_design(FOURBARS), points=24), tmp_path / "t.json"
    )
    text = FOURBARS.read_text().replace("value_mm = 36.0", "value_mm = 66.0", 1)
    broken = tmp_path / "broken.toml"
    broken.write_text(text)
    r = _run("design", "fit", "-t", str(broken), "--target", str(good), "-o", str(out))
    assert r.exit_code == 2 and ("cannot close" in r.output or "does not" in r.output)
    assert not out.exists()


def test_design_target_refuses_too_few_points_and_an_existing_file(tmp_path):
    out = tmp_path / "t.json"
    r = _run("design", "target", "--design", "ks7", "--points", "5", "--out", str(out))
    assert r.exit_code == 2 and "--points 5" in r.output and not out.exists()
    out.write_text("mine")
    r = _run("design", "target", "--design", "ks7", "--points", "24", "--out", str(out))
    assert r.exit_code == 2 and out.read_text() == "mine"
