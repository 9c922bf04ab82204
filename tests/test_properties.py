"""Properties on drawn inputs (hypothesis): the SO(3) maps the integrator moves R_WB with, the
KS closing anywhere inside a design's FDC bounds, and the packing of settings into the kernel's
arrays.

Hypothesis searches the corners that fixed samples miss: rotation vectors at the Rodrigues
series switch (|ξ|² = 1e-12) and near π, FDC combinations at their bounds, cranks anywhere in
the turn. The runs are derandomised (the same examples every run, no example database), so a
failure in CI is the same failure on a laptop.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from aerobat import dynamics as dyn
from aerobat import sim as S
from aerobat.design import load_design
from aerobat.design.settings import Settings
from aerobat.linkage import build
from aerobat.so3 import dexpinv_body, expm_so3

#: every property here: reproducible examples, no .hypothesis/ folder, no per-example deadline
#: (the first call of a compiled function may compile it)
PROPERTY = settings(
    max_examples=60,
    derandomize=True,
    database=None,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow],
)
ROUNDING = 1e-14  # a few ulps of numbers of order one
RESIDUAL_TOL_M = 1e-9  # the loop closure the KS solve promises (tests/test_linkage.py)


def rotation_vectors(max_angle: float = 10.0):
    """ξ (3,): a direction times an angle, the angle drawn on a log scale down to 1e-9 rad (the
    series branch of expm) and linearly up to max_angle (several turns)."""
    direction = st.tuples(*[st.floats(-1.0, 1.0)] * 3).filter(lambda v: 0.1 < math.hypot(*v) <= 1.0)
    # |ξ| = 1e-6 is where expm switches to its series (|ξ|² < 1e-12); π where log turns over
    edges = [1e-6, 1e-6 * (1 + 1e-9), 1e-6 * (1 - 1e-9), math.pi - 1e-9, math.pi]
    angle = st.one_of(
        st.floats(-9.0, math.log10(min(1.0, max_angle))).map(lambda e: 10.0**e),
        st.floats(0.0, max_angle),
        st.sampled_from([a for a in edges if a <= max_angle]),
    )
    return st.tuples(direction, angle).map(lambda da: np.array(da[0]) / math.hypot(*da[0]) * da[1])


@PROPERTY
@given(xi=rotation_vectors())
def test_expm_is_a_rotation_that_fixes_its_axis_and_inverts_by_negation(xi):
    r = expm_so3(xi)
    np.testing.assert_allclose(r.T @ r, np.eye(3), rtol=0, atol=ROUNDING)
    assert np.linalg.det(r) == pytest.approx(1.0, abs=ROUNDING)
    np.testing.assert_allclose(r @ xi, xi, rtol=0, atol=ROUNDING * max(1.0, np.linalg.norm(xi)))
    np.testing.assert_allclose(r @ expm_so3(-xi), np.eye(3), rtol=0, atol=ROUNDING)


@PROPERTY
@given(xi=rotation_vectors())
def test_expm_is_scipys_rotation_of_the_vector(xi):
    """An independent implementation (scipy's quaternion route) of the same exponential."""
    np.testing.assert_allclose(
        expm_so3(xi), Rotation.from_rotvec(xi).as_matrix(), rtol=0, atol=ROUNDING
    )


@PROPERTY
@given(xi=rotation_vectors(max_angle=math.pi - 1e-6))
def test_exp_log_round_trip_returns_the_rotation_vector(xi):
    """log(exp(ξ)) = ξ for |ξ| < π (scipy's log of the kernel's exp); the error grows as
    1/sin|ξ| near π, where the axis is ill-conditioned."""
    back = Rotation.from_matrix(expm_so3(xi)).as_rotvec()
    angle = np.linalg.norm(xi)
    tol = 1e-13 / max(math.sin(angle), 1e-6) if angle > 1.0 else 1e-13
    np.testing.assert_allclose(back, xi, rtol=0, atol=tol)


def _dexpinv_exact(xi: np.ndarray, omega: np.ndarray) -> np.ndarray:
    """ξ̇ for R = R0 exp([ξ]×) with Ṙ = R [ω]×: the inverse right Jacobian, exactly,
    ω + ½ ξ × ω + (1/θ² − (1 + cos θ) / (2 θ sin θ)) ξ × (ξ × ω)."""
    theta = np.linalg.norm(xi)
    c = 1.0 / theta**2 - (1.0 + math.cos(theta)) / (2.0 * theta * math.sin(theta))
    return omega + 0.5 * np.cross(xi, omega) + c * np.cross(xi, np.cross(xi, omega))


@PROPERTY
@given(
    xi=rotation_vectors(max_angle=0.5).filter(lambda x: np.linalg.norm(x) > 1e-3),
    omega=st.tuples(*[st.floats(-50.0, 50.0)] * 3).map(np.array),
)
def test_dexpinv_is_the_exact_inverse_jacobian_to_fourth_order(xi, omega):
    """The kernel's third-order dexp⁻¹ (enough for RKMK4) errs by the series' next term: its
    ξ × (ξ × ω) coefficient is 1/12, the exact one 1/12 + θ²/720 + θ⁴/30240 + …, so the error
    is at most about θ⁴ |ω| / 720 and no more."""
    theta = np.linalg.norm(xi)
    error = np.linalg.norm(dexpinv_body(xi, omega) - _dexpinv_exact(xi, omega))
    tail = theta**4 / 720.0 * (1.0 + theta**2 / 40.0)  # θ⁴/720 + θ⁶/30240 bounds the rest here
    assert error <= tail * np.linalg.norm(omega) + 1e-12


# ---------------------------------------------------------------------------------------------
# The KS closes anywhere inside the bounds


@pytest.fixture(scope="module", params=["mimic", "ks7"])
def linkage(request):
    return build(load_design(request.param), "rigid")


@settings(PROPERTY, max_examples=60)
@given(data=st.data())
def test_the_loops_close_at_any_crank_and_fdcs_inside_the_bounds(linkage, data):
    """Any crank angle and any FDC lengths within the design's [min, max]: the linkage
    assembles on its branch, closes its loops to the solver's promise and holds the FDCs at
    the requested lengths."""
    crank = data.draw(st.floats(0.0, 2 * math.pi, exclude_max=True), label="crank_rad")
    fdc_mm = {
        name: data.draw(st.floats(f.min_mm, f.max_mm), label=name)
        for name, f in linkage.design.fdcs.items()
    }
    fdc = linkage.fdc_vector(fdc_mm)
    q = linkage.assemble(crank, fdc)
    assert linkage.residual(q) <= RESIDUAL_TOL_M
    # q1 = [link angles (n), FDC lengths (m)]: the FDCs are where they were asked to be
    n_links = len(linkage.index.links)
    np.testing.assert_allclose(q[n_links:], fdc, rtol=0, atol=1e-12)
    crank_now = q[linkage.packed.crank_link[0]]
    assert math.remainder(crank_now - crank, 2 * math.pi) == pytest.approx(0.0, abs=1e-12)


# ---------------------------------------------------------------------------------------------
# Packing: the kernel's arrays hold the settings' numbers, in SI


@settings(PROPERTY, max_examples=25)
@given(
    body_kg=st.floats(0.005, 0.05),
    humerus_kg=st.floats(1e-4, 0.01),
    radius_kg=st.floats(1e-4, 0.01),
    inertia=st.tuples(*[st.floats(1e-7, 1e-4)] * 3),
    g=st.floats(0.1, 20.0),
    wind=st.tuples(*[st.floats(-5.0, 5.0)] * 3),
    flap_hz=st.floats(0.0, 30.0),
    pitch_ref_deg=st.floats(-89.0, 89.0),
    kc=st.tuples(*[st.floats(-2.0, 2.0)] * 4),
    pitch_deg=st.floats(-89.0, 89.0),
    gravity=st.booleans(),
)
def test_packing_puts_the_settings_numbers_into_the_kernels_arrays(
    body_kg,
    humerus_kg,
    radius_kg,
    inertia,
    g,
    wind,
    flap_hz,
    pitch_ref_deg,
    kc,
    pitch_deg,
    gravity,
):
    settings_ = Settings().with_overrides(
        physical={
            "body_mass_kg": body_kg,
            "humerus_mass_kg": humerus_kg,
            "radius_mass_kg": radius_kg,
            "body_inertia_kgm2": inertia,
            "g_m_s2": g,
        },
        aero={"wind_m_s": wind},
        control={"flap_hz": flap_hz, "pitch_ref_deg": pitch_ref_deg, "kc_mm_per_deg": kc},
        sim={"pitch_deg": pitch_deg, "gravity": gravity},
    )
    packed = S.pack_model(load_design("mimic"), settings_)
    m = packed.model
    assert (m.s[dyn.S_M_BODY], m.s[dyn.S_M_HUM], m.s[dyn.S_M_RAD]) == (
        body_kg,
        humerus_kg,
        radius_kg,
    )
    assert m.s[dyn.S_G] == g and m.ints[dyn.F_GRAVITY] == int(gravity)
    np.testing.assert_array_equal(m.inertia[dyn.I_BODY], np.diag(inertia))
    np.testing.assert_array_equal(m.vec[dyn.V_V_INF], wind)
    assert m.s[dyn.S_OMEGA_REF] == pytest.approx(2 * math.pi * flap_hz, rel=1e-15)
    assert m.s[dyn.S_PITCH_REF] == pytest.approx(math.radians(pitch_ref_deg), rel=1e-15)
    # K_c in m/rad back to mm/deg
    np.testing.assert_allclose(m.fdc[dyn.FDC_KC] * 1e3 * math.pi / 180.0, kc, rtol=1e-14, atol=0)
    # FDC bounds in m back to the design's mm; the references at nominal
    design = load_design("mimic")
    for k, f in enumerate(design.fdcs.values()):
        assert m.fdc[dyn.FDC_MIN, k] * 1e3 == pytest.approx(f.min_mm, rel=1e-15)
        assert m.fdc[dyn.FDC_MAX, k] * 1e3 == pytest.approx(f.max_mm, rel=1e-15)
        assert m.fdc[dyn.FDC_ZP, k] * 1e3 == pytest.approx(f.nominal_mm, rel=1e-15)
    # the initial attitude is the settings' pitch, θ_y = asin(−R_WB[2, 0])
    assert math.degrees(math.asin(-packed.r0[2, 0])) == pytest.approx(pitch_deg, abs=1e-12)
