"""Non-finite and degenerate input: every float of settings and designs is finite, designs that
cannot flap are refused before a flight, and crank angles are reduced exactly or refused."""

from __future__ import annotations

import copy
import math
import re

import pytest
from typer.testing import CliRunner

from aerobat.cli import EXIT_BAD_INPUT, app
from aerobat.design import DesignError, design_from_dict, design_path, load_design
from aerobat.design.settings import Settings, settings_from_dict
from aerobat.linkage import LinkageError, build

runner = CliRunner()
NON_FINITE = [math.nan, math.inf, -math.inf]


def invoke(*args: str):
    return runner.invoke(app, list(args), prog_name="aerobat")


def float_paths(tree, prefix=()) -> list[tuple]:
    """Paths (keys and indices) of every float leaf of a nested dict/list/tuple."""
    if isinstance(tree, float):
        return [prefix]
    if isinstance(tree, dict):
        items = tree.items()
    elif isinstance(tree, list | tuple):
        items = enumerate(tree)
    else:
        return []
    return [p for k, v in items for p in float_paths(v, (*prefix, k))]


def with_value(tree, path, value):
    out = copy.deepcopy(tree)
    node = out
    for key in path[:-1]:
        if isinstance(node[key], tuple):
            node[key] = list(node[key])
        node = node[key]
    node[path[-1]] = value
    return out


SETTINGS = Settings().model_dump()
SETTINGS_FLOATS = float_paths(SETTINGS)
# the optional floats (None by default) and dicts of floats, which the defaults do not show
SETTINGS_EXTRA = {
    "springs.rod_k_n_m": {"springs": {"rod_k_n_m": math.nan}},
    "springs.rod_b_ns_m": {"springs": {"rod_b_ns_m": math.inf}},
    "control.kc_mm_per_deg.2": {"control": {"kc_mm_per_deg": (0.1, 0.2, math.nan, 0.0)}},
    "control.fdc_ref_mm.l3b": {"control": {"fdc_ref_mm": {"l3b": math.inf}}},
}
DESIGN = load_design("mimic").model_dump()
DESIGN_FLOATS = float_paths(DESIGN)


def dotted(path) -> str:
    return ".".join(str(p) for p in path)


def test_the_float_walk_sees_every_section():
    assert len(SETTINGS_FLOATS) >= 25 and len(DESIGN_FLOATS) >= 70
    assert {p[0] for p in SETTINGS_FLOATS} >= {"physical", "planform", "springs", "aero", "sim"}


@pytest.mark.parametrize("value", NON_FINITE)
@pytest.mark.parametrize("path", SETTINGS_FLOATS, ids=dotted)
def test_every_settings_float_must_be_finite_and_the_error_names_the_key(path, value):
    with pytest.raises(DesignError, match=re.escape(f"key '{dotted(path)}'")):
        settings_from_dict(with_value(SETTINGS, path, value))


@pytest.mark.parametrize("key", list(SETTINGS_EXTRA))
def test_optional_and_mapped_settings_floats_must_be_finite(key):
    with pytest.raises(DesignError, match=re.escape(f"key '{key}'")):
        Settings().with_overrides(**SETTINGS_EXTRA[key])


@pytest.mark.parametrize("path", DESIGN_FLOATS, ids=dotted)
def test_every_design_float_must_be_finite_and_the_error_names_the_key(path):
    value = NON_FINITE[len(path) % 3]
    with pytest.raises(DesignError, match=re.escape(f"key '{dotted(path)}'")):
        design_from_dict(with_value(DESIGN, path, value), where="mimic")


def ks7_with(tmp_path, pattern: str, replacement: str, name: str):
    text, n = re.subn(pattern, replacement, design_path("ks7").read_text(), count=1, flags=re.S)
    assert n == 1, pattern
    path = tmp_path / f"{name}.toml"
    path.write_text(text)
    return path


def ks7_crank_length(tmp_path, value: str):
    return ks7_with(
        tmp_path, r"(\[lengths\.L1\]\s*value_mm = )7\.5", rf"\g<1>{value}", f"ks7_L1_{value}"
    )


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["--flap-hz", "inf"], "--flap-hz"),
        (["--pitch-ref-deg", "nan"], "--pitch-ref-deg"),
        (["--wind-ms", "nan,0,0"], "--wind-ms"),
        (["--kc-mm-per-deg", "inf,0,0,0", "--controller", "pitch"], "--kc-mm-per-deg"),
        (["--pitch-deg", "nan"], "--pitch-deg"),
    ],
)
def test_simulate_refuses_non_finite_flags_naming_them(tmp_path, args, needle):
    out = tmp_path / "x.h5"
    result = invoke("simulate", "-d", "mimic", "--t-end", "0.01", "--out", str(out), *args)
    assert result.exit_code == EXIT_BAD_INPUT, result.output
    assert needle in result.stderr and "Traceback" not in result.output
    assert not out.exists()


@pytest.mark.parametrize(
    ("toml", "key"),
    [
        ("[aero]\nwind_m_s = [nan, 0.0, 0.0]\n", "aero.wind_m_s.0"),
        ("[physical]\nks_offset_x_m = nan\n", "physical.ks_offset_x_m"),
        ("[control]\npitch_ref_deg = -inf\n", "control.pitch_ref_deg"),
        ("[springs]\nelbow_k_nm_rad = inf\n", "springs.elbow_k_nm_rad"),
    ],
)
def test_simulate_refuses_a_config_with_a_non_finite_value_naming_the_key(tmp_path, toml, key):
    cfg = tmp_path / "c.toml"
    cfg.write_text(toml)
    out = tmp_path / "x.h5"
    result = invoke("simulate", "-d", "mimic", "--config", str(cfg), "--out", str(out))
    assert result.exit_code == EXIT_BAD_INPUT, result.output
    assert f"key '{key}'" in result.stderr and str(cfg) in result.stderr
    assert not out.exists()


@pytest.mark.parametrize("value", ["nan", "inf"])
@pytest.mark.parametrize(
    "command",
    [
        ["linkage", "solve", "--crank-deg", "10"],
        ["linkage", "sweep"],
        ["plot", "sensitivity", "--out", "{tmp}/s.png"],
        ["simulate", "--t-end", "0.01", "--out", "{tmp}/x.h5"],
    ],
)
def test_a_design_with_a_non_finite_length_is_refused_by_every_command(tmp_path, value, command):
    design = ks7_crank_length(tmp_path, value)
    args = [a.replace("{tmp}", str(tmp_path)) for a in command]
    result = invoke(*args, "-d", str(design))
    assert result.exit_code == EXIT_BAD_INPUT, result.output
    assert "key 'lengths.L1.value_mm'" in result.stderr and "finite" in result.stderr
    assert "Traceback" not in result.output


def test_a_zero_length_crank_is_refused_naming_the_crank(tmp_path):
    design = ks7_crank_length(tmp_path, "0.0")
    with pytest.raises(DesignError, match=r"cranks\[0\]\.link.*zero length.*cannot flap"):
        load_design(design)
    result = invoke("simulate", "-d", str(design), "--out", str(tmp_path / "x.h5"))
    assert result.exit_code == EXIT_BAD_INPUT and "zero length" in result.stderr


def test_a_design_that_locks_is_refused_before_the_flight(tmp_path):
    # ks7 with a longer L4 assembles, but locks before a whole crank revolution
    design = ks7_with(tmp_path, r"(\[lengths\.L4\]\s*value_mm = )36\.0", r"\g<1>45.0", "long_l4")
    out = tmp_path / "x.h5"
    result = invoke("simulate", "-d", str(design), "--t-end", "0.3", "--out", str(out))
    assert result.exit_code == EXIT_BAD_INPUT, result.output
    assert "cannot flap" in result.stderr and "lock/toggle point near crank" in result.stderr
    assert not out.exists()


def test_a_huge_crank_angle_is_reduced_exactly_in_degrees():
    """1e20° is exactly 280° plus a whole number of turns (10^20 ≡ 280 mod 360)."""
    assert math.fmod(1e20, 360.0) == 280.0
    huge = invoke("linkage", "solve", "-d", "ks7", "--crank-deg", "1e20", "--json")
    plain = invoke("linkage", "solve", "-d", "ks7", "--crank-deg", "280", "--json")
    assert huge.exit_code == 0 and plain.exit_code == 0, huge.output
    import json

    a, b = json.loads(huge.stdout), json.loads(plain.stdout)
    assert a["crank_deg"] == 1e20
    assert a["angles_rad"] == b["angles_rad"] and a["shoulder_rad"] == b["shoulder_rad"]


@pytest.mark.parametrize("crank_rad", [1e20, -1e7, math.inf, math.nan])
def test_the_library_refuses_a_crank_angle_a_double_does_not_resolve(crank_rad):
    lk = build(load_design("ks7"), "rigid")
    with pytest.raises(LinkageError, match="reduce it to one turn"):
        lk.assemble(crank_rad)
    with pytest.raises(LinkageError, match="reduce it to one turn"):
        lk.sweep(points=4, crank0_rad=crank_rad)


def test_a_crank_angle_of_many_turns_within_the_limit_still_solves():
    lk = build(load_design("ks7"), "rigid")
    turns = 1000
    q_far = lk.assemble(0.3 + 2 * math.pi * turns)
    q_near = lk.assemble(0.3)
    assert lk.shoulder_elbow(q_far) == pytest.approx(lk.shoulder_elbow(q_near), abs=1e-9)


def test_optimize_refuses_a_design_that_cannot_flap_before_any_rollout(tmp_path):
    design = ks7_with(tmp_path, r"(\[lengths\.L4\]\s*value_mm = )36\.0", r"\g<1>45.0", "long_l4")
    out = tmp_path / "gait"
    result = invoke("optimize", "gait", "-d", str(design), "--workers", "1", "--out", str(out))
    assert result.exit_code == EXIT_BAD_INPUT, result.output
    assert "cannot flap" in result.stderr and not out.exists()


@pytest.mark.parametrize(
    "args",
    [
        ["--q-pitch", "1e308"],
        ["--r-fdc", "1e308"],
        ["--q-pitch", "1e-12"],
        ["--r-fdc", "0"],
        ["--search-beats", "100000000"],
    ],
    ids=["q-1e308", "r-1e308", "q-tiny", "r-0", "search-1e8"],
)
def test_synthesize_kc_refuses_an_unbounded_weight_or_search_before_any_work(args):
    """Issue 28 items 9 and 13: the weights within aerobat.limits' MIN/MAX_LQR_WEIGHT (1e308
    ended in a LinAlgError after 10 s), the orbit search within MAX_RK4_STEPS (1e8 search
    wingbeats ran on)."""
    result = runner.invoke(app, ["synthesize", "kc", "--design", "mimic", *args])
    assert result.exit_code == EXIT_BAD_INPUT, result.output
    text = " ".join(result.output.split())
    assert args[0] in text and ("give a weight from 1e-09 to 1e+09" in text or "MAX_RK4" in text)


def _oneloop_with(old: str, new: str, tmp_path, name="d.toml"):
    text = (design_path("examples/designs/oneloop.toml")).read_text(encoding="utf-8")
    assert old in text
    path = tmp_path / name
    path.write_text(text.replace(old, new), encoding="utf-8")
    return path


@pytest.mark.parametrize(
    ("old", "new", "words"),
    [
        (
            "value_mm = 7.5",
            "value_mm = true",
            "'value_mm' = True: give a number (not true/false, not a string)",
        ),
        ("value_mm = 31.324", "value_mm = 1e300", "less than or equal to 10000"),
        ("value_mm = 7.5", 'value_mm = "7.5"', "'value_mm' = '7.5': give a number"),
        ("crank_deg = 0.0", "crank_deg = 1e300", "less than or equal to 3600"),
        ("k_n_m = 2.5e5", "k_n_m = 1e300", "less than or equal to 1000000000000"),
    ],
    ids=["true-as-a-length", "1e300-mm", "a-string-length", "1e300-deg", "1e300-N-per-m"],
)
def test_a_length_that_is_not_a_plausible_number_is_refused_naming_it(tmp_path, old, new, words):
    """Issue 28 items 14, 15: `value_mm = true` was read as 1 mm; 1e300 mm flooded stderr with
    overflow warnings and printed a 300-digit gap."""
    result = runner.invoke(app, ["design", "check", str(_oneloop_with(old, new, tmp_path))])
    assert result.exit_code == EXIT_BAD_INPUT, result.output
    assert words in " ".join(result.output.split()) and "Warning" not in result.output


def test_a_file_nested_thousands_deep_is_one_line_not_a_recursion_error(tmp_path):
    """Issue 28 item 11: a deeply nested TOML design ended in a RecursionError traceback."""
    path = tmp_path / "deep.toml"
    path.write_text("[x]\na = " + "[" * 3000 + "]" * 3000 + "\n", encoding="utf-8")
    for args in (
        ["design", "check", str(path)],
        ["simulate", "-d", "mimic", "--config", str(path), "--out", str(tmp_path / "f.h5")],
    ):
        result = runner.invoke(app, args)
        assert result.exit_code == EXIT_BAD_INPUT, result.output
        assert "nested too deeply" in result.output and "Traceback" not in result.output


def test_an_fdc_no_link_uses_and_a_loop_closing_on_the_ground_are_named_not_a_traceback(tmp_path):
    """Issue 28 items 8 and 10: unused FDCs were accepted (and multiplied the corners); a loop
    closing at a ground joint ended in `ValueError: ('ground', 'j1') is not in list`."""
    unused = '[fdcs.spare]\nnominal_mm = 5.0\nmin_mm = 4.0\nmax_mm = 6.0\nsource = "x"\n\n'
    cases = (
        (_oneloop_with("[fdcs.l3]", unused + "[fdcs.l3]", tmp_path, "a.toml"), "'spare'"),
        (
            _oneloop_with('closes_at = "j3"', 'closes_at = "j1"', tmp_path, "b.toml"),
            "not at a joint on the ground",
        ),
    )
    for path, words in cases:
        result = runner.invoke(app, ["design", "check", str(path)])
        assert result.exit_code == EXIT_BAD_INPUT, result.output
        assert words in result.output and "Traceback" not in result.output


@pytest.mark.parametrize(
    ("key", "value", "words"),
    [("shoulder_deg", 1e308, "beyond ±3600°"), ("fdc_mm", {"l3b": 1e308}, "each > 0")],
)
def test_a_fit_target_holding_an_absurd_number_is_refused_naming_the_key(key, value, words):
    """Issue 28 item 12: a target holding 1e308 ended in scipy's `Residuals are not finite in
    the initial point`."""
    import json
    from pathlib import Path

    from aerobat.synthesis import FitInputError, target_from_json

    raw = json.loads((Path(__file__).parents[1] / "tools" / "mimic_target.json").read_text())
    if key == "shoulder_deg":
        raw[key][3] = value
    else:
        raw[key] = value
    with pytest.raises(FitInputError, match=f"{key}.*{re.escape(words)}"):
        target_from_json(raw)


def test_two_rods_of_one_name_and_a_crank_of_an_unknown_link_are_named_as_such(tmp_path):
    """Issue 28 item 15: two rods with one name passed; an unknown crank link was reported as
    "a crank must be a 'ks' link"."""
    cases = (
        (
            _oneloop_with('name = "L6"\nks_link', 'name = "L4"\nks_link', tmp_path, "r.toml"),
            "unique",
        ),
        (
            _oneloop_with(
                'link = "L1"\njoint = "j1"', 'link = "L9"\njoint = "j1"', tmp_path, "c.toml"
            ),
            "unknown link",
        ),
    )
    for path, words in cases:
        result = runner.invoke(app, ["design", "check", str(path)])
        assert result.exit_code == EXIT_BAD_INPUT, result.output
        assert words in result.output, result.output
