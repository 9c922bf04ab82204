"""The packed Model's named setters (aerobat.sim.with_*): set then read back gives the value,
nothing else in the Model changes, the Model set from is not touched; the state accessors
name the blocks of y."""

from __future__ import annotations

import numpy as np
import pytest

from aerobat import dynamics as dyn
from aerobat import sim as S
from aerobat.design import load_design
from aerobat.design.settings import Settings


@pytest.fixture(scope="module")
def packed() -> S.Packed:
    return S.pack_model(load_design("mimic"), Settings())


def snapshot(model: dyn.Model) -> dict:
    """Every array of the Model, copied (the KS's arrays included)."""
    out = {}
    for name, value in model._asdict().items():
        if name == "ks":
            for k, v in value._asdict().items():
                out[f"ks.{k}"] = np.array(v, copy=True)
        else:
            out[name] = value.copy()
    return out


def changed(a: dict, b: dict) -> dict[str, np.ndarray]:
    """Where two snapshots differ: {array name: mask of the changed entries}."""
    return {k: a[k] != b[k] for k in a if not np.array_equal(a[k], b[k])}


def rows_changed(mask: np.ndarray) -> set[int]:
    return set(np.flatnonzero(mask.any(axis=tuple(range(1, mask.ndim)))).tolist())


def test_with_fdc_ref_round_trips_and_changes_only_its_rows(packed):
    m0, before = packed.model, snapshot(packed.model)
    n_f = m0.fdc.shape[1]
    left, right = np.linspace(0.007, 0.008, n_f), np.linspace(0.009, 0.010, n_f)
    m = S.with_fdc_ref(m0, left, right)
    got_l, got_r = S.fdc_ref(m)
    assert np.array_equal(got_l, left) and np.array_equal(got_r, right)
    diff = changed(before, snapshot(m))
    assert set(diff) == {"fdc"} and rows_changed(diff["fdc"]) <= {dyn.FDC_ZP, dyn.FDC_ZP_R}
    both = S.with_fdc_ref(m0, left)  # both wings alike
    assert all(np.array_equal(x, left) for x in S.fdc_ref(both))
    assert not changed(before, snapshot(m0))  # the Model set from is untouched
    with pytest.raises(ValueError, match=f"l_ref_left needs {n_f} values"):
        S.with_fdc_ref(m0, left[:-1])


def test_with_wind_round_trips_and_changes_only_the_wind(packed):
    m0, before = packed.model, snapshot(packed.model)
    wind = np.array([-2.5, 0.3, 0.1])
    m = S.with_wind(m0, wind)
    assert np.array_equal(S.wind_W(m), wind)
    diff = changed(before, snapshot(m))
    assert set(diff) == {"vec"} and rows_changed(diff["vec"]) == {dyn.V_V_INF}
    assert not changed(before, snapshot(m0))
    with pytest.raises(ValueError, match="wind_W needs 3 values"):
        S.with_wind(m0, [1.0, 2.0])


def test_with_pitch_gain_round_trips_and_changes_only_k_c(packed):
    m0, before = packed.model, snapshot(packed.model)
    kc = np.array([0.42, -0.26, -0.38, -0.097]) * S.MM_PER_DEG_TO_SI
    m = S.with_pitch_gain(m0, kc)
    assert np.array_equal(S.pitch_gain(m), kc)
    diff = changed(before, snapshot(m))
    assert set(diff) == {"fdc"} and rows_changed(diff["fdc"]) == {dyn.FDC_KC}
    assert not changed(before, snapshot(m0))


def test_with_attitude_gain_round_trips_in_the_gain_files_layout(packed):
    m0, before = packed.model, snapshot(packed.model)
    n_f = m0.fdc.shape[1]
    k = np.random.default_rng(0).normal(size=(2 * n_f, dyn.N_ATT)) * 1e-2
    m = S.with_attitude_gain(m0, k)
    assert np.array_equal(S.attitude_gain(m), k)
    diff = changed(before, snapshot(m))
    assert set(diff) == {"fdc"}
    assert rows_changed(diff["fdc"]) <= set(range(dyn.FDC_K, dyn.N_FDC_ROWS))
    # the layout pack_model writes from the settings' gain in mm/deg
    gain_mm = np.arange(2 * n_f * dyn.N_ATT, dtype=float).reshape(2 * n_f, dyn.N_ATT)
    si = S.with_attitude_gain(m0, gain_mm * S.MM_PER_DEG_TO_SI).fdc[dyn.FDC_K :]
    assert np.array_equal(si, S.attitude_gain_si(gain_mm, packed.fdc_names))
    assert not changed(before, snapshot(m0))
    with pytest.raises(ValueError, match="gain_si needs 8 rows"):
        S.with_attitude_gain(m0, k[:4])


def test_with_controller_round_trips_and_changes_only_the_law(packed):
    m0, before = packed.model, snapshot(packed.model)
    for name in S.CONTROLLERS:
        m = S.with_controller(m0, name)
        assert S.controller_of(m) == name
        diff = changed(before, snapshot(m))
        assert set(diff) <= {"ints"} and rows_changed(diff.get("ints", np.zeros(1, bool))) <= {
            dyn.F_CLOSED_LOOP
        }
    assert not changed(before, snapshot(m0))
    with pytest.raises(ValueError, match="controller 'pid'"):
        S.with_controller(m0, "pid")


def test_the_setters_keep_the_arrays_types_so_nothing_compiles_again(packed):
    m = S.with_controller(S.with_wind(S.with_fdc_ref(packed.model, S.fdc_ref(packed.model)[0]),
                                      [0.0, 0.0, 0.0]), "open")  # fmt: skip
    for a, b in zip(m, packed.model, strict=True):
        if isinstance(a, np.ndarray):
            assert a.dtype == b.dtype and a.shape == b.shape and a.flags.c_contiguous


def test_the_state_accessors_name_the_blocks_of_y(packed):
    n_f = len(packed.fdc_names)
    y = np.arange(dyn.n_state(n_f), dtype=float)
    assert S.position_W(y).tolist() == [0.0, 1.0, 2.0]
    assert S.joint_angles(y).tolist() == [3.0, 4.0, 5.0, 6.0]
    assert S.velocity_W(y).tolist() == [11.0, 12.0, 13.0]  # v = [θ̇ (4), ẋ_B, ω_B] from 7
    assert S.omega_B(y).tolist() == [14.0, 15.0, 16.0]
    assert S.crank_angle(y) == 17.0
    lengths = S.fdc_lengths(y, n_f)
    assert lengths.shape == (2, n_f) and lengths[0, 0] == 21.0 and lengths[1, 0] == 21.0 + n_f
    # pack_model's initial yaw rate is ω_B's z entry
    kick = S.pack_model(
        load_design("mimic"), Settings().with_overrides(sim={"yaw_rate_rad_s": 1.5})
    )
    assert S.omega_B(kick.y0).tolist() == [0.0, 0.0, 1.5]


def test_an_initial_velocity_is_the_body_velocity_of_y0_and_rest_is_the_default(packed):
    """sim.velocity_m_s starts a flight in flight (ẋ_B, W); the default starts it from rest."""
    assert S.velocity_W(packed.y0).tolist() == [0.0, 0.0, 0.0]
    moving = S.pack_model(
        load_design("mimic"), Settings().with_overrides(sim={"velocity_m_s": (1.5, 0.0, -0.5)})
    )
    assert S.velocity_W(moving.y0).tolist() == [1.5, 0.0, -0.5]
    rest = dict(enumerate(packed.y0.tolist()))
    assert {i: v for i, v in enumerate(moving.y0.tolist()) if rest[i] != v}.keys() == {
        dyn.Y_XDOT,
        dyn.Y_XDOT + 2,
    }
