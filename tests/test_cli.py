"""The ``aerobat`` command line: JSON values against the Python API, results files, bad input."""

from __future__ import annotations

import json
import math
import re
import subprocess
import sys

import h5py
import numpy as np
import pytest
from typer.testing import CliRunner

from aerobat.cli import EXIT_BAD_INPUT, app
from aerobat.design import design_path, load_design
from aerobat.linkage import build
from aerobat.units import deg_to_rad, mm_to_m, rad_to_deg

DESIGN = "ks7"
RESIDUAL_TOL_M = 1e-9  # the loop-closure bound the solver promises
# ks7 over one revolution at nominal FDCs (research/aerobat-parameters.md §1 reports ~113° and
# ~155°); a degree of slack covers sampling and FDC bound retuning
KS7_SHOULDER_SPAN_DEG = 113.0
KS7_ELBOW_SPAN_DEG = 155.0
SPAN_TOL_DEG = 1.5

runner = CliRunner()


def invoke(*args: str):
    return runner.invoke(app, list(args), prog_name="aerobat")


def ok_json(*args: str) -> dict:
    result = invoke(*args, "--json")
    assert result.exit_code == 0, result.output
    return json.loads(result.stdout)


@pytest.fixture(scope="module")
def rigid():
    return build(load_design(DESIGN), "rigid")


def inside_bounds_mm(name: str, fraction: float) -> float:
    """A length between an FDC's nominal (0) and max (1) value, mm."""
    f = load_design(DESIGN).fdcs[name]
    return f.nominal_mm + fraction * (f.max_mm - f.nominal_mm)


def ks7_with_length(tmp_path, length: str, value_mm: float):
    """A copy of ks7.toml with one constant sub-length changed."""
    text = design_path(DESIGN).read_text(encoding="utf-8")
    pattern = rf"(\[lengths\.{length}\][^\[]*?value_mm\s*=\s*)([-+0-9.eE_]+)"
    new, n = re.subn(pattern, rf"\g<1>{value_mm}", text, count=1)
    assert n == 1, f"cannot find [lengths.{length}] value_mm in ks7.toml"
    path = tmp_path / f"ks7_{length}_{value_mm:g}.toml"
    path.write_text(new, encoding="utf-8")
    return path


# ---------------------------------------------------------------------------------------------
# linkage solve


def test_solve_json_echoes_the_crank_angle_and_closes_the_loops():
    out = ok_json("linkage", "solve", "--design", DESIGN, "--crank-deg", "37.5")
    assert out["design"] == DESIGN
    assert out["crank_deg"] == 37.5
    assert 0.0 <= out["residual_m"] <= RESIDUAL_TOL_M


def test_solve_lengths_are_the_given_fdcs_in_metres(rigid):
    l3b_mm = inside_bounds_mm("L3b", 0.3)
    out = ok_json("linkage", "solve", "-d", DESIGN, "--crank-deg", "0", "--fdc", f"L3b={l3b_mm}")
    assert set(out["lengths_m"]) == set(rigid.index.fdcs)
    assert out["lengths_m"]["L3b"] == pytest.approx(mm_to_m(l3b_mm), rel=1e-15)
    for name, f in load_design(DESIGN).fdcs.items():
        if name != "L3b":
            assert out["lengths_m"][name] == pytest.approx(mm_to_m(f.nominal_mm), rel=1e-15)


@pytest.mark.parametrize("crank_deg", [-90.0, 0.0, 123.4, 300.0])
def test_solve_agrees_with_the_python_api(rigid, crank_deg):
    l5b_mm = inside_bounds_mm("L5b", 0.5)
    out = ok_json(
        "linkage", "solve", "-d", DESIGN, "--crank-deg", str(crank_deg), "--fdc", f"L5b={l5b_mm}"
    )
    q = rigid.assemble(deg_to_rad(crank_deg), rigid.fdc_vector({"L5b": l5b_mm}))
    shoulder, elbow = rigid.shoulder_elbow(q)
    assert out["shoulder_rad"] == pytest.approx(shoulder, abs=1e-12)
    assert out["elbow_rad"] == pytest.approx(elbow, abs=1e-12)
    assert list(out["angles_rad"]) == list(rigid.index.angles)
    for k, name in enumerate(rigid.index.angles):
        diff = out["angles_rad"][name] - q[k]
        assert abs(diff - 2 * math.pi * round(diff / (2 * math.pi))) < 1e-12


def test_solve_angles_are_wrapped_to_minus_pi_pi():
    out = ok_json("linkage", "solve", "-d", DESIGN, "--crank-deg", "700")
    values = [*out["angles_rad"].values(), out["shoulder_rad"], out["elbow_rad"]]
    assert all(-math.pi < v <= math.pi for v in values)
    assert out["angles_rad"]["theta1"] == pytest.approx(deg_to_rad(700.0 - 720.0), abs=1e-12)


def test_solve_without_json_prints_a_table():
    result = invoke("linkage", "solve", "-d", DESIGN, "--crank-deg", "10")
    assert result.exit_code == 0, result.output
    assert "shoulder angle" in result.stdout
    assert "loop residual" in result.stdout


# ---------------------------------------------------------------------------------------------
# linkage sweep


def test_sweep_json_gives_the_ks7_wing_ranges():
    out = ok_json("linkage", "sweep", "-d", DESIGN)
    assert out["points"] == 360
    assert out["max_residual_m"] <= RESIDUAL_TOL_M
    lo, hi = out["shoulder_deg"]
    assert hi - lo == pytest.approx(KS7_SHOULDER_SPAN_DEG, abs=SPAN_TOL_DEG)
    lo, hi = out["elbow_deg"]
    assert hi - lo == pytest.approx(KS7_ELBOW_SPAN_DEG, abs=SPAN_TOL_DEG)


def test_sweep_compare_reports_mimic_against_ks7():
    c = ok_json("linkage", "sweep", "-d", "mimic", "--points", "90", "--compare", "ks7")["compare"]
    assert c["reference"] == "ks7"
    assert c["shoulder_rms_deg"] <= 6.0 and c["radius_rms_deg"] <= 8.0
    assert c["radius_swing_deg"] >= 100.0


def test_sweep_ranges_agree_with_the_python_api(rigid):
    out = ok_json("linkage", "sweep", "-d", DESIGN, "--points", "90")
    _, qs = rigid.sweep(points=90, crank0_rad=0.0)
    angles = np.unwrap(np.array([rigid.shoulder_elbow(q) for q in qs]), axis=0)
    for k, key in enumerate(("shoulder_deg", "elbow_deg")):
        span_api = rad_to_deg(np.ptp(angles[:, k]))
        assert out[key][1] - out[key][0] == pytest.approx(span_api, abs=1e-9)
    assert out["points"] == 90


def test_sweep_h5_holds_every_named_dataset_with_units(tmp_path, rigid):
    path = tmp_path / "deep" / "er" / "ks7.h5"
    l3c_mm = inside_bounds_mm("L3c", 0.4)
    args = ["linkage", "sweep", "-d", DESIGN, "--points", "72", "--fdc", f"L3c={l3c_mm}"]
    result = invoke(*args, "--out", str(path))
    assert result.exit_code == 0, result.output
    assert sorted(p.name for p in path.parent.iterdir()) == ["ks7.h5"]  # no temporary left
    with h5py.File(path, "r") as f:
        assert f.attrs["design"] == DESIGN
        assert f.attrs["fdc_L3c_m"] == pytest.approx(mm_to_m(l3c_mm), rel=1e-15)
        for name in rigid.index.fdcs:
            assert f"fdc_{name}_m" in f.attrs
        expected = {
            "crank": "rad",
            "shoulder_angle": "rad",
            "elbow_angle": "rad",
            "loop_residual": "m",
            "end_effectors/humerus": "m",
            "end_effectors/radius": "m",
            **{f"coordinates/{a}": "rad" for a in rigid.index.angles},
            **{f"coordinates/{n}": "m" for n in rigid.index.fdcs},
            **{f"joints/{j}": "m" for j in rigid.index.joints},
        }
        for name, units in expected.items():
            assert name in f, name
            assert f[name].attrs["units"] == units, name
            assert f[name].shape[0] == 72, name
        assert f["joints/j4"].shape == (72, 2)
        assert np.max(f["loop_residual"][()]) <= RESIDUAL_TOL_M
        # the humerus end effector is the elbow joint (shared by humerus and radius)
        np.testing.assert_allclose(
            f["end_effectors/humerus"][()], f["joints/j6"][()], rtol=0, atol=1e-12
        )
        np.testing.assert_allclose(np.diff(f["crank"][()]), 2 * math.pi / 72, rtol=1e-12)


def test_sweep_refuses_to_overwrite_without_force(tmp_path):
    path = tmp_path / "sweep.h5"
    path.write_bytes(b"precious")
    result = invoke("linkage", "sweep", "-d", DESIGN, "--points", "12", "--out", str(path))
    assert result.exit_code == EXIT_BAD_INPUT
    assert "--force" in result.stderr
    assert path.read_bytes() == b"precious"
    result = invoke(
        "linkage", "sweep", "-d", DESIGN, "--points", "12", "--out", str(path), "--force"
    )
    assert result.exit_code == 0, result.output
    assert h5py.is_hdf5(path)


def test_sweep_json_with_out_keeps_stdout_pure_json(tmp_path):
    path = tmp_path / "s.h5"
    result = invoke("linkage", "sweep", "-d", DESIGN, "--points", "12", "-o", str(path), "--json")
    assert result.exit_code == 0, result.output
    assert json.loads(result.stdout)["points"] == 12
    assert "wrote" in result.stderr


# ---------------------------------------------------------------------------------------------
# bad input: one paragraph on stderr, exit code 2, no traceback


def bad_cases(tmp_path) -> dict[str, tuple[list[str], str]]:
    bad_toml = tmp_path / "broken.toml"
    bad_toml.write_text("[design\nname = 3\n", encoding="utf-8")
    wrong_key = tmp_path / "wrong_key.toml"
    wrong_key.write_text('[design]\nname = "x"\ncolour = 3\n', encoding="utf-8")
    short_l4 = ks7_with_length(tmp_path, "L4", 1.0)  # no assembly at all
    long_l4 = ks7_with_length(tmp_path, "L4", 45.0)  # assembles, but not for a whole turn
    f = load_design(DESIGN).fdcs["L3b"]
    solve = ["linkage", "solve", "--crank-deg", "0", "-d"]
    return {
        "unknown design": ([*solve, "no_such_design"], "unknown design"),
        "missing design file": ([*solve, str(tmp_path / "nope.toml")], "no such design file"),
        "malformed TOML": ([*solve, str(bad_toml)], "not valid TOML"),
        "invalid design": ([*solve, str(wrong_key)], str(wrong_key)),
        "FDC above max": ([*solve, DESIGN, "--fdc", f"L3b={f.max_mm + 1}"], "outside the bounds"),
        "FDC below min": ([*solve, DESIGN, "--fdc", f"L3b={f.min_mm / 2}"], "outside the bounds"),
        "FDC without =": ([*solve, DESIGN, "--fdc", "L3b"], "NAME=MM"),
        "FDC not a number": ([*solve, DESIGN, "--fdc", "L3b=abc"], "NAME=MM"),
        "FDC without name": ([*solve, DESIGN, "--fdc", "=6.5"], "NAME=MM"),
        "FDC twice": ([*solve, DESIGN, "--fdc", "L3b=6.7", "--fdc", "L3b=6.8"], "twice"),
        "unknown FDC": ([*solve, DESIGN, "--fdc", "L99=3"], "unknown FDC"),
        "crank not finite": (["linkage", "solve", "-d", DESIGN, "--crank-deg", "nan"], "finite"),
        "no assembly": ([*solve, str(short_l4)], "does not close"),
        "loop cannot close in sweep": (["linkage", "sweep", "-d", str(long_l4)], "loop"),
        "missing option": (["linkage", "solve", "-d", DESIGN], "--crank-deg"),
        "bad figure suffix": (
            ["plot", "wingbeat", "-d", DESIGN, "--out", str(tmp_path / "f.xyz")],
            "cannot write figures",
        ),
    }


CASE_NAMES = [
    "unknown design",
    "missing design file",
    "malformed TOML",
    "invalid design",
    "FDC above max",
    "FDC below min",
    "FDC without =",
    "FDC not a number",
    "FDC without name",
    "FDC twice",
    "unknown FDC",
    "crank not finite",
    "no assembly",
    "loop cannot close in sweep",
    "missing option",
    "bad figure suffix",
]


@pytest.mark.parametrize("case", CASE_NAMES)
def test_bad_input_exits_2_with_a_message_and_no_traceback(tmp_path, case):
    args, needle = bad_cases(tmp_path)[case]
    result = invoke(*args)
    assert result.exit_code == EXIT_BAD_INPUT, result.output
    assert isinstance(result.exception, SystemExit)  # handled, not a crash
    assert "Traceback" not in result.output
    assert result.stdout == ""
    assert needle in result.stderr


def test_bad_input_cases_are_all_tested(tmp_path):
    assert sorted(bad_cases(tmp_path)) == sorted(CASE_NAMES)


@pytest.mark.parametrize(
    "args",
    [
        ["linkage", "solve", "-d", "no_such_design", "--crank-deg", "0"],
        ["linkage", "solve", "-d", DESIGN, "--crank-deg", "0", "--fdc", "L3b=1000"],
    ],
)
def test_bad_input_from_a_real_process_has_no_traceback(args):
    proc = subprocess.run(
        [sys.executable, "-m", "aerobat", *args], capture_output=True, text=True, timeout=120
    )
    assert proc.returncode == EXIT_BAD_INPUT
    assert proc.stdout == ""
    assert proc.stderr.startswith("error: ")
    assert "Traceback" not in proc.stderr
    assert proc.stderr.strip().count("\n\n") == 0  # one paragraph


def test_python_m_aerobat_prints_json():
    args = ["linkage", "solve", "-d", DESIGN, "--crank-deg", "5", "--json"]
    proc = subprocess.run(
        [sys.executable, "-m", "aerobat", *args], capture_output=True, text=True, timeout=120
    )
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout)["crank_deg"] == 5.0


# ---------------------------------------------------------------------------------------------
# help


#: unit words a float option's help may carry, or tokens of its name (``--pitch-deg``)
HELP_UNITS = re.compile(
    r"(?<![\w/])(s|seconds?|per second|Hz|deg|degrees|°|mm|m|m/s|rad|rad/s|rad²|mm²|mm/deg|N|N m|kg"
    r"|J|%)"
    r"(?![\w/])"
)
NAME_UNITS = {"deg", "mm", "hz", "s", "ms", "fps", "px", "rad", "m"}


def leaf_commands(group, path=()):
    """Every command of a click/typer group, with its path of subcommand names, found by
    walking the app (so commands added later are checked too)."""
    for name, command in sorted(group.commands.items()):
        if hasattr(command, "commands"):
            yield from leaf_commands(command, (*path, name))
        else:
            yield (*path, name), command


def help_problems(typer_app, path, command) -> list[str]:
    """What the ``--help`` of one command lacks: its own text; a help text on every option and
    argument; a unit on every float option (in its name or its help); the default of every
    optional number (typer's "[default: …]", or the house's "[…]" at the end of a help that
    computes its default)."""
    result = runner.invoke(typer_app, [*path, "--help"], prog_name="aerobat", terminal_width=200)
    where = " ".join(path)
    if result.exit_code != 0:
        return [f"{where} --help exits {result.exit_code}"]
    rendered = " ".join(result.stdout.split())
    problems = [] if (command.help or "").strip() else [f"{where}: no help text"]
    for param in command.params:
        if param.name == "help" or getattr(param, "hidden", False):
            continue
        name = param.opts[0]
        text = (getattr(param, "help", None) or "").strip()
        if not text:
            problems.append(f"{where} {name}: no help")
            continue
        kind = getattr(getattr(param, "type_descriptor", None), "annotation", None)
        tokens = set(name.lstrip("-").split("-"))
        if kind is float and not (tokens & NAME_UNITS or HELP_UNITS.search(text)):
            problems.append(f"{where} {name}: no unit in its name or help ({text!r})")
        if kind in (int, float) and not param.required:
            if param.default is None:
                if not re.search(r"\[[^\]]+\]", text):
                    problems.append(f"{where} {name}: its default is not stated ({text!r})")
            elif f"default: {param.default}" not in rendered:
                problems.append(f"{where} {name}: the help does not show default {param.default}")
    return problems


def test_every_command_has_help_with_units_and_defaults():
    import typer

    root = typer.main.get_command(app)
    commands = list(leaf_commands(root))
    assert len(commands) >= 14, [" ".join(p) for p, _ in commands]  # the 14 of today, and more
    problems = [msg for path, command in commands for msg in help_problems(app, path, command)]
    assert problems == [], "\n".join(problems)


def test_the_help_check_finds_a_command_without_help_units_or_defaults():
    """The walk above can fail: an app with an undocumented command, a float option without a
    unit and an optional number without its default gives one problem each."""
    import typer

    bad = typer.Typer(add_completion=False)
    group = typer.Typer(help="A group.")
    bad.add_typer(group, name="group")

    @group.command("quiet")
    def quiet(
        speed: float = typer.Option(None, help="How fast."),
        count: int = typer.Option(None, help="How many."),
        label: str = typer.Option("x"),
    ):
        pass

    @group.command("fine")
    def fine(t_end: float = typer.Option(1.0, help="Simulated time, s.")):
        """A documented command."""

    root = typer.main.get_command(bad)
    found = {
        " ".join(path): help_problems(bad, path, command) for path, command in leaf_commands(root)
    }
    assert found["group fine"] == []
    quiet_problems = "\n".join(found["group quiet"])
    assert "group quiet: no help text" in quiet_problems
    assert "--speed: no unit" in quiet_problems
    assert "--speed: its default is not stated" in quiet_problems
    assert "--count: its default is not stated" in quiet_problems
    assert "--label: no help" in quiet_problems


@pytest.mark.parametrize(
    ("command", "words"),
    [
        (["linkage", "solve"], ["degrees", "mm", "--crank-deg", "--fdc", "--json"]),
        (["linkage", "sweep"], ["default: 360", "mm", "--out", "--force"]),
        (["plot", "wingbeat"], ["default: 8", "mm", "--out"]),
        (["plot", "sensitivity"], ["default: 360", "mm", "--out"]),
    ],
)
def test_the_linkage_and_plot_help_names_its_units_and_defaults(command, words):
    result = runner.invoke(app, [*command, "--help"], prog_name="aerobat", terminal_width=200)
    assert result.exit_code == 0
    text = " ".join(result.stdout.split())
    for word in words:
        assert word in text, word
