"""aerobat.stability: the wingbeat map's section round trip and mirror symmetry, the LQR and
the pitch-only projection on linear maps with known answers, the periodic orbit and its
multipliers on the robot, the synthesis's prediction against the kernel's closed loop, and a
perturbed flight against the multipliers."""

from __future__ import annotations

import math

import numpy as np
import pytest

from aerobat import dynamics as dyn
from aerobat.design import load_design
from aerobat.design.settings import Settings
from aerobat.stability import (
    Lifted,
    WingbeatMap,
    lqr,
    perturbation_check,
    project_pitch_gain,
    rotation_zyx,
    stability,
    synthesize_kc,
)

SEED_GAIT = {"l3b": 7.8, "l3c": 10.5, "l8b": 6.2, "l10b": 7.2}
# few strips: the same model, a cheaper kernel (the tests check properties, not the figures)
CHEAP = {"n_span": 4, "n_chord": 3}


def seed_gait_settings() -> Settings:
    """The seed's gait from θ_y = 33° on the shipped strips, smooth model: its open-loop orbit
    is the saddle at θ_y ≈ 7° (docs/stability.md). With :data:`CHEAP` strips the same gait dives
    to an orbit at θ_y ≈ 80–85°, next to the ZYX pitch's ±90° singularity, where the section's
    pitch passes 90° within the wingbeat: no test of agreement means anything there, and
    finding it takes a 140-wingbeat search that costs what the shipped strips save."""
    return Settings().with_overrides(
        aero={"model": "smooth"}, control={"fdc_ref_mm": SEED_GAIT}, sim={"pitch_deg": 33.0}
    )


def cheap_settings(**over) -> Settings:
    s = Settings().with_overrides(
        aero={**CHEAP, "model": "smooth"},
        control={"fdc_ref_mm": SEED_GAIT},
        sim={"pitch_deg": 33.0},
    )
    return s.with_overrides(**over) if over else s


# -- the section ------------------------------------------------------------------------------


@pytest.mark.parametrize("symmetric", [True, False], ids=["symmetric", "full"])
@pytest.mark.parametrize("wind", [(-2.0, 0.0, 0.0), (0.0, 0.0, 0.0)], ids=["wind", "still"])
def test_section_state_round_trips(symmetric, wind):
    wmap = WingbeatMap(load_design("mimic"), cheap_settings(aero={"wind_m_s": wind}), symmetric)
    assert wmap.heading_cyclic == (wind == (0.0, 0.0, 0.0))
    rng = np.random.default_rng(2)
    x = wmap.to_section(*wmap.from_section(np.zeros(wmap.n)))
    for _ in range(5):
        x = rng.normal(size=wmap.n) * wmap.scale * 0.3
        if symmetric:
            x[0] = rng.uniform(-1.2, 1.2)  # pitch within ±90°
        y, r = wmap.from_section(x)
        assert np.allclose(r @ r.T, np.eye(3), atol=1e-14)
        assert np.allclose(wmap.to_section(y, r), x, rtol=0, atol=1e-12)
        assert y[dyn.Y_CRANK] == wmap.crank_ref and np.all(y[dyn.Y_X : dyn.Y_X + 3] == 0.0)


def test_a_kernel_state_round_trips_through_the_section_but_for_the_cyclic_coordinates():
    """From a state of a flight: back to the same state but for x_B (dropped) and, without a
    horizontal wind, the heading (dropped, the velocity turned with it)."""
    wmap = WingbeatMap(load_design("mimic"), cheap_settings(aero={"wind_m_s": (0.0, 0.0, 0.0)}))
    p = wmap.packed
    y, r, _, _ = wmap.flow(p.y0, p.r0, p.q1_0, 1)
    yaw = 0.4
    r = rotation_zyx(yaw, 0.0, 0.0) @ r
    y = y.copy()
    c, s = math.cos(yaw), math.sin(yaw)
    vx, vy = y[dyn.Y_V + 4 : dyn.Y_V + 6]
    y[dyn.Y_V + 4 : dyn.Y_V + 6] = [c * vx - s * vy, s * vx + c * vy]
    wmap.crank_ref = float(y[dyn.Y_CRANK])
    y2, r2 = wmap.from_section(wmap.to_section(y, r))
    assert np.allclose(rotation_zyx(yaw, 0.0, 0.0) @ r2, r, atol=1e-12)
    y2[dyn.Y_V + 4 : dyn.Y_V + 6] = [
        c * y2[dyn.Y_V + 4] - s * y2[dyn.Y_V + 5],
        s * y2[dyn.Y_V + 4] + c * y2[dyn.Y_V + 5],
    ]
    keep = np.ones(len(y), bool)
    keep[dyn.Y_X : dyn.Y_X + 3] = False
    assert np.allclose(y2[keep], y[keep], rtol=0, atol=1e-12)


def test_symmetry_bases_split_the_full_state_into_longitudinal_and_lateral_motions():
    d = load_design("mimic")
    full = WingbeatMap(d, cheap_settings())
    sym = WingbeatMap(d, cheap_settings(), symmetric=True)
    e, n_anti, names = full.symmetry_bases()
    assert e.shape == (34, 17) and n_anti.shape == (34, 17) and len(names) == 17
    assert np.allclose(n_anti.T @ n_anti, np.eye(17), atol=1e-15)  # orthonormal
    assert np.allclose(n_anti.T @ e, 0.0)  # lateral ⟂ longitudinal
    # a symmetric map's state is a full state with both wings alike, and back
    x_s = np.arange(1.0, 18.0) * sym.scale * 0.01
    y_s, r_s = sym.from_section(x_s)
    y_f, r_f = full.from_section(e @ x_s)
    assert np.array_equal(y_s, y_f) and np.allclose(r_s, r_f, atol=1e-15)
    assert full.longitudinal_share(e[:, :1])[0] == pytest.approx(1.0)
    assert full.longitudinal_share(n_anti[:, :1])[0] == pytest.approx(0.0)


def test_the_full_map_of_a_symmetric_state_is_the_symmetric_maps():
    """One wingbeat of both maps from one symmetric state: the same state (the mirror fast
    path keeps the full flight exactly symmetric)."""
    d = load_design("mimic")
    sym = WingbeatMap(d, cheap_settings(), symmetric=True, workers=1)
    x_s = sym.settle(2)
    full = WingbeatMap(d, cheap_settings(), workers=1)
    full.adopt(sym)
    e, _, _ = full.symmetry_bases()
    assert np.allclose(full(e @ x_s)[0], e @ sym(x_s)[0], rtol=0, atol=1e-13)


# -- the LQR and the pitch-only projection on linear maps -------------------------------------


def test_lqr_equals_the_closed_form_scalar_riccati_gain():
    """x⁺ = a x + b u, cost q x² + r u²: P solves P = q + a² P − (a b P)² / (r + b² P), a
    quadratic in P, and K = a b P / (r + b² P)."""
    a, b, q, r = 1.2, 0.5, 2.0, 0.3
    # b² P² + (r − a² r − q b²) P − q r = 0
    c1, c0 = r - a * a * r - q * b * b, -q * r
    p = (-c1 + math.sqrt(c1 * c1 - 4 * b * b * c0)) / (2 * b * b)
    k_want = a * b * p / (r + b * b * p)
    k, p_got = lqr(np.array([[a]]), np.array([[b]]), np.array([[q]]), np.array([[r]]))
    assert p_got[0, 0] == pytest.approx(p, rel=1e-12)
    assert k[0, 0] == pytest.approx(k_want, rel=1e-12)
    assert abs(a - b * k[0, 0]) < 1  # it stabilises


def test_pitch_only_projection_recovers_the_lqr_gain_where_that_is_pitch_only():
    """With the other states uncoupled from pitch and the inputs (A block-diagonal, B acting
    on pitch alone) the LQR gain feeds back pitch only, and the pitch-only gain of least
    cost is that gain: the projection finds it, from a poor start."""
    a = np.array([[1.05, 0.0, 0.0], [0.0, 0.6, 0.2], [0.0, -0.1, 0.5]])
    b = np.array([[0.4, -0.2], [0.0, 0.0], [0.0, 0.0]])
    q = np.diag([1.0, 1e-2, 1e-2])
    r_fdc = 0.3
    k_full, _ = lqr(a, b, q, r_fdc * np.eye(2))
    assert np.allclose(k_full[:, 1:], 0.0, atol=1e-12)
    lifted = Lifted(a[None], b[None], np.zeros((1, 3)), ["pitch", "u", "w"], ["1", "2"])
    k, m_cl = project_pitch_gain(lifted, q, r_fdc, 0, np.array([0.5, 0.5]), bound=10.0)
    assert np.allclose(k, k_full[:, 0], atol=1e-5)
    assert np.allclose(m_cl, a - b @ k_full, atol=1e-5)


def test_lifted_closed_loop_of_one_piece_is_the_per_wingbeat_closed_loop():
    rng = np.random.default_rng(4)
    a = rng.normal(size=(3, 4, 4)) * 0.5
    b = rng.normal(size=(3, 4, 2))
    lifted = Lifted(a, b, np.zeros((3, 4)), list("abcd"), ["u", "v"])
    gain = rng.normal(size=(2, 4))
    want = np.eye(4)
    for ai, bi in zip(a, b, strict=True):
        want = (ai - bi @ gain) @ want
    assert np.allclose(lifted.closed_loop(gain), want)
    a_h, b_h = lifted.held()
    assert np.allclose(a_h, a[2] @ a[1] @ a[0])
    assert np.allclose(b_h, a[2] @ a[1] @ b[0] + a[2] @ b[1] + b[2])


# -- the robot --------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def seed_gait_orbit():
    """The seed's gait, open loop, full map (longitudinal and lateral), smooth model."""
    settings = seed_gait_settings()
    return settings, stability("mimic", settings, workers=2)


@pytest.mark.slow
def test_the_orbit_converges_and_its_modes_are_sorted_by_symmetry(seed_gait_orbit):
    _, res = seed_gait_orbit
    assert res.converged and res.orbit_residual <= 1e-8
    assert res.model.startswith("smooth") and res.map == "full"
    assert len(res.values) == 34
    assert res.kinds.count("longitudinal") == 17 and res.kinds.count("lateral") == 17
    j = res.to_json()
    assert j["max_abs"] == max(j["max_abs_longitudinal"], j["max_abs_lateral"])
    assert j["converged"] and "levenberg-marquardt" in j["method"]
    # the crank speed loop: θ̈ = K_d1 (ω_ref − θ̇) multiplies a crank-rate error by e^{−K_d1 T}
    assert np.min(np.abs(res.values - math.exp(-50.0 * 0.1))) < 1e-6


@pytest.mark.slow
def test_a_perturbed_flight_grows_or_decays_as_the_dominant_multiplier_says(seed_gait_orbit):
    settings, res = seed_gait_orbit
    for state, kind in (("pitch", "longitudinal"), ("roll", "lateral")):
        chk = perturbation_check("mimic", settings, res, state=state, delta=math.radians(2.0))
        assert chk["mode_kind"] == kind
        assert abs(chk["ratio"] - 1.0) <= 0.1, chk


@pytest.mark.slow
def test_synthesis_predicts_the_kernels_closed_loop_within_0_02():
    settings = seed_gait_settings()
    syn = synthesize_kc("mimic", settings, workers=2)
    chk = syn.closed_loop_check
    assert chk["converged"] and chk["orbit_residual"] <= 1e-8
    assert abs(syn.closed_loop_max_abs - chk["max_abs_longitudinal"]) <= 0.02
    limit = syn.kc_limit_mm_per_deg
    assert all(abs(v) <= limit[n] + 1e-9 for n, v in syn.kc_mm_per_deg.items())
    assert chk["saturation"]["fraction"] == 0.0
    assert syn.model.startswith("smooth") and syn.map == "longitudinal"
    # the closed loop's perturbed flight decays as its dominant multiplier says
    closed = settings.with_overrides(
        control={
            "controller": "pitch",
            "kc_mm_per_deg": tuple(syn.kc_mm_per_deg.values()),
            "pitch_ref_deg": syn.pitch_ref_deg,
        }
    )
    st = stability("mimic", closed, symmetric=True, workers=2)
    assert st.converged and abs(st.max_abs - chk["max_abs_longitudinal"]) <= 1e-6
    flight = perturbation_check("mimic", closed, st, state="pitch", delta=math.radians(2.0))
    assert flight["abs"] < 1.0 and abs(flight["ratio"] - 1.0) <= 0.1, flight
