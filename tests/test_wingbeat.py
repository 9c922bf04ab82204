"""aerobat.wingbeat: the section's round trip (kernel state to section state and back, but for
the cyclic coordinates), the mirror symmetry of the full map, and the symmetric map as the full
map's longitudinal part."""

from __future__ import annotations

import math

import numpy as np
import pytest
from tests.gaits import cheap_settings

from aerobat import dynamics as dyn
from aerobat.design import load_design
from aerobat.so3 import rotation_zyx
from aerobat.wingbeat import WingbeatMap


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
