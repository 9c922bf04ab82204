"""The strips' packing for the one strip loop of ``dynamics.aero_forces``: both wings' strips
contiguous in family order (structure of arrays), and the vectorised loop over all of them
equal, strip by strip and bit for bit, to the scalar strip force."""

from __future__ import annotations

import numpy as np
import pytest

from aerobat import dynamics as dyn
from aerobat.aero import strip_force_components, strip_force_components_smooth
from aerobat.design import load_design
from aerobat.design.settings import Settings
from aerobat.sim import pack_model


@pytest.mark.parametrize(("n_span", "n_chord"), [(10, 10), (7, 3)])
def test_both_wings_strips_are_packed_in_family_order(n_span, n_chord):
    settings = Settings().with_overrides(aero={"n_span": n_span, "n_chord": n_chord})
    strips = pack_model(load_design("mimic"), settings).model.strips
    n_wing = 2 * n_span + n_chord
    assert strips.shape == (dyn.N_ST, 2 * n_wing)
    # the right wing's strips are the left's numbers (its mirror image)
    np.testing.assert_array_equal(strips[:, n_wing:], strips[:, :n_wing])
    for side in range(2):
        for fam in (dyn.STRIPS_HUM, dyn.STRIPS_RAD):
            lo = dyn.strip_index(n_span, n_chord, side, fam)
            f = strips[dyn.ST_AT, lo : lo + n_span]
            assert np.all(np.diff(f) > 0) and 0.0 < f[0] and f[-1] < 1.0  # span fractions
            assert np.all(strips[dyn.ST_SPANWISE, lo : lo + n_span] == 1.0)
            assert np.all(strips[dyn.ST_K, lo : lo + n_span] > 0.0)
        lo = dyn.strip_index(n_span, n_chord, side, dyn.STRIPS_CHORD)
        assert lo + n_chord == (side + 1) * n_wing
        assert np.all(strips[dyn.ST_SPANWISE, lo : lo + n_chord] == 0.0)
        assert np.all(strips[dyn.ST_K, lo : lo + n_chord] > 0.0)


@pytest.mark.parametrize("smooth_w", [0.0, 0.3])
def test_the_one_strip_loop_is_the_scalar_strip_force_bit_for_bit(smooth_w):
    # random segment velocities of both signs (every select of the loop taken both ways) on
    # mimic's 60 strips: the vectorised loop does each strip's arithmetic exactly as the scalar
    # function does, whichever family the strip belongs to
    strips = pack_model(load_design("mimic"), Settings()).model.strips
    n = strips.shape[1]
    rng = np.random.default_rng(22)
    strip_in = rng.normal(scale=3.0, size=(dyn.N_SI, n))
    strip_in[:, ::7] = 0.0  # still strips too
    out = np.full((3, n), np.nan)
    dyn._strip_forces(strips, strip_in, n, smooth_w, out)
    for i in range(n):
        o, lead, trail, k, spanwise = strips[:, i]
        v_in = strip_in[dyn.SI_VIN0, i] + o * strip_in[dyn.SI_DVIN, i]
        if smooth_w > 0.0:
            s = v_in / np.sqrt(v_in * v_in + smooth_w * smooth_w)
            p = 0.5 * (lead + trail) + 0.5 * (lead - trail) * s
        else:
            p = lead if v_in >= 0.0 else trail
        f, x = (o, p) if spanwise else (p, o)
        vn = strip_in[dyn.SI_VN0, i] + f * strip_in[dyn.SI_DVN, i] + x * strip_in[dyn.SI_WN, i]
        if smooth_w > 0.0:
            a, b = strip_force_components_smooth(vn, v_in, k, smooth_w)
        else:
            a, b = strip_force_components(vn, v_in, k)
        assert (out[0, i], out[1, i], out[2, i]) == (a, b, p), i
