"""The smooth strip model (``aero.model = "smooth"``, aerobat.aero): the kernel against the
independent numpy reference, its limit as the width shrinks, what it does where the seed's model
switches, and that the seed's model is untouched by it."""

from __future__ import annotations

import math

import numpy as np
import pytest
from tests.reference_model import reference_dynamics
from tests.reference_model import strip_force as reference_strip_force
from tests.test_kernel_vs_reference import TOL, model_dict, states

from aerobat import dynamics as dyn
from aerobat import sim
from aerobat.aero import strip_force_components, strip_force_components_smooth
from aerobat.design import load_design
from aerobat.design.settings import Settings
from aerobat.integrate import evaluate_terms

WIDTH = 0.05  # m/s: wide enough that the random states' slow strips sit inside the switches


@pytest.fixture(
    scope="module",
    params=[("mimic", {"shape": "lab"}), ("ks7", {"mass_placement": "membrane"})],
    ids=["mimic-lab-planform", "ks7-rectangle"],
)
def smooth_packed(request):
    name, planform = request.param
    p = sim.pack_model(
        load_design(name),
        Settings().with_overrides(
            aero={"n_span": 4, "n_chord": 3, "model": "smooth", "smooth_width_m_s": WIDTH},
            planform=planform,
        ),
    )
    p.model.s[dyn.S_K_S] = 0.02
    p.model.s[dyn.S_K_E] = 0.01
    p.model.vec[dyn.V_V_INF] = [-2.0, 0.3, -0.5]
    return p


def test_smooth_kernel_matches_reference_at_random_states(smooth_packed):
    p = smooth_packed
    assert p.model.s[dyn.S_AERO_SMOOTH_W] == WIDTH
    model = {**model_dict(p), "aero_model": "smooth", "smooth_width_m_s": WIDTH}
    for y, r, q1 in states(p, 4, seed=23):
        # slow the wings so that some strips sit within the switches' width
        y[dyn.Y_V : dyn.Y_V + 4] *= 0.05
        terms = evaluate_terms(p.model, y, r, q1)
        assert terms.status in (dyn.STATUS_OK, dyn.STATUS_ROD)
        ks = terms.ks_pts
        ref = reference_dynamics(
            model,
            {
                "x_B": y[0:3],
                "R_WB": r,
                "theta": y[3:7],
                "v": y[7:17],
                "p_rod_ks_B": ks[:, :, 0],
                "v_rod_ks_B": ks[:, :, 1],
            },
        )
        for name, got in (("Q_aero", terms.q_aero), ("aero_force_W", terms.aero_force_W)):
            want = np.asarray(ref[name])
            scale = max(np.abs(want).max(), 1e-12)
            assert np.abs(got - want).max() <= TOL * scale, name


def test_the_width_is_packed_only_for_the_smooth_model():
    d = load_design("mimic")
    assert sim.pack_model(d, Settings()).model.s[dyn.S_AERO_SMOOTH_W] == 0.0
    smooth = Settings().with_overrides(aero={"model": "smooth", "smooth_width_m_s": 0.02})
    assert sim.pack_model(d, smooth).model.s[dyn.S_AERO_SMOOTH_W] == 0.02


def _components(vn, vt, w=None):
    if w is None:
        return np.array(strip_force_components(vn, vt, 1.0))
    return np.array(strip_force_components_smooth(vn, vt, 1.0, w))


def test_smooth_force_tends_to_the_seeds_as_the_width_shrinks():
    """Away from the switches the difference is O(w²/v²): quartered when w is halved."""
    rng = np.random.default_rng(3)
    for vn, vt in rng.normal(scale=2.0, size=(20, 2)):
        if min(abs(vn), abs(vt)) < 0.3:
            continue
        seed = _components(vn, vt)
        errors = [np.abs(_components(vn, vt, w) - seed).max() for w in (0.02, 0.01)]
        assert errors[1] <= 0.3 * errors[0] + 1e-15
        assert errors[1] <= 1e-3 * np.abs(seed).max()


def test_smooth_force_is_continuous_where_the_seeds_switches():
    """Across v_t = 0 (the seed's lift flips: C_L(90°) = 0.101) and v_n = 0 (C_L(0) = 0.027)
    the seed's force jumps and the smooth one does not; at v_t = 0 it has no lift (pure
    drag along the normal) and at v_n = 0 none along the normal."""
    eps = 1e-9
    for vn, vt, along in ((1.5, 0.0, "t"), (0.0, 1.5, "n")):
        d = np.array([0.0, eps]) if along == "t" else np.array([eps, 0.0])
        x = np.array([vn, vt])
        seed_jump = np.abs(_components(*(x + d)) - _components(*(x - d))).max()
        smooth_jump = np.abs(_components(*(x + d), WIDTH) - _components(*(x - d), WIDTH)).max()
        assert seed_jump > 1e-2  # a real switch of the seed's model
        assert smooth_jump < 1e-6
    a, _ = _components(1.5, 0.0, WIDTH)  # normal flow: no force along the plate
    assert a == pytest.approx(0.0, abs=1e-15)
    _, b = _components(0.0, 1.5, WIDTH)  # flow along the plate: no force across it
    assert b == pytest.approx(0.0, abs=1e-15)


def test_smooth_force_has_the_flat_plates_symmetries():
    """The same force whichever face is the normal (v_n → −v_n, n → −n) and whichever edge
    leads (v_t → −v_t, t → −t): a t + b n unchanged."""
    rng = np.random.default_rng(5)
    for vn, vt in rng.normal(scale=1.0, size=(10, 2)):
        a, b = _components(vn, vt, WIDTH)
        a_n, b_n = _components(-vn, vt, WIDTH)
        a_t, b_t = _components(vn, -vt, WIDTH)
        assert (a_n, -b_n) == pytest.approx((a, b), rel=1e-13, abs=1e-15)
        assert (-a_t, b_t) == pytest.approx((a, b), rel=1e-13, abs=1e-15)


def test_the_kernels_strip_force_equals_the_references_for_both_models():
    """One strip, the closed forms (piecewise polynomials in tan(β/2)) against atan2, sin and
    cos of the reference, at random relative velocities, the smooth model included."""
    rng = np.random.default_rng(8)
    n, t = np.array([0.0, 0.0, 1.0]), np.array([1.0, 0.0, 0.0])
    for v in rng.normal(scale=0.5, size=(30, 2)):
        v_w = v[1] * t + v[0] * n
        for width in (None, 0.01, 0.2):
            want = reference_strip_force(v_w, n, t, 1.0, 2.0, width)
            a, b = _components(v[0], v[1], width)
            got = a * t + b * n
            assert np.abs(got - want).max() <= 1e-12 * max(np.abs(want).max(), 1e-12)


def test_the_smooth_model_flies_the_seeds_flight_closely():
    """A 0.2-s flight of the seed's gait: the smooth model's pitch and velocity follow the
    seed's to a small fraction of their excursions (docs/stability.md states the 4-s figures)."""
    from aerobat.flight import simulate_batch

    base = Settings().with_overrides(
        sim={"t_end_s": 0.2, "pitch_deg": 33.0},
        control={"fdc_ref_mm": {"l3b": 7.8, "l3c": 10.5, "l8b": 6.2, "l10b": 7.2}},
    )
    seed, smooth = simulate_batch(
        "mimic", [base, base.with_overrides(aero={"model": "smooth"})], workers=2
    )
    assert seed.ok and smooth.ok
    d_pitch = np.degrees(np.abs(seed["pitch"] - smooth["pitch"])).max()
    d_v = np.abs(seed["v_W"] - smooth["v_W"]).max()
    assert d_pitch < 0.2 and d_v < 0.02, (d_pitch, d_v)
    assert math.isfinite(d_pitch)
