"""The virtual load cell (aerobat.loadcell, ``aerobat loadcell``): the clamped kernel, its
means, and the command line."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from typer.testing import CliRunner

from aerobat import dynamics as dyn
from aerobat import sim
from aerobat.cli import EXIT_BAD_INPUT, app
from aerobat.design import DesignError, load_design
from aerobat.design.settings import Settings
from aerobat.flight import simulate
from aerobat.integrate import evaluate_terms
from aerobat.loadcell import RESULTS, clamped_settings, loadcell, loadcell_sweep

runner = CliRunner()
SHORT = {"beats": 2, "spinup_beats": 2}


def test_still_wings_in_still_air_feel_no_force():
    r = loadcell("mimic", flap_hz=0.0, wind_m_s=(0, 0, 0), **SHORT)
    # the wings sag onto their rods under gravity at first: a few µm/s, 1e-11 N
    assert np.abs(r.force_W).max() < 1e-9 and np.abs(r.moment_B).max() < 1e-10


def test_still_wings_in_a_wind_feel_only_drag_and_lift():
    r = loadcell("mimic", flap_hz=0.0, wind_m_s=(-2, 0, 0), **SHORT)
    assert r.force_W[0] < 0  # the wind pushes the wing downstream (−x)
    assert abs(r.force_W[1]) < 1e-12


def test_clamped_symmetric_flapping_gives_no_side_force_roll_or_yaw():
    r = loadcell("mimic", pitch_deg=20.0, **SHORT)
    scale = abs(r.lift_N) + abs(r.thrust_N)
    assert abs(r.force_W[1]) < 1e-12 * scale
    assert abs(r.moment_B[0]) < 1e-12 * scale and abs(r.moment_B[2]) < 1e-12 * scale
    assert r.lift_N != 0.0


def test_clamp_holds_the_body_still_while_the_wings_flap():
    s = clamped_settings(Settings().with_overrides(sim={"t_end_s": 0.1}), pitch_deg=33.0)
    traj = simulate("mimic", s)
    assert traj.ok
    assert np.array_equal(traj["x_W"], np.zeros_like(traj["x_W"]))
    assert np.all(traj["R_WB"] == traj["R_WB"][0]) and np.all(traj["omega_B"] == 0.0)
    assert np.ptp(traj["theta_shoulder"][:, 0]) > 0.5  # the wing flapped
    assert traj["pitch"][0] == pytest.approx(math.radians(33.0))


def test_load_cell_means_are_the_means_of_the_kernels_aero_force():
    """The load cell's force is the mean of the clamped run's aero-force samples, and at the
    clamped run's states the free-flight kernel computes the same aero force."""
    beats, spin = 2, 2
    r = loadcell("mimic", pitch_deg=10.0, beats=beats, spinup_beats=spin)
    s = clamped_settings(Settings(), pitch_deg=10.0).with_overrides(
        sim={"t_end_s": (beats + spin) / 10.0, "save_every": 1}
    )
    traj = simulate("mimic", s)
    window = traj["t"] > spin / 10.0 + 1e-12
    assert window.sum() == beats * 1000
    assert np.allclose(traj["aero_force_W"][window].mean(axis=0), r.force_W, rtol=1e-12)
    # the same state through the free (unclamped) model's kernel
    clamped = sim.pack_model(load_design("mimic"), s)
    free = sim.pack_model(load_design("mimic"), s.with_overrides(sim={"clamped": False}))
    _, status, _, y, rot, q1 = sim.rollout(
        clamped.model, clamped.y0, clamped.r0, clamped.q1_0, 1e-4, 1500, 1500, 0.0, False
    )
    assert status == dyn.STATUS_OK
    f_clamped = evaluate_terms(clamped.model, y, rot, q1).aero_force_W
    f_free = evaluate_terms(free.model, y, rot, q1).aero_force_W
    assert np.array_equal(f_clamped, f_free) and np.abs(f_free).max() > 1e-3


def _segment_coms_b(packed, theta_s: np.ndarray, theta_e: np.ndarray) -> np.ndarray:
    """Mass-weighted sum of the four segments' CoMs (n, 3), kg m, B, from the joint angles
    (n, 2) alone: r = M_σ p_S + R_x(σθs) M_σ c_H and M_σ p_S + R_x(σθs) M_σ l_E +
    R_x(σ(θs+θe)) M_σ c_R (docs/model.md), not the kernel's CoM column."""
    vec, s = packed.model.vec, packed.model.s
    total = np.zeros((theta_s.shape[0], 3))
    for side, sigma in ((0, 1.0), (1, -1.0)):
        mirror = np.diag([1.0, sigma, 1.0])
        phi_h = sigma * theta_s[:, side]
        phi_r = sigma * (theta_s[:, side] + theta_e[:, side])
        shoulder = mirror @ vec[dyn.V_P_SHOULDER]
        elbow = shoulder + np.einsum("nij,j->ni", rot_x(phi_h), mirror @ vec[dyn.V_L_ELBOW])
        hum = shoulder + np.einsum("nij,j->ni", rot_x(phi_h), mirror @ vec[dyn.V_C_HUM])
        rad = elbow + np.einsum("nij,j->ni", rot_x(phi_r), mirror @ vec[dyn.V_C_RAD])
        total += s[dyn.S_M_HUM] * hum + s[dyn.S_M_RAD] * rad
    return total


def rot_x(phi: np.ndarray) -> np.ndarray:
    """R_x(φ) (n, 3, 3) for angles φ (n,)."""
    c, s = np.cos(phi), np.sin(phi)
    out = np.zeros((phi.shape[0], 3, 3))
    out[:, 0, 0] = 1.0
    out[:, 1, 1], out[:, 1, 2], out[:, 2, 1], out[:, 2, 2] = c, -s, s, c
    return out


@pytest.mark.parametrize("pitch_deg", [0.0, 20.0])
def test_pitch_moment_is_about_the_cycle_mean_com(pitch_deg):
    """The reported moment is the clamped flight's mean aero moment transferred to the
    cycle-mean CoM c̄: about a point p the same loads give M_p = M_o − p × F̄ (M_o about the
    body origin), and only p = c̄ (up to a slide along F̄) gives the reported one. c̄ is
    recomputed here from the masses and the sampled joint angles, not from the kernel's CoM."""
    beats, spin = SHORT["beats"], SHORT["spinup_beats"]
    r = loadcell("mimic", pitch_deg=pitch_deg, **SHORT)
    s = clamped_settings(Settings(), pitch_deg=pitch_deg).with_overrides(
        sim={"t_end_s": (beats + spin) / 10.0, "save_every": 1}
    )
    traj = simulate("mimic", s)
    window = traj["t"] > spin / 10.0 + 1e-12
    packed = sim.pack_model(load_design("mimic"), s)
    ph = s.physical
    mass = ph.body_mass_kg + 2 * (ph.humerus_mass_kg + ph.radius_mass_kg)
    # the body's CoM is the body origin: the robot's CoM is the segments' share only
    c_bar = (
        _segment_coms_b(packed, traj["theta_shoulder"][window], traj["theta_elbow"][window]).mean(
            axis=0
        )
        / mass
    )
    r_wb = traj["R_WB"][0]
    f_b = r_wb.T @ traj["aero_force_W"][window].mean(axis=0)
    m_o = traj["aero_moment_B"][window].mean(axis=0)
    scale = np.abs(r.moment_B).max()
    np.testing.assert_allclose(r.com_B_m, c_bar, rtol=0, atol=1e-12)
    np.testing.assert_allclose(r.moment_B, m_o - np.cross(c_bar, f_b), rtol=0, atol=1e-9 * scale)
    assert r.com_B_m[0] < 0  # the wings sit 10 cm behind the body: the CoM lies behind it
    # the reference point matters here: about the body origin, or 1 cm off the CoM across the
    # force, the same flight's moment differs by p × F̄, far more than the tolerance above
    assert np.abs(np.cross(c_bar, f_b)).max() > 0.5 * scale
    across = np.cross(f_b, [0.0, 1.0, 0.0])  # in the x–z plane, ⊥ F̄
    for p in (np.zeros(3), c_bar + 0.01 * across / np.linalg.norm(across)):
        m_p = m_o - np.cross(p, f_b)
        assert np.abs(m_p - r.moment_B).max() > 1e-3 * np.linalg.norm(f_b)
    # sliding the point along F̄ leaves the moment unchanged (the line of action)
    m_slid = m_o - np.cross(c_bar + 0.05 * f_b / np.linalg.norm(f_b), f_b)
    np.testing.assert_allclose(m_slid, r.moment_B, rtol=0, atol=1e-9 * scale)
    assert r.weight_N == pytest.approx(0.028 * 9.81)


def test_sweep_changes_one_variable_and_keeps_the_others():
    f = load_design("mimic").fdcs
    values = [f["l3b"].min_mm, f["l3b"].nominal_mm, f["l3b"].max_mm]
    out = loadcell_sweep("mimic", None, "l3b", values, pitch_deg=5.0, **SHORT)
    assert [r.fdc_mm["l3b"] for r in out] == pytest.approx(values)
    assert all(r.pitch_deg == 5.0 for r in out)
    assert all(r.fdc_mm["l3c"] == pytest.approx(f["l3c"].nominal_mm) for r in out)
    with pytest.raises(DesignError, match="cannot sweep 'nope'"):
        loadcell_sweep("mimic", None, "nope", [1.0])


def test_cli_json_has_every_documented_key():
    result = runner.invoke(
        app,
        [
            *("loadcell", "--design", "mimic", "--pitch-deg", "0", "--wind-ms", "0,0,0"),
            *("--json", "--beats", "2", "--spinup-beats", "2"),
        ],
    )
    assert result.exit_code == 0, result.output
    doc = json.loads(result.output)
    assert set(doc) == set(RESULTS)
    assert doc["lift_N"] == doc["force_W"][2] and doc["thrust_N"] == doc["force_W"][0]
    assert doc["wind_m_s"] == [0.0, 0.0, 0.0] and doc["beats"] == 2


def test_cli_sweep_writes_csv_and_plot(tmp_path):
    csv_path, png = tmp_path / "s.csv", tmp_path / "s.png"
    result = runner.invoke(
        app,
        [
            *("loadcell", "-d", "mimic", "--sweep", "pitch_deg=-20:20:20", "--out", str(csv_path)),
            *("--plot", str(png), "--beats", "1", "--spinup-beats", "1"),
        ],
    )
    assert result.exit_code == 0, result.output
    lines = csv_path.read_text().splitlines()
    assert lines[0].startswith("pitch_deg,lift_N,thrust_N") and len(lines) == 4
    assert png.stat().st_size > 1000


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--sweep", "nope=1:2:1"], "cannot sweep 'nope'"),
        (["--sweep", "l3b=9:6:1"], "START ≤ STOP"),
        (["--fdc", "l3b=30"], "outside the bounds"),
        (["--beats", "0"], "--beats 0"),
        (["--wind-ms", "1,2"], "--wind-ms"),
        (["--out", "x.csv"], "add --sweep"),
        (["--sweep", "pitch_deg=0:10:5", "--out", "x.txt"], ".csv or .json"),
    ],
)
def test_cli_bad_input_exits_2_naming_the_value_and_writes_nothing(tmp_path, args, message):
    result = runner.invoke(app, ["loadcell", "-d", "mimic", *args], catch_exceptions=False)
    assert result.exit_code == EXIT_BAD_INPUT
    assert message in result.output
    assert "Traceback" not in result.output
    assert list(tmp_path.iterdir()) == []


def test_cli_refuses_a_config_whose_trailing_edge_crosses_the_leading_edge(tmp_path):
    cfg = tmp_path / "bad.toml"
    cfg.write_text(
        '[planform]\nshape = "custom"\n'
        "[planform.humerus]\nspan_fraction = [0, 1]\nleading_edge_mm = [50, 10]\n"
        "trailing_edge_mm = [-50, 20]\n"
        "[planform.radius]\nspan_fraction = [0, 1]\nleading_edge_mm = [50, 50]\n"
        "trailing_edge_mm = [-50, -50]\n"
    )
    result = runner.invoke(app, ["loadcell", "-d", "mimic", "--config", str(cfg)])
    assert result.exit_code == EXIT_BAD_INPUT
    assert "planform.humerus" in result.output and "trailing edge" in result.output


def test_mimic_carries_its_weight_on_the_bench():
    """Issue 8's bench: level, nominal FDCs, 10 Hz: lift ≥ 0.9 W in still air, ≥ 1.0 W in the
    seed's wind (measured 1.45 W and 1.56 W)."""
    still = loadcell("mimic", pitch_deg=0.0, wind_m_s=(0.0, 0.0, 0.0))
    windy = loadcell("mimic", pitch_deg=0.0, wind_m_s=(-2.0, 0.0, 0.0))
    assert still.lift_N >= 0.9 * still.weight_N
    assert windy.lift_N >= 1.0 * windy.weight_N


@pytest.mark.slow
def test_massed_wing_follows_the_ks_at_every_fdc_corner():
    """All 81 low/nominal/high corners, clamped 0.5-s flaps (0.3 s of spin-up, then two
    wingbeats): the massed humerus and radius stay near the KS pose (measured worst 5.5°
    shoulder, 9.6° radius); a rod snapping to its other closure would put the radius tens of
    degrees off. After the spin-up the wing repeats itself: 1-s flaps give every corner's worst
    angles to the same 0.01° (measured 2026-12-17) at twice the cost."""
    from aerobat.loadcell import following_at_corners

    results = following_at_corners("mimic", workers=2, t_end_s=0.5)
    assert len(results) == 81
    assert all(r.status == "ok" for r in results), [r.reason for r in results if r.status != "ok"]
    assert max(r.shoulder_deg for r in results) <= 8.0
    assert max(r.radius_deg for r in results) <= 12.0
