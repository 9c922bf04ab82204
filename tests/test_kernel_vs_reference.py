"""The compiled kernel against the independent plain-numpy reference (tests/reference_model.py)
at random states: mass matrix, bias, joint, rod and aero generalised forces, momenta, energy."""

from __future__ import annotations

import math

import numpy as np
import pytest
from tests.reference_model import reference_dynamics

from aerobat import dynamics as dyn
from aerobat import sim
from aerobat.design import load_design
from aerobat.design.settings import Settings
from aerobat.integrate import evaluate_terms, new_workspace
from aerobat.so3 import expm_so3

TOL = 1e-9  # relative: the reference differentiates exact motions to ~1e-14


def planform_dict(settings: Settings) -> dict:
    """The settings' membrane outlines as the reference model takes them (m)."""
    hum, rad = settings.planform.outlines_mm(1000.0 * settings.physical.chord_m)
    return {
        name: {
            "f": list(seg.span_fraction),
            "le": [1e-3 * v for v in seg.leading_edge_mm],
            "te": [1e-3 * v for v in seg.trailing_edge_mm],
        }
        for name, seg in (("humerus", hum), ("radius", rad))
    }


def model_dict(p: sim.Packed) -> dict:
    m = p.model
    s, vec = m.s, m.vec
    return {
        "g": s[dyn.S_G],
        "rho": s[dyn.S_RHO],
        "m_body": s[dyn.S_M_BODY],
        "I_body": np.diag(m.inertia[dyn.I_BODY]),
        "m_humerus": s[dyn.S_M_HUM],
        "m_radius": s[dyn.S_M_RAD],
        "I_humerus": m.inertia[dyn.I_HUM],  # full (3, 3): ks7's humerus is tilted
        "I_radius": m.inertia[dyn.I_RAD],
        "c_humerus": vec[dyn.V_C_HUM],
        "c_radius": vec[dyn.V_C_RAD],
        "p_shoulder_B": vec[dyn.V_P_SHOULDER],
        "l_elbow": vec[dyn.V_L_ELBOW],
        "l_tip": vec[dyn.V_L_TIP],
        "q_humerus_rod": vec[dyn.V_Q_ROD_H],
        "q_radius_rod": vec[dyn.V_Q_ROD_R],
        "rod_rest": np.array([s[dyn.S_ROD_L0_H], s[dyn.S_ROD_L0_R]]),
        "rod_k": np.array([s[dyn.S_ROD_K_H], s[dyn.S_ROD_K_R]]),
        "rod_b": np.array([s[dyn.S_ROD_B_H], s[dyn.S_ROD_B_R]]),
        "k_joint": np.array([s[dyn.S_K_S], s[dyn.S_K_E]]),
        "b_joint": np.array([s[dyn.S_B_S], s[dyn.S_B_E]]),
        "theta0_joint": np.array([s[dyn.S_TH0_S], s[dyn.S_TH0_E]]),
        "planform": planform_dict(p.settings),
        "n_span": int(m.ints[dyn.N_SPAN]),
        "n_chord": int(m.ints[dyn.N_CHORD]),
        "aero": True,
        "chordwise": True,
        "v_inf_W": vec[dyn.V_V_INF],
    }


@pytest.fixture(
    scope="module",
    params=[("mimic", {"shape": "lab"}), ("ks7", {"mass_placement": "membrane"})],
    ids=["mimic-lab-planform", "ks7-rectangle"],
)
def packed_design(request):
    """Packed model of a design (ks7: tilted humerus inertia and zero-length bushings; mimic
    with the lab's tapered polygons, whose plates have products of inertia)."""
    name, planform = request.param
    p = sim.pack_model(
        load_design(name),
        Settings().with_overrides(aero={"n_span": 4, "n_chord": 3}, planform=planform),
    )
    # a stiffer joint spring and a tilted wind so every term is exercised
    p.model.s[dyn.S_K_S] = 0.02
    p.model.s[dyn.S_K_E] = 0.01
    p.model.vec[dyn.V_V_INF] = [-2.0, 0.3, -0.5]
    return p


def states(p, n, seed=11):
    rng = np.random.default_rng(seed)
    for _ in range(n):
        y = p.y0.copy()
        y[dyn.Y_TH : dyn.Y_TH + 4] += rng.normal(scale=0.05, size=4)
        y[dyn.Y_V : dyn.Y_V + 10] = rng.normal(scale=[4, 4, 4, 4, 1, 1, 1, 2, 2, 2])
        y[dyn.Y_CRANK : dyn.Y_CRANK + 2] += rng.uniform(0, 2 * math.pi, 2)
        y[dyn.Y_CRANK_RATE : dyn.Y_CRANK_RATE + 2] = rng.normal(scale=30, size=2)
        r = expm_so3(rng.normal(size=3))
        # each side's KS assembled at its crank on the design's branch (the kernel's warm
        # start is always a nearby state of the same branch)
        fdc = p.model.fdc[dyn.FDC_ZP]
        q1 = np.array([p.ks_linkage.assemble(y[dyn.Y_CRANK + s], fdc) for s in range(2)])
        yield y, r, q1


def test_kernel_matches_reference_at_random_states(packed_design):
    p = packed_design
    model = model_dict(p)
    for y, r, q1 in states(p, 4):
        # the KS solved by the kernel's own solver; both sides get the same rod points
        terms = evaluate_terms(p.model, y, r, q1)
        assert terms.status in (dyn.STATUS_OK, dyn.STATUS_ROD)  # rods may stretch: any state
        ks = terms.ks_pts
        theta, v = y[dyn.Y_TH : dyn.Y_TH + 4], y[dyn.Y_V : dyn.Y_V + 10]
        x_b = y[dyn.Y_X : dyn.Y_X + 3]
        ref = reference_dynamics(
            model,
            {
                "x_B": x_b,
                "R_WB": r,
                "theta": theta,
                "v": v,
                "p_rod_ks_B": ks[:, :, 0],
                "v_rod_ks_B": ks[:, :, 1],
            },
        )
        for name, got in (
            ("M", terms.mass),
            ("h", terms.bias),
            ("Q_joint", terms.q_joint),
            ("Q_rod", terms.q_rod),
            ("Q_aero", terms.q_aero),
            ("aero_force_W", terms.aero_force_W),
        ):
            want = np.asarray(ref[name])
            scale = max(np.abs(want).max(), 1e-12)
            assert np.abs(got - want).max() <= TOL * scale, name


def test_observed_momenta_and_energy_match_reference(packed_design):
    p = packed_design
    model = model_dict(p)
    row = np.empty(sim.n_columns(len(p.fdc_names)))
    for y, r, q1 in states(p, 3, seed=5):
        terms = evaluate_terms(p.model, y, r, q1)
        assert terms.status in (dyn.STATUS_OK, dyn.STATUS_ROD)
        ws = new_workspace(p.model, y.shape[0], terms.q1.shape[1])
        sim.observe(p.model, 0.0, y, r, terms.q1, row, ws)  # the rollout's own call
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
        assert np.allclose(row[sim.C_P : sim.C_P + 3], ref["momentum_W"], rtol=1e-9, atol=1e-15)
        assert np.allclose(
            row[sim.C_PI : sim.C_PI + 3], ref["angular_momentum_W"], rtol=1e-9, atol=1e-15
        )
        assert np.allclose(row[sim.C_COM : sim.C_COM + 3], ref["com_W"], rtol=1e-12)
        assert row[sim.C_E] == pytest.approx(ref["energy"], rel=1e-9)
