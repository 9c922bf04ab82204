"""The closed loop on any design: an FDC that shapes the massed humerus or radius (ks7's L3b,
L3c) is held at its reference, K_c 0; the pitch law, its search, its synthesis and the Gym
environment act through the free FDCs; a design without a free FDC is refused in one line."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from aerobat import dynamics as dyn
from aerobat import lawdesign, pitchlaw
from aerobat import sim as S
from aerobat.cli import EXIT_BAD_INPUT, app
from aerobat.design import DesignError, load_design
from aerobat.design.settings import Settings
from aerobat.flight import simulate
from aerobat.optimize import pitch_problem
from aerobat.pipeline import _gain

NEW_USER = Path(__file__).parent / "data" / "designs" / "new_user_two_fourbars.toml"


def all_held_design(tmp_path: Path) -> Path:
    """The new user's two four-bars with their FDCs made constant and the humerus's lever l3b
    an FDC instead: its only FDC shapes the massed humerus, so nothing is free."""
    text = NEW_USER.read_text()
    text = re.sub(r"bounds_source = [^\n]*\n", "", text)
    for name, value in (("l2", "35.0"), ("l4", "45.0")):
        text, n = re.subn(
            rf"\[fdcs\.{name}\]\nnominal_mm = {value}\nmin_mm = [^\n]*\nmax_mm = [^\n]*\n",
            f"[lengths.{name}]\nvalue_mm = {value}\n",
            text,
        )
        assert n == 1
    text, n = re.subn(
        r"\[lengths\.l3b\]\nvalue_mm = 12\.0\n",
        "[fdcs.l3b]\nnominal_mm = 12.0\nmin_mm = 11.9\nmax_mm = 12.1\n",
        text,
    )
    assert n == 1
    path = tmp_path / "all_held.toml"
    path.write_text(text.replace('name = "new_user_two_fourbars"', 'name = "all_held"'))
    return path


def test_ks7_holds_the_fdcs_on_its_massed_humerus_and_mimic_none():
    ks7 = load_design("ks7")
    assert S.held_fdcs(ks7) == ("L3b", "L3c")
    assert S.free_fdcs(ks7) == ("L5a", "L5b")
    assert S.pitch_inputs(ks7).tolist() == [2, 3]
    mimic = load_design("mimic")
    assert S.held_fdcs(mimic) == () and S.free_fdcs(mimic) == tuple(mimic.fdcs)


def test_a_gain_on_a_held_fdc_is_refused_in_one_line_naming_it_and_why():
    ks7 = load_design("ks7")
    with pytest.raises(DesignError) as err:
        S.check_gains(ks7, [0.0, 0.2, 0.1, 0.0])
    message = str(err.value)
    assert "K_c of L3c = 0.2 mm/deg" in message and "massed humerus L3" in message
    assert "L5a, L5b" in message and "\n" not in message
    S.check_gains(ks7, [0.0, 0.0, 0.1, -0.1])  # the free ones may move


def test_a_closed_loop_flight_on_ks7_holds_the_massed_fdcs_exactly_and_moves_the_free_ones():
    base = Settings().with_overrides(
        sim={"t_end_s": 0.05, "pitch_deg": 30.0},
        control={"controller": "pitch", "pitch_ref_deg": 20.0},
    )
    with pytest.raises(DesignError, match="K_c of L3b"):
        S.pack_model(
            load_design("ks7"), base.with_overrides(control={"kc_mm_per_deg": [0.1, 0, 0, 0]})
        )
    traj = simulate("ks7", base.with_overrides(control={"kc_mm_per_deg": [0.0, 0.0, 0.2, -0.2]}))
    assert traj.ok, traj.reason
    length = traj["fdc_length"]  # (n, side, FDC), m
    l_zp = np.array([f.nominal_mm for f in load_design("ks7").fdcs.values()]) * 1e-3
    assert np.array_equal(length[:, :, :2], np.broadcast_to(l_zp[:2], length[:, :, :2].shape))
    # a 10° pitch error asks 2 mm of L5a: it moves by a good part of that in 0.05 s
    assert np.ptp(length[:, 0, 2]) > 1e-4 and np.ptp(length[:, 0, 3]) > 1e-4


def test_the_pitch_search_covers_the_free_gains_and_holds_the_others_at_zero():
    p = pitch_problem("ks7", Settings())
    assert p.names == ("kc_L5a", "kc_L5b")
    assert p.settings([0.1, -0.2]).control.kc_mm_per_deg == (0.0, 0.0, 0.1, -0.2)
    mimic = pitch_problem("mimic", Settings())  # every FDC free: x is K_c, as before
    assert mimic.names == tuple(f"kc_{n}" for n in load_design("mimic").fdcs)
    assert mimic.settings([0.1, 0.2, 0.3, 0.4]).control.kc_mm_per_deg == (0.1, 0.2, 0.3, 0.4)
    # the pipeline reads the search's result back as K_c of every FDC
    from aerobat.summary import ok

    result = ok({"parameters": {"kc_L5a": 0.1, "kc_L5b": -0.2}})
    assert _gain(load_design("ks7"), result, "pitch") == (0.0, 0.0, 0.1, -0.2)


def test_the_synthesis_projection_keeps_a_held_fdcs_gain_exactly_zero():
    """synthesize_kc zeroes the held FDCs' columns of B and bounds their gain at 0 (ks7: L3b,
    L3c); on a lifted model where every FDC has authority over an unstable pitch, the
    projected gain of the held ones is exactly 0 and the free ones stabilise the loop."""
    n, pieces = 3, 4
    d = load_design("ks7")
    held_in = np.ones(len(d.fdcs), dtype=bool)
    held_in[S.pitch_inputs(d)] = False
    assert held_in.tolist() == [True, True, False, False]
    a = np.stack([np.diag([1.05 ** (1 / pieces), 0.5, 0.5])] * pieces)
    b = np.zeros((pieces, n, len(d.fdcs)))
    b[:, 0, :] = 0.01 * np.arange(1, len(d.fdcs) + 1)
    b = np.where(held_in[None, None, :], 0.0, b)
    lifted = lawdesign.Lifted(a, b, np.zeros((pieces, n)), ["pitch", "u", "w"], list(d.fdcs))
    bound = np.where(held_in, 0.0, 50.0)
    k, m_cl = pitchlaw.project_pitch_gain(lifted, np.eye(n), 1e-3, 0, np.ones(4), bound)
    assert k[0] == 0.0 and k[1] == 0.0
    assert abs(k[2]) > 1e-3 and abs(k[3]) > 1e-3
    assert max(abs(np.linalg.eigvals(m_cl))) < 1.0


def test_the_gym_env_on_ks7_acts_through_the_free_fdcs_only():
    from aerobat.envs import PitchHoldEnv

    env = PitchHoldEnv(design="ks7", episode_s=0.1)
    assert env.action_space.shape == (2,)
    env.reset(seed=0)
    env.step(np.array([1.0, -1.0], dtype=np.float32))
    ref = env.packed.model.fdc[dyn.FDC_ZP]
    assert np.array_equal(ref[:2], env.l_zp[:2])  # held at the reset's references
    assert ref[2] == env.l_max[2] and ref[3] == env.l_min[3]
    gains = PitchHoldEnv(design="ks7", episode_s=0.1, action_mode="gains")
    assert gains.action_space.shape == (4,)
    with pytest.raises(DesignError, match="K_c of L3b"):
        gains.stabiliser_policy([0.1, 0.0, 0.0, 0.0])


def test_a_design_without_a_free_fdc_is_refused_by_every_closed_loop(tmp_path):
    from aerobat.envs import PitchHoldEnv

    path = all_held_design(tmp_path)
    d = load_design(path)
    assert S.held_fdcs(d) == ("l3b",) and S.free_fdcs(d) == ()
    for refuse in (
        lambda: S.pitch_inputs(d),
        lambda: pitch_problem(str(path), Settings()),
        lambda: pitchlaw.synthesize_kc(d),  # before any flight
        lambda: PitchHoldEnv(design=d),
    ):
        with pytest.raises(DesignError, match="no free FDC"):
            refuse()
    out = tmp_path / "out"
    runner = CliRunner()
    for args in (
        ["synthesize", "kc", "--design", str(path), "--json"],
        ["simulate", "--design", str(path), "--controller", "pitch", "--out", str(out / "r.h5")],
    ):
        result = runner.invoke(app, args)
        assert result.exit_code == EXIT_BAD_INPUT, result.output
        # one line (after the automatic step's notice, which this design's stiff rods get)
        assert "no free FDC" in result.stderr.strip().splitlines()[-1]
        assert "Traceback" not in result.output
    assert not out.exists()


def test_the_report_names_the_held_fdcs_and_nothing_when_there_are_none():
    from aerobat.report import _held_note

    assert _held_note([]) == []  # mimic's report is as before
    (line,) = [x for x in _held_note(["L3b", "L3c"]) if x]
    assert line.startswith("Held at l_ref, K_c = 0: L3b, L3c")
