"""The attitude law: per-wing FDC references from roll, pitch and the body rates
(aerobat.control.fdc_references), its gain files (aerobat.gains) and the new initial states."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from aerobat import dynamics as dyn
from aerobat.control import fdc_references, pitch_angle, roll_angle, yaw_angle
from aerobat.design import DesignError, digest, load_design
from aerobat.design.settings import Settings
from aerobat.flight import simulate
from aerobat.gains import AttitudeGains, gain_inputs, load_gains
from aerobat.sim import ATTITUDE_STATES, pack_model
from aerobat.so3 import euler_zyx, rotation_zyx

KC = (0.42, -0.26, -0.38, -0.097)  # the seed's K_c, mm/deg
SHORT = {"t_end_s": 0.05, "save_every": 50}


def _fdc_rows(n_f=2):
    fdc = np.zeros((dyn.N_FDC_ROWS, n_f))
    fdc[dyn.FDC_ZP] = [0.010, 0.008]
    fdc[dyn.FDC_ZP_R] = [0.010, 0.008]
    fdc[dyn.FDC_MIN] = [0.008, 0.0064]
    fdc[dyn.FDC_MAX] = [0.012, 0.0096]
    return fdc


def test_a_roll_gain_of_opposite_sign_on_the_wings_moves_them_oppositely_and_saturates():
    fdc = _fdc_rows()
    k_roll = np.array([3e-3, -1.5e-3])  # m/rad, left wing; the right wing the opposite
    fdc[dyn.FDC_K + dyn.ATT_ROLL] = k_roll
    fdc[dyn.FDC_K + dyn.N_ATT + dyn.ATT_ROLL] = -k_roll
    s = np.zeros(dyn.N_S)
    phi = math.radians(5.0)
    r_wb = rotation_zyx(0.3, 0.0, phi)
    out = fdc_references(fdc, s, dyn.CTRL_ATTITUDE, r_wb, np.zeros(3), np.empty((2, 2)))
    assert np.allclose(out[0] - fdc[dyn.FDC_ZP], -k_roll * phi)
    assert np.allclose(out[1] - fdc[dyn.FDC_ZP], k_roll * phi)
    big = fdc_references(
        fdc, s, dyn.CTRL_ATTITUDE, rotation_zyx(0.0, 0.0, 1.5), np.zeros(3), np.empty((2, 2))
    )
    assert np.all(big >= fdc[dyn.FDC_MIN]) and np.all(big <= fdc[dyn.FDC_MAX])
    assert big[0, 0] == fdc[dyn.FDC_MIN, 0] and big[1, 0] == fdc[dyn.FDC_MAX, 0]


def test_the_rate_columns_act_on_the_body_rates_and_the_yaw_rate_reference():
    fdc = _fdc_rows()
    fdc[dyn.FDC_K + dyn.ATT_YAW_RATE] = [2e-4, 0.0]
    fdc[dyn.FDC_K + dyn.N_ATT + dyn.ATT_ROLL_RATE] = [0.0, 3e-4]
    s = np.zeros(dyn.N_S)
    s[dyn.S_YAW_RATE_REF] = 0.5
    omega = np.array([0.2, -0.1, 1.0])
    out = fdc_references(fdc, s, dyn.CTRL_ATTITUDE, np.eye(3), omega, np.empty((2, 2)))
    assert out[0, 0] == pytest.approx(0.010 + 2e-4 * (0.5 - 1.0), abs=1e-15)
    assert out[1, 1] == pytest.approx(0.008 + 3e-4 * (0.0 - 0.2), abs=1e-15)
    assert out[0, 1] == 0.008 and out[1, 0] == 0.010


def test_the_heading_column_acts_on_the_wrapped_heading_error():
    """ψ_ref − ψ the short way round: a heading of 179° against a reference of −179° is an
    error of −2°, not 358°."""
    fdc = _fdc_rows()
    k_psi = np.array([1e-3, -5e-4])  # m/rad, left wing
    fdc[dyn.FDC_K + dyn.ATT_HEADING] = k_psi
    fdc[dyn.FDC_K + dyn.N_ATT + dyn.ATT_HEADING] = -k_psi
    s = np.zeros(dyn.N_S)
    s[dyn.S_HEADING_REF] = math.radians(-179.0)
    out = fdc_references(
        fdc,
        s,
        dyn.CTRL_ATTITUDE,
        rotation_zyx(math.radians(179.0), 0.0, 0.0),
        np.zeros(3),
        np.empty((2, 2)),
    )
    e = math.radians(2.0)  # -179° - 179° = -358° = +2°
    np.testing.assert_allclose(out[0] - fdc[dyn.FDC_ZP], k_psi * e, rtol=1e-9)
    np.testing.assert_allclose(out[1] - fdc[dyn.FDC_ZP], -k_psi * e, rtol=1e-9)


def test_a_gain_file_without_the_heading_column_flies_bit_for_bit_as_with_a_zero_one(tmp_path):
    """A gain written before the heading column (five states) reads with heading gain 0, and a
    zero heading column changes no flight: the heading term is added last."""
    design = load_design("mimic")
    n_f = len(design.fdcs)
    k = np.zeros((2 * n_f, len(ATTITUDE_STATES)))
    k[:n_f, 0], k[n_f:, 0] = 0.05, -0.05
    k[:n_f, 1] = k[n_f:, 1] = KC
    nominal = {n: f.nominal_mm for n, f in design.fdcs.items()}
    new = AttitudeGains(
        design.name, digest(design), tuple(design.fdcs), k, pitch_ref_deg=33.0, fdc_ref_mm=nominal
    )
    raw = new.to_json()
    raw["states"], raw["units"] = raw["states"][:5], raw["units"][:5]
    raw["gain"] = [row[:5] for row in raw["gain"]]
    raw["reference"].pop("heading_deg")
    path = tmp_path / "old.json"
    path.write_text(json.dumps(raw))
    old = load_gains(path, design)
    assert old.gain_mm.shape == (2 * n_f, 6) and np.all(old.gain_mm[:, 5] == 0.0)
    base = Settings().with_overrides(sim={**SHORT, "roll_deg": 5.0, "yaw_rate_rad_s": 0.5})
    a, b = simulate(design, old.apply(base)), simulate(design, new.apply(base))
    five = base.with_overrides(
        control={"controller": "attitude", "attitude_gain": tuple(tuple(r[:5]) for r in k)}
    )
    assert five.control.attitude_gain == tuple(tuple(r) for r in k)  # padded with heading 0
    for name in ("x_W", "R_WB", "omega_B", "fdc_length"):
        assert np.array_equal(a[name], b[name]), name


def test_roll_and_pitch_are_the_zyx_angles_of_r_wb():
    rng = np.random.default_rng(3)
    for _ in range(20):
        psi, th, ph = rng.uniform(-1.2, 1.2, 3)
        r = rotation_zyx(psi, th, ph)
        assert roll_angle(r) == pytest.approx(ph, abs=1e-12)
        assert pitch_angle(r) == pytest.approx(th, abs=1e-12)
        assert euler_zyx(r)[2] == pytest.approx(roll_angle(r), abs=1e-14)
        assert yaw_angle(r) == pytest.approx(psi, abs=1e-12)


@pytest.mark.parametrize("roll_deg", [0.0, 4.0])
def test_the_seed_pitch_law_is_the_attitude_law_with_both_wings_alike(roll_deg):
    """Both wings alike, the pitch column K_c only: the same flight bit for bit (on the
    mirror fast path at roll 0, on the general path with a roll)."""
    design = load_design("mimic")
    base = Settings().with_overrides(
        sim={**SHORT, "pitch_deg": 43.0, "roll_deg": roll_deg, "yaw_rate_rad_s": 0.3}
    )
    pitch = base.with_overrides(
        control={"controller": "pitch", "kc_mm_per_deg": KC, "pitch_ref_deg": 33.0}
    )
    attitude = AttitudeGains.from_pitch(design, KC, 33.0).apply(base)
    a, b = simulate(design, pitch), simulate(design, attitude)
    assert a.ok and b.ok
    moved = np.ptp(a["fdc_length"][:, 0, 0])
    assert moved > 1e-5  # the law acted (10° of pitch error)
    for name in ("x_W", "R_WB", "omega_B", "fdc_length", "theta_shoulder"):
        assert np.array_equal(a[name], b[name]), name


def test_an_initial_roll_and_yaw_rate_set_the_state():
    p = pack_model(
        load_design("mimic"),
        Settings().with_overrides(sim={"pitch_deg": 30.0, "roll_deg": 10.0, "yaw_rate_rad_s": 1.0}),
    )
    psi, th, ph = euler_zyx(p.r0)
    assert (psi, math.degrees(th), math.degrees(ph)) == pytest.approx((0.0, 30.0, 10.0))
    assert p.y0[dyn.Y_V + 9] == 1.0
    np.testing.assert_allclose(p.r0 @ p.r0.T, np.eye(3), atol=1e-15)


def test_an_asymmetric_roll_gain_rolls_the_robot_back_within_a_wingbeat_of_sign():
    """A roll gain that lengthens the lower wing's FDCs gives different references on the two
    wings from a rolled start: the flight leaves the mirror-symmetric subspace, the wings'
    FDC lengths differ with the sign of the roll."""
    design = load_design("mimic")
    n_f = len(design.fdcs)
    k = np.zeros((2 * n_f, len(ATTITUDE_STATES)))
    k[:n_f, 0] = 0.05
    k[n_f:, 0] = -0.05
    g = AttitudeGains(design.name, "", tuple(design.fdcs), k, pitch_ref_deg=33.0)
    traj = simulate(design, g.apply(Settings().with_overrides(sim={**SHORT, "roll_deg": 5.0})))
    assert traj.ok
    diff = traj["fdc_length"][-1, 0] - traj["fdc_length"][-1, 1]
    assert np.all(np.sign(diff) == -1.0)  # e_roll < 0: left shorter, right longer


# --- gain files ---------------------------------------------------------------------------


def _gain_file(tmp_path, design, changes=None):
    raw = AttitudeGains.from_pitch(design, KC, 33.0, {"l3b": 7.8}).to_json()
    raw.update(changes or {})
    path = tmp_path / "g.json"
    path.write_text(json.dumps(raw))
    return path


def test_a_gain_file_round_trips(tmp_path):
    design = load_design("mimic")
    g = AttitudeGains.from_pitch(design, KC, 31.5, {"l3b": 7.8})
    back = load_gains(g.save(tmp_path / "g.json"), design)
    assert np.array_equal(back.gain_mm, g.gain_mm)
    assert back.pitch_ref_deg == 31.5 and back.fdc_ref_mm == {"l3b": 7.8}
    s = back.apply(Settings())
    assert s.control.controller == "attitude" and s.control.fdc_ref_mm["l3b"] == 7.8


@pytest.mark.parametrize(
    "changes, words",
    [
        ({"gain": [[0.0] * 5] * 3}, "'gain' must be 8 rows"),
        ({"gain": [[0.0] * 4] * 8}, "of 4 columns"),
        ({"design": "ks7"}, "for design 'ks7', not 'mimic'"),
        ({"design_sha256": "0" * 64}, "design_sha256"),
        ({"states": ["pitch", "roll", "roll rate", "pitch rate", "yaw rate"]}, "'states'"),
        ({"inputs": gain_inputs(["a", "b", "c", "d"])}, "'inputs'"),
        ({"gain": [[float("nan")] + [0.0] * 5] + [[0.0] * 6] * 7}, "'gain[0][0]' = nan"),
        (
            {"reference": {"roll_deg": 0.0, "pitch_deg": float("inf"), "yaw_rate_rad_s": 0.0}},
            "reference.pitch_deg",
        ),
        ({"reference": {"roll_deg": 0.0}}, "'reference' = {'roll_deg': 0.0} must be a table"),
        ({"fdc_ref_mm": None}, "'fdc_ref_mm' = None must name FDCs of mimic"),
        ({"fdc_ref_mm": {"l3b": 1e300}}, "'fdc_ref_mm.l3b' = 1e+300 mm is outside FDC l3b's"),
        ({"gain": [[1e300] + [0.0] * 5] + [[0.0] * 6] * 7}, "'gain[0][0]' = 1e+300: above 100"),
        ({"kind": "something else"}, "not an attitude gain file"),
    ],
)
def test_a_bad_gain_file_is_named_in_one_line(tmp_path, changes, words):
    """Issue 28 item 5 too: a file without its reference used to fly at 33°."""
    design = load_design("mimic")
    with pytest.raises(DesignError) as err:
        load_gains(_gain_file(tmp_path, design, changes), design)
    assert words in str(err.value) and "\n" not in str(err.value)


def test_simulate_cli_flies_a_gain_file_and_refuses_a_bad_one(tmp_path):
    from typer.testing import CliRunner

    from aerobat.cli import app

    design = load_design("mimic")
    good = _gain_file(tmp_path, design)
    run = CliRunner()
    out = tmp_path / "f.h5"
    args = ["simulate", "--design", "mimic", "--t-end", "0.02", "--out", str(out)]
    res = run.invoke(app, [*args, "--controller", "attitude", "--gains", str(good)])
    assert res.exit_code == 0, res.output
    assert out.exists()
    bad = tmp_path / "bad.json"
    raw = json.loads(good.read_text())
    raw["gain"] = raw["gain"][:3]
    bad.write_text(json.dumps(raw))
    out2 = tmp_path / "g.h5"
    for extra in (
        ["--controller", "attitude", "--gains", str(bad)],
        ["--gains", str(good)],  # no --controller attitude
        ["--controller", "attitude"],  # no gain
        ["--roll-deg", "120"],
    ):
        res = run.invoke(app, [*args[:-1], str(out2), *extra])
        assert res.exit_code == 2, (extra, res.output)
        assert not out2.exists()
        assert len(res.output.strip().splitlines()) <= 2, res.output


@pytest.mark.parametrize(
    "extra, words",
    [
        (["--q-roll", "inf"], "--q-roll"),
        (["--r-fdc", "0"], "--r-fdc"),
        (["--kc-mm-per-deg", "1,2"], "--kc-mm-per-deg"),
        (["--pitch-ref-deg", "95"], "±89"),
    ],
)
def test_synthesize_attitude_refuses_bad_input_in_one_line(tmp_path, extra, words):
    from typer.testing import CliRunner

    from aerobat.cli import app

    out = tmp_path / "g.json"
    res = CliRunner().invoke(
        app, ["synthesize", "attitude", "--design", "mimic", "--out", str(out), *extra]
    )
    assert res.exit_code == 2, res.output
    assert words in res.output and not out.exists()


@pytest.mark.parametrize("key", ["design_sha256", "reference", "fdc_ref_mm"])
def test_a_gain_file_without_what_it_was_designed_about_is_refused_naming_the_key(tmp_path, key):
    """Issue 28 item 5: without its reference the law flew at the default 33° (the synthesis's
    was −5.83°), without its digest or gait in silence."""
    design = load_design("mimic")
    path = _gain_file(tmp_path, design)
    raw = json.loads(path.read_text())
    raw.pop(key)
    path.write_text(json.dumps(raw))
    with pytest.raises(DesignError, match=f"no '{key}'.*synthesize the gain again"):
        load_gains(path, design)
