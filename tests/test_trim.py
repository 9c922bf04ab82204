"""Trim on the load cell (aerobat.trim, ``aerobat trim``)."""

from __future__ import annotations

import json
from types import SimpleNamespace

import numpy as np
import pytest
from typer.testing import CliRunner

from aerobat import trim as trim_mod
from aerobat.cli import EXIT_BAD_INPUT, app
from aerobat.design import load_design
from aerobat.loadcell import loadcell

runner = CliRunner()


class PlateToy:
    """A plate pivoting about its CoM at the quarter chord of a plate with a built-in angle θ0:
    its lift acts a lever e behind the CoM, so M = −k sin(θ − θ0) with k ∝ e (stiffness −k
    at θ0), and an FDC "flap" l shifts the built-in angle by g (l − l0) per mm."""

    def __init__(self, theta0=25.0, k=2e-3, g=3.0, l0=8.0, offset=0.0):
        self.theta0, self.k, self.g, self.l0, self.offset = theta0, k, g, l0, offset

    def __call__(self, design, settings=None, *, pitch_deg, fdc_mm=None, **_):
        l3b = (fdc_mm or {}).get("l3b", self.l0)
        built_in = self.theta0 + self.g * (l3b - self.l0)
        m_y = self.offset - self.k * np.sin(np.radians(pitch_deg - built_in))
        return SimpleNamespace(
            moment_B=np.array([0.0, m_y, 0.0]),
            fdc_mm={"l3b": l3b, "l3c": 10.0, "l8b": 6.0, "l10b": 7.0},
            lift_N=0.3,
            thrust_N=0.01,
            weight_N=0.27,
        )


@pytest.fixture
def toy(monkeypatch):
    plate = PlateToy(l0=load_design("mimic").fdcs["l3b"].nominal_mm)
    monkeypatch.setattr(trim_mod, "loadcell", plate)
    return plate


def test_plate_toy_trims_at_its_built_in_angle_with_restoring_stiffness(toy):
    r = trim_mod.trim("mimic", workers=1)
    assert r.trim_pitch_deg == pytest.approx(toy.theta0, abs=2 * trim_mod.PITCH_TOL_DEG)
    k_per_deg = toy.k * np.pi / 180
    assert r.dM_dpitch_Nm_per_deg == pytest.approx(-k_per_deg, rel=1e-3)
    # dM/dl = k cos(0) g per mm, in degrees: k g π/180
    assert r.dM_dfdc_Nm_per_mm["l3b"] == pytest.approx(k_per_deg * toy.g, rel=1e-3)
    assert r.dM_dfdc_Nm_per_mm["l3c"] == 0.0
    f = load_design("mimic").fdcs["l3b"]
    lo, hi = r.trim_at_fdc_bounds_deg["l3b"]
    assert lo == pytest.approx(toy.theta0 + toy.g * (f.min_mm - f.nominal_mm), abs=0.05)
    assert hi == pytest.approx(toy.theta0 + toy.g * (f.max_mm - f.nominal_mm), abs=0.05)
    assert r.trim_at_fdc_bounds_deg["l8b"] == [pytest.approx(toy.theta0, abs=0.05)] * 2


def test_no_trim_is_a_clear_result_not_an_error(toy):
    toy.offset = 1.5 * toy.k  # a nose-down moment larger than any restoring one: one sign
    r = trim_mod.trim("mimic", fdc_bounds=False, workers=1)
    assert not r.trimmed and r.trim_pitch_deg is None and r.roots_deg == []
    assert "no trim in [-89°, 89°]" in r.summary()
    assert r.to_json()["trim_pitch_deg"] is None


def test_the_restoring_root_is_chosen_among_several(toy, monkeypatch):
    # M = −k sin(2(θ − θ0)) has roots every 90°: restoring at θ0 (and θ0 ± 180°)
    def two(design, settings=None, *, pitch_deg, fdc_mm=None, **kw):
        out = PlateToy.__call__(toy, design, pitch_deg=2 * pitch_deg - toy.theta0, fdc_mm=fdc_mm)
        return out

    monkeypatch.setattr(trim_mod, "loadcell", two)
    r = trim_mod.trim("mimic", fdc_bounds=False, workers=1)
    assert len(r.roots_deg) >= 2
    assert r.dM_dpitch_Nm_per_deg < 0
    assert r.trim_pitch_deg == pytest.approx(toy.theta0, abs=0.05)


@pytest.mark.slow
def test_trim_of_the_robot_is_a_zero_of_the_load_cell_pitch_moment():
    # three wingbeats of spin-up, not five: the clamped wing repeats itself after 0.3 s (the
    # trim moves by 1e-6°, measured 2026-12-17), at 5 wingbeats a load cell instead of 7
    short = {"beats": 2, "spinup_beats": 3}
    r = trim_mod.trim("mimic", wind_m_s=(-2.0, 0.0, 0.0), fdc_bounds=False, **short)
    # the real robot trims in the seed's wind (docs: measured); no trim is a failure here
    assert r.trimmed, r.summary()
    assert -89.0 <= r.trim_pitch_deg <= 89.0
    m = loadcell("mimic", pitch_deg=r.trim_pitch_deg, wind_m_s=(-2.0, 0.0, 0.0), **short)
    scale = np.abs(r.grid_moment_Nm).max()
    assert abs(m.moment_B[1]) < 1e-2 * scale


def test_cli_json_keys_and_bad_input(tmp_path, toy):
    result = runner.invoke(app, ["trim", "-d", "mimic", "--json"])
    assert result.exit_code == 0, result.output
    doc = json.loads(result.output)
    assert set(doc) == set(trim_mod.RESULTS)
    assert doc["trim_pitch_deg"] == pytest.approx(toy.theta0, abs=0.05)
    for args, message in (
        (["--fdc", "l3b=99"], "outside the bounds"),
        (["--wind-ms", "a,b,c"], "--wind-ms"),
        (["--plot", str(tmp_path / "t.xyz")], "cannot write figures as .xyz"),
    ):
        bad = runner.invoke(app, ["trim", "-d", "mimic", *args])
        assert bad.exit_code == EXIT_BAD_INPUT, bad.output
        assert message in bad.output
    assert list(tmp_path.iterdir()) == []
