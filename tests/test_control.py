"""Control laws (seed eqs. 21–22) and their units at the boundary."""

from __future__ import annotations

import math

import numpy as np
import pytest

from aerobat import dynamics as dyn
from aerobat import sim
from aerobat.control import crank_acceleration, fdc_acceleration, fdc_reference_np
from aerobat.design import DesignError, load_design
from aerobat.design.settings import Settings, settings_from_dict

L_ZP = np.array([8e-3, 10e-3, 6e-3, 7e-3])
KC = np.array([0.42, -0.26, -0.38, -0.097]) * 1e-3 * 180 / math.pi  # m/rad
LO, HI = 0.8 * L_ZP, 1.2 * L_ZP


def test_open_loop_reference_is_constant():
    out = fdc_reference_np(L_ZP, KC, LO, HI, 0.5, 0.1, False)
    assert np.array_equal(out, L_ZP)


def test_pitch_stabiliser_moves_fdcs_by_kc_times_error_and_saturates():
    error = math.radians(1.0)  # 1° below the reference
    out = fdc_reference_np(L_ZP, KC, LO, HI, error, 0.0, True)
    assert np.allclose(out - L_ZP, np.array([0.42, -0.26, -0.38, -0.097]) * 1e-3)  # mm per deg
    big = fdc_reference_np(L_ZP, KC, LO, HI, math.radians(60.0), 0.0, True)
    assert np.allclose(big, np.where(KC > 0, HI, LO))


def test_pd_laws_drive_towards_the_references():
    assert crank_acceleration(50.0, 62.8, 0.0) == pytest.approx(50 * 62.8)
    assert crank_acceleration(50.0, 62.8, 62.8) == 0.0
    u = fdc_acceleration(4e4, 400.0, L_ZP, L_ZP - 1e-3, np.zeros(4))
    assert np.allclose(u, 4e4 * 1e-3)


def test_kc_in_mm_per_deg_is_packed_as_m_per_rad():
    p = sim.pack_model(
        load_design("mimic"),
        Settings().with_overrides(
            control={"controller": "pitch", "kc_mm_per_deg": (0.42, -0.26, -0.38, -0.097)}
        ),
    )
    assert np.allclose(p.model.fdc[dyn.FDC_KC], KC)
    assert p.model.ints[dyn.F_CLOSED_LOOP] == 1


def test_wrong_kc_length_is_a_design_error():
    with pytest.raises(DesignError, match="one per FDC"):
        sim.pack_model(
            load_design("mimic"), Settings().with_overrides(control={"kc_mm_per_deg": (1.0, 2.0)})
        )


def test_t_end_shorter_than_a_step_is_rejected():
    with pytest.raises(DesignError, match="shorter than one step"):
        settings_from_dict({"sim": {"t_end_s": 0.001, "dt_s": 0.01}})


def test_crank_and_fdc_loops_settle_in_a_flight():
    from aerobat.flight import simulate

    traj = simulate(
        "mimic",
        Settings().with_overrides(
            sim={"t_end_s": 0.2, "pitch_deg": 33}, control={"fdc_ref_mm": {"l3b": 8.5}}
        ),
    )
    rate = np.gradient(traj["crank_angle"][:, 0], traj["t"])
    assert abs(rate[-20:].mean() - 2 * math.pi * 10) < 0.5  # settled to 10 Hz within 0.2 s
    # the FDC reference is the initial length: it stays there
    assert np.allclose(traj["fdc_length"][:, 0, 0], 8.5e-3, atol=1e-9)
