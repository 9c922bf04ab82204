"""Designs as data: loading, validation messages, provenance, round trips."""

from __future__ import annotations

import copy
import tomllib

import pytest
from tests.test_linkage import four_bar

from aerobat.design import DesignError, design_from_dict, design_path, load_design, shipped_designs
from aerobat.synthesis import dump_design_toml


def test_shipped_designs_are_ks7_and_mimic():
    assert {"ks7", "mimic"} <= set(shipped_designs())


@pytest.mark.parametrize("name", ["ks7", "mimic"])
def test_every_number_has_a_source(name):
    d = load_design(name)
    assert all(v.source for v in d.lengths.values())
    assert all(f.source and f.bounds_source for f in d.fdcs.values())
    assert all(s.source for s in d.stationary.values())
    assert all(link.source for link in d.links.values())
    assert all(c.source for c in d.cranks) and d.assembly.source
    assert all(r.source for r in d.rods)


def test_ks7_keeps_the_source_names_and_fdcs():
    d = load_design("ks7")
    assert {link.angle for link in d.links.values()} == {
        "theta1",
        "theta2",
        "theta3",
        "theta5",
        "theta6",
        "theta8",
        "theta9",
    }
    assert list(d.fdcs) == ["L3b", "L3c", "L5a", "L5b"]
    assert d.fdcs["L3b"].nominal_mm == 6.71
    assert d.fdcs["L3c"].source_min_mm == pytest.approx(0.8 * 6.0)
    assert d.fdcs["L3b"].source_max_mm == pytest.approx(3.0 * 6.71)


def test_mimic_has_the_seed_topology():
    d = load_design("mimic")
    assert len(d.links) == 12 and len(d.joints) == 17
    assert {j for j, m in d.joints.items() if "ground" in m} == {
        "j1",
        "j4",
        "j7",
        "j9",
        "j12",
        "j14",
    }
    assert [lp.closes_at for lp in d.loops_of("ks")] == ["j3", "j11", "j15"]
    assert list(d.fdcs) == ["l3b", "l3c", "l8b", "l10b"]
    ks_angles = [d.links[n].angle for n in d.links_of("ks")]
    assert ks_angles == [
        "theta1",
        "theta2",
        "theta4",
        "theta9",
        "theta10",
        "theta12",
        "theta13",
        "theta14",
    ]
    seed_optimum = {"l3b": 7.8, "l3c": 10.5, "l8b": 6.2, "l10b": 7.2}
    for n, mm in seed_optimum.items():
        assert d.fdcs[n].min_mm <= mm <= d.fdcs[n].max_mm


@pytest.mark.parametrize("name", ["ks7", "mimic"])
def test_dumped_toml_round_trips_exactly(name):
    d = load_design(name)
    raw = tomllib.loads(design_path(name).read_text())
    again = design_from_dict(tomllib.loads(dump_design_toml(raw)))
    assert again == d


def _broken(edit):
    raw = copy.deepcopy(four_bar())
    edit(raw)
    return raw


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (lambda r: r["links"]["crank"]["points"].update(B=[["zz", 0.0]]), r"unknown length"),
        (lambda r: r["joints"].update(E=["coupler", "rocker"]), r"no point named E"),
        (lambda r: r.update(loops=[]), r"tree|connections|equations"),
        (lambda r: r["fdcs"]["c"].update(min_mm=31.0), r"min_mm < nominal_mm < max_mm"),
        (lambda r: r["fdcs"]["c"].update(nominal_mm=-1.0), r"fdcs\.c\.nominal_mm"),
        (lambda r: r["assembly"]["guess_deg"].pop("t3"), r"needs a guess"),
        (lambda r: r["stationary"].pop("D"), r"no \[stationary\] entry"),
        (lambda r: r["cranks"][0].update(joint="B"), r"stationary joint"),
        (lambda r: r["links"]["crank"].update(colour="red"), r"links\.crank\.colour"),
        (lambda r: r["wing"].update(tip="nowhere"), r"wing\.tip"),
    ],
)
def test_broken_design_names_key_value_and_why(edit, message):
    with pytest.raises(DesignError, match=message) as err:
        design_from_dict(_broken(edit), where="broken.toml")
    assert str(err.value).startswith("broken.toml: key '")


def test_malformed_toml_names_the_file(tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text("[design\nname = 'x'\n")
    with pytest.raises(DesignError, match=r"bad\.toml: not valid TOML"):
        load_design(path)


def test_unknown_design_lists_the_shipped_ones():
    with pytest.raises(DesignError, match=r"unknown design 'nope'.*ks7"):
        load_design("nope")
    with pytest.raises(DesignError, match="no such design file"):
        load_design("missing.toml")


# -- the reference table: a paper's numbers are data of the design they describe ---------------


def test_mimic_carries_the_seeds_numbers_as_its_reference_each_with_a_source():
    from aerobat.design.schema import REFERENCE_NUMBERS

    ref = load_design("mimic").reference
    assert ref.fdc_ref_mm == {"l3b": 7.8, "l3c": 10.5, "l8b": 6.2, "l10b": 7.2}
    assert ref.pitch_deg == 33.0 and ref.mean_velocity_m_s == (-1.52, 0.0, -0.96)
    assert ref.kc_mm_per_deg == {"l3b": 0.42, "l3c": -0.26, "l8b": -0.38, "l10b": -0.097}
    assert ref.settling_s == 2.0
    assert all("seed" in ref.source_of(f) for f in REFERENCE_NUMBERS)


def test_a_design_without_a_reference_has_none():
    assert load_design("ks7").reference is None
    assert design_from_dict(four_bar()).reference is None


def with_reference(**fields):
    raw = copy.deepcopy(four_bar())
    raw["reference"] = {"source": "a paper", "fdc_ref_mm": {"c": 31.0}, "pitch_deg": 10.0}
    raw["reference"].update(fields)
    return raw


def test_a_valid_reference_round_trips_through_toml():
    raw = with_reference(kc_mm_per_deg={"c": 0.5}, sources={"kc_mm_per_deg": "its Table 2"})
    d = design_from_dict(raw)
    assert d.reference.source_of("kc_mm_per_deg") == "its Table 2"
    assert d.reference.source_of("pitch_deg") == "a paper"
    assert design_from_dict(tomllib.loads(dump_design_toml(raw))) == d


@pytest.mark.parametrize(
    ("fields", "key", "why"),
    [
        ({"fdc_ref_mm": {"c": 40.0}}, "reference.fdc_ref_mm.c", "outside the FDC's bounds"),
        ({"fdc_ref_mm": {"c": 31.0, "q": 1.0}}, "reference.fdc_ref_mm.q", "not an FDC"),
        ({"fdc_ref_mm": {}}, "reference.fdc_ref_mm", "no value for the FDC c"),
        ({"kc_mm_per_deg": {"zz": 0.1}}, "reference.kc_mm_per_deg.zz", "not an FDC"),
        ({"pitch_deg": 95.0}, "reference.pitch_deg", "less than or equal to 89"),
        ({"mean_velocity_m_s": [1.0, 2.0]}, "reference.mean_velocity_m_s", ""),
        ({"settling_s": -1.0}, "reference.settling_s", "greater than 0"),
        ({"sources": {"colour": "x"}}, "reference.sources.colour", "not a field"),
        ({"sources": {"settling_s": "x"}}, "reference.sources.settling_s", "no value"),
        ({"source": ""}, "reference.source", ""),
        ({"fdc_ref_mm": {"c": float("nan")}}, "reference.fdc_ref_mm.c", ""),
    ],
)
def test_a_bad_reference_is_one_line_naming_its_key(fields, key, why):
    with pytest.raises(DesignError) as err:
        design_from_dict(with_reference(**fields), where="lab.toml")
    message = str(err.value)
    assert message.startswith(f"lab.toml: key '{key}"), message
    assert why in message and "\n" not in message
