"""Membranes as data (aerobat.planform, Settings.planform): plate properties against closed
forms, the strips' geometry, a tapered plate's strip sum against its analytic force."""

from __future__ import annotations

import math

import numpy as np
import pytest

from aerobat.aero import drag_coefficient, strip_force_np
from aerobat.design import DesignError
from aerobat.design.settings import (
    CALIBRATED_LE_FRACTION,
    LAB_CENTROID_LE_FRACTION,
    LAB_HUMERUS,
    LAB_RADIUS,
    Settings,
    settings_from_dict,
)
from aerobat.planform import (
    Outline,
    chordwise_strips,
    plate_properties,
    spanwise_strips,
)

SPAN_VEC = np.array([0.0, 0.06, 0.08])  # a 0.1 m bone tilted in the segment's y–z plane


def outline(f, le, te) -> Outline:
    return Outline(np.asarray(f, float), np.asarray(le, float), np.asarray(te, float))


def test_rectangle_plate_has_the_thin_plate_inertia_and_centroid():
    s, c, lead = 0.1, 0.2, 0.12
    plate = plate_properties(outline([0, 1], [lead] * 2, [lead - c] * 2), SPAN_VEC)
    assert plate.area == pytest.approx(s * c, rel=1e-14)
    assert np.allclose(plate.centroid, [lead - c / 2, 0.03, 0.04], atol=1e-15)
    # principal axes: chord (x), span (along SPAN_VEC), normal
    e_s = SPAN_VEC / s
    e_n = np.cross([1.0, 0.0, 0.0], e_s)
    i = plate.inertia_per_kg
    assert e_s @ i @ e_s == pytest.approx(c**2 / 12, rel=1e-12)  # about the span axis
    assert i[0, 0] == pytest.approx(s**2 / 12, rel=1e-12)  # about the chord axis
    assert e_n @ i @ e_n == pytest.approx((s**2 + c**2) / 12, rel=1e-12)
    assert abs(e_s @ i @ e_n) < 1e-15


def test_trapezoid_centroid_and_area_match_the_closed_form():
    """LE straight, TE tapering: chord c0 at the root, c1 at the tip."""
    c0, c1, s = 0.2, 0.1, 0.1
    plate = plate_properties(outline([0, 1], [0.05, 0.05], [0.05 - c0, 0.05 - c1]), SPAN_VEC)
    area = s * (c0 + c1) / 2
    f_bar = (c0 + 2 * c1) / (3 * (c0 + c1))  # span centroid of a trapezoid
    # ∫ (LE + TE)/2 c df / ∫ c df with LE fixed
    x_bar = 0.05 - (c0**2 + c0 * c1 + c1**2) / (3 * (c0 + c1))
    assert plate.area == pytest.approx(area, rel=1e-14)
    assert plate.centroid[0] == pytest.approx(x_bar, rel=1e-12)
    assert np.allclose(plate.centroid[1:], f_bar * SPAN_VEC[1:], rtol=1e-12)


def test_polygon_plate_matches_a_fine_grid():
    """The lab's radius polygon: exact quadrature against a dense midpoint grid."""
    o = outline(
        LAB_RADIUS.span_fraction,
        np.array(LAB_RADIUS.leading_edge_mm) * 1e-3,
        np.array(LAB_RADIUS.trailing_edge_mm) * 1e-3,
    )
    plate = plate_properties(o, SPAN_VEC)
    n = 4000
    f = (np.arange(n) + 0.5) / n
    le, te = o.at(f)
    x = te[:, None] + (le - te)[:, None] * (np.arange(n) + 0.5)[None, :] / n
    w = ((le - te) / n)[:, None] * np.ones((1, n)) * (np.linalg.norm(SPAN_VEC) / n)
    pts = np.stack([x, f[:, None] * SPAN_VEC[1] + 0 * x, f[:, None] * SPAN_VEC[2] + 0 * x], -1)
    area = w.sum()
    c = (pts * w[..., None]).sum(axis=(0, 1)) / area
    d = pts - c
    cov = np.einsum("ija,ijb,ij->ab", d, d, w) / area
    inertia = np.trace(cov) * np.eye(3) - cov
    assert plate.area == pytest.approx(area, rel=1e-6)
    assert np.allclose(plate.centroid, c, atol=1e-6)
    assert np.allclose(plate.inertia_per_kg, inertia, atol=1e-6 * np.abs(inertia).max())


def test_lab_planform_centroid_gives_the_rectangle_leading_edge():
    """The shipped rectangle's leading edge puts its area centroid where the lab's polygons
    put theirs: 0.5 + x̄/c̄ of the chord ahead of the bones (x̄ the lab centroid, c̄ the lab
    area over span), with the lab's own span stations (50 mm, 132 mm)."""
    areas, moments = 0.0, 0.0
    for seg, span_mm in ((LAB_HUMERUS, 50.0), (LAB_RADIUS, 132.0)):
        o = outline(seg.span_fraction, seg.leading_edge_mm, seg.trailing_edge_mm)
        plate = plate_properties(o, np.array([0.0, span_mm, 0.0]))
        areas += plate.area
        moments += plate.area * plate.centroid[0]
    x_bar = moments / areas
    c_bar = areas / (50.0 + 132.0)
    assert areas == pytest.approx(23915, abs=1)  # mm², research §2.1 (≈ 23 900)
    assert c_bar == pytest.approx(131.4, abs=0.05)
    assert 0.5 + x_bar / c_bar == pytest.approx(LAB_CENTROID_LE_FRACTION, abs=0.005)


def test_spanwise_strips_take_the_local_chord_and_the_leading_quarter_chord():
    o = outline([0, 1], [0.10, 0.06], [-0.10, -0.02])  # chord 0.2 at the root, 0.08 at the tip
    st = spanwise_strips(o, 0.1, 4)
    assert np.allclose(st.f, [0.125, 0.375, 0.625, 0.875])
    le, te = o.at(st.f)
    assert np.allclose(st.x_le_leads, le - 0.25 * (le - te))
    assert np.allclose(st.x_te_leads, te + 0.25 * (le - te))
    assert st.area.sum() == pytest.approx(0.1 * (0.2 + 0.08) / 2, rel=1e-14)  # linear: exact


def test_chordwise_strips_cover_the_local_span_of_a_tapered_tip():
    """A radius whose membrane tapers to a point at the tip (the lab's shape): strips near the
    leading-edge extreme cover only part of the span, and their areas sum to the membrane's."""
    o = outline([0, 0.6, 1.0], [0.08, 0.12, 0.10], [-0.11, 0.02, 0.10])
    st = chordwise_strips(o, 0.09, 400)
    assert np.all(st.f_tip_leads >= st.f_pivot_leads)
    plate = plate_properties(o, np.array([0.0, 0.09, 0.0]))
    assert st.area.sum() == pytest.approx(plate.area, rel=1e-4)
    # the foremost strip (x near 0.12) is covered only around f = 0.6
    inner, outer = o.span_interval(0.119)
    assert 0.5 < inner < 0.6 < outer < 0.8


def test_tapered_plate_strip_sum_converges_to_the_analytic_rotating_plate_force():
    """A linearly tapered plate spinning about its root in still air (β = −90° everywhere):
    F = ½ ρ C_D(90°) ω² ∫ c(r) r² dr = ½ ρ C_D ω² s³ (c0/3 + (c1 − c0)/4) along −n."""
    s, c0, c1, rho, w = 0.1, 0.2, 0.05, 1.2, 30.0
    o = outline([0, 1], [0.12, 0.04], [0.12 - c0, 0.04 - c1])
    exact = 0.5 * rho * drag_coefficient(math.radians(90)) * w**2 * s**3 * (c0 / 3 + (c1 - c0) / 4)
    errs = []
    for n in (5, 10, 20, 40):
        st = spanwise_strips(o, s, n)
        total = np.zeros(3)
        for f, area in zip(st.f, st.area, strict=True):
            total += strip_force_np([0, 0, -w * f * s], [0, 0, 1], [1, 0, 0], rho, area)
        errs.append(abs(total[2] - exact) / exact)
    slopes = np.diff(np.log(errs)) / np.log(2)
    assert np.all(slopes < -1.9)
    assert errs[-1] < 1e-3


@pytest.mark.parametrize(
    ("planform", "why"),
    [
        (
            {
                "shape": "custom",
                "humerus": {
                    "span_fraction": [0, 1],
                    "leading_edge_mm": [50, 10],
                    "trailing_edge_mm": [-50, 20],
                },
                "radius": LAB_RADIUS.model_dump(),
            },
            "trailing edge",
        ),
        ({"shape": "custom", "radius": LAB_RADIUS.model_dump()}, "needs both"),
        ({"shape": "lab", "humerus": LAB_HUMERUS.model_dump()}, "only with shape = 'custom'"),
        (
            {
                "shape": "custom",
                "humerus": {
                    "span_fraction": [0, 0.5],
                    "leading_edge_mm": [1, 1],
                    "trailing_edge_mm": [0, 0],
                },
                "radius": LAB_RADIUS.model_dump(),
            },
            "from 0 to 1",
        ),
    ],
)
def test_bad_planforms_are_refused_naming_the_key(planform, why):
    with pytest.raises(DesignError, match="planform") as err:
        settings_from_dict({"planform": planform}, where="cfg.toml")
    assert why in str(err.value)


def test_planform_shapes_give_their_outlines():
    rect, _ = Settings().planform.outlines_mm(200.0)
    assert rect.leading_edge_mm[0] == pytest.approx(CALIBRATED_LE_FRACTION * 200.0)
    assert rect.leading_edge_mm[0] - rect.trailing_edge_mm[0] == pytest.approx(200.0)
    lab = Settings().with_overrides(planform={"shape": "lab"}).planform.outlines_mm(200.0)
    assert lab == (LAB_HUMERUS, LAB_RADIUS)
