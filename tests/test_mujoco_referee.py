"""MuJoCo as a referee: aerobat's massed dynamics against MuJoCo's, built from the same packed
numbers (tests/mujoco_reference.py).

Term by term at random states — both wings independent, any attitude, gravity on and off, on
``mimic``, ``ks7``, every design file under tests/data/designs and a Model whose masses,
geometry and inertias (with products) are drawn at random: the mass matrix M2, the bias h2
and the forward dynamics, once as −M⁻¹h through the kernel's own solver and once as the
kernel's state derivative under its own Q (springs, rods, aero). Then whole flights:
aerobat's RK4 steps replayed with MuJoCo's accelerations at every stage stay on aerobat's
flight.

Error measures (dimensionless, so that the body's 16 g and the radius's 1e-7 kg m² count
alike):

- M: max_ij |ΔM_ij| / √(M_ii M_jj) (each entry against its own bound: |M_ij| ≤ √(M_ii M_jj));
- h: max_i |Δh_i| / √M_ii over max_i |h_i| / √M_ii (the bias in mass-normalised coordinates,
  against its largest component); v̇ the same with √M_ii as the factor;
- flights: absolute, the body attitude |log(R_aerobatᵀ R_replay)| in rad, its position in m,
  the wing angles in rad; the velocities (θ̇, ẋ_B, ω_B) relative to the largest of their kind
  in aerobat's flight so far.

All fail at :data:`TOLERANCE` (1e-10). Measured (mujoco 4.1, x86-64): at 400 states per case
M ≤ 1.1e-14 (1.2e-16 against max |M|), h ≤ 1.3e-14, v̇ ≤ 2.7e-14, the kernel's ẏ under its
forces ≤ 1.9e-14; the flights as tested: attitude ≤ 8.6e-15 rad, position ≤ 7.2e-16 m, wing
angles ≤ 1.4e-14 rad, velocities ≤ 3.2e-13; over 0.5 s each: attitude ≤ 7.1e-14 rad (pitch
≤ 1.1e-12°), position ≤ 1.7e-14 m, wing angles ≤ 1.0e-13 rad. The wing rates differ most: the
stiff rods (1e6 N/m) turn rounding in v̇ into rate noise, bounded at ~1e-11 rad/s, not growing.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation
from tests.mujoco_reference import MJ_OF_V, Referee, replay_step

from aerobat import dynamics as dyn
from aerobat import sim as S
from aerobat.design import load_design
from aerobat.design.settings import Settings
from aerobat.integrate import cholesky_solve_inplace, evaluate_terms
from aerobat.so3 import rot_x, rot_y

TOLERANCE = 1e-10  # every comparison below; measured values: the module docstring
STATES = 400  # random states per model and gravity setting
# draws of the random states: joint angles anywhere, rates of a fast wingbeat
THETA_DOT_RAD_S = 50.0
X_DOT_M_S = 2.0
OMEGA_RAD_S = 20.0


def _randomised(model: dyn.Model, rng: np.random.Generator) -> dyn.Model:
    """mimic's Model with every massed number drawn anew: masses, the shoulder, elbow and
    CoMs, and inertias with products of inertia (principal moments obeying the triangle
    inequality, principal axes at random)."""

    def inertia(scale: float) -> np.ndarray:
        a, b = rng.uniform(0.3, 1.0, 2) * scale
        c = rng.uniform(abs(a - b) + 0.05 * scale, a + b - 0.05 * scale)
        q = Rotation.random(random_state=rng).as_matrix()
        i = q @ np.diag([a, b, c]) @ q.T
        return 0.5 * (i + i.T)  # symmetric to the last bit, as an inertia is

    s = model.s.copy()
    s[dyn.S_M_BODY], s[dyn.S_M_HUM], s[dyn.S_M_RAD] = rng.uniform(
        [0.01, 1e-3, 2e-3], [0.03, 5e-3, 8e-3]
    )
    vec = model.vec.copy()
    for row in (dyn.V_P_SHOULDER, dyn.V_L_ELBOW, dyn.V_C_HUM, dyn.V_C_RAD):
        vec[row] = rng.uniform(-0.1, 0.1, 3)
    inertias = model.inertia.copy()
    inertias[dyn.I_BODY] = inertia(2e-5)
    inertias[dyn.I_HUM] = inertia(1e-6)
    inertias[dyn.I_RAD] = inertia(5e-6)
    return model._replace(s=s, vec=vec, inertia=inertias)


#: the shipped designs, every test design file (a new user's, tests/data/designs), and a Model
#: with random massed numbers
DESIGNS = [
    "mimic",
    "ks7",
    *sorted(str(p) for p in (Path(__file__).parent / "data" / "designs").glob("*.toml")),
    "randomised",
]


@pytest.fixture(scope="module", params=DESIGNS, ids=lambda d: Path(d).stem)
def packed(request) -> S.Packed:
    design = "mimic" if request.param == "randomised" else request.param
    p = S.pack_model(load_design(design), Settings())
    if request.param == "randomised":
        p = S.Packed(**{**vars(p), "model": _randomised(p.model, np.random.default_rng(20))})
    return p


def with_gravity(model: dyn.Model, on: bool) -> dyn.Model:
    ints = model.ints.copy()
    ints[dyn.F_GRAVITY] = int(on)
    return model._replace(ints=ints)


def random_states(packed: S.Packed, rng: np.random.Generator, n: int):
    """n states (y, R_WB): any position and attitude, the four joint angles independent and
    anywhere, random rates; the KS inputs (cranks, FDCs) are the initial ones, so the KS
    closes from ``packed.q1_0``."""
    for _ in range(n):
        y = packed.y0.copy()
        y[dyn.Y_X : dyn.Y_X + 3] = rng.normal(0.0, 1.0, 3)
        y[dyn.Y_TH : dyn.Y_TH + 4] = rng.uniform(-math.pi, math.pi, 4)
        y[dyn.Y_V : dyn.Y_V + 10] = np.concatenate(
            [
                rng.normal(0.0, THETA_DOT_RAD_S, 4),
                rng.normal(0.0, X_DOT_M_S, 3),
                rng.normal(0.0, OMEGA_RAD_S, 3),
            ]
        )
        yield y, Rotation.random(random_state=rng).as_matrix()


def aerobat_mass_bias(model: dyn.Model, y: np.ndarray, r_wb: np.ndarray):
    """The kernel's M2 and h2 with both wings computed (dynamics.mass_matrix_and_bias)."""
    trig, work = np.empty((2, 2, 2)), np.empty((7, 3))
    mass, bias = np.empty((10, 10)), np.empty(10)
    dyn.segment_trig(y[dyn.Y_TH : dyn.Y_TH + 4], trig)
    v = y[dyn.Y_V : dyn.Y_V + 10]
    return dyn.mass_matrix_and_bias(
        model.s, model.vec, model.inertia, model.ints, v, r_wb, 2, 1.0, trig, work, mass, bias
    )


def mass_error(m_a: np.ndarray, m_b: np.ndarray) -> float:
    d = np.sqrt(np.diag(m_a))
    return float(np.max(np.abs(m_a - m_b) / np.outer(d, d)))


def force_error(mass: np.ndarray, f_a: np.ndarray, f_b: np.ndarray) -> float:
    """Generalised forces compared in mass-normalised coordinates (f_i / √M_ii)."""
    d = np.sqrt(np.diag(mass))
    return float(np.max(np.abs(f_a - f_b) / d) / np.max(np.abs(f_a) / d))


def accel_error(mass: np.ndarray, a_a: np.ndarray, a_b: np.ndarray) -> float:
    """Accelerations compared in mass-normalised coordinates (√M_ii v̇_i)."""
    d = np.sqrt(np.diag(mass))
    return float(np.max(np.abs(a_a - a_b) * d) / np.max(np.abs(a_a) * d))


def test_the_referee_has_aerobats_bodies_joints_and_velocity_order(packed):
    """The twin's masses are the packed ones, its 10 dofs are aerobat's v, and a unit rate of
    each of aerobat's velocities moves the MuJoCo dof the permutation says."""
    ref = Referee(packed.model)
    mj = ref.mj
    s = packed.model.s
    assert mj.nv == 10 and mj.nq == 11 and mj.nbody == 6
    assert sorted(mj.body_mass[1:]) == pytest.approx(
        sorted([s[dyn.S_M_BODY]] + 2 * [s[dyn.S_M_HUM], s[dyn.S_M_RAD]]), rel=1e-15
    )
    y = packed.y0.copy()
    for k in range(10):
        y[dyn.Y_V : dyn.Y_V + 10] = np.eye(10)[k]
        ref.set_state(y, packed.r0)
        assert np.flatnonzero(ref.data.qvel).tolist() == [MJ_OF_V[k]]


@pytest.mark.parametrize("gravity", [True, False], ids=["gravity", "no-gravity"])
def test_mass_matrix_bias_and_forward_dynamics_are_mujocos_at_random_states(packed, gravity):
    model = with_gravity(packed.model, gravity)
    ref = Referee(model)
    rng = np.random.default_rng(7)
    worst = {"M": 0.0, "h": 0.0, "vdot": 0.0}
    for y, r_wb in random_states(packed, rng, STATES):
        mass, bias = aerobat_mass_bias(model, y, r_wb)
        mass_mj, bias_mj, vdot_mj = ref.terms(y, r_wb)
        # free motion, no applied force: M v̇ = −h through the kernel's own solver
        vdot = -bias.copy()
        assert cholesky_solve_inplace(mass.copy(), vdot) > 0.0
        worst["M"] = max(worst["M"], mass_error(mass, mass_mj))
        worst["h"] = max(worst["h"], force_error(mass, bias, bias_mj))
        worst["vdot"] = max(worst["vdot"], accel_error(mass, vdot, vdot_mj))
        assert np.array_equal(mass, mass.T)
    assert max(worst.values()) < TOLERANCE, worst


def test_the_kernels_state_derivative_is_mujocos_forward_dynamics_under_its_forces(packed):
    """ẏ's v̇ rows of the kernel (state_derivative, both wings: no state here is symmetric)
    against MuJoCo's qacc with the kernel's Q_joint + Q_rod + Q_aero applied."""
    model = packed.model
    ref = Referee(model)
    rng = np.random.default_rng(8)
    worst = 0.0
    for y, r_wb in random_states(packed, rng, STATES // 4):
        terms = evaluate_terms(model, y, r_wb, packed.q1_0)
        assert terms.status in (dyn.STATUS_OK, dyn.STATUS_ROD)  # rods stretched: still computed
        q = terms.q_joint + terms.q_rod + terms.q_aero
        assert np.abs(terms.q_aero).max() > 0.0
        vdot_mj = ref.acceleration(y, r_wb, q)
        worst = max(worst, accel_error(terms.mass, terms.ydot[dyn.Y_V : dyn.Y_V + 10], vdot_mj))
    assert worst < TOLERANCE


# ---------------------------------------------------------------------------------------------
# Flights replayed through MuJoCo's accelerations

PITCH_DEG = 33.0
CHUNK_STEPS = 100  # compare the two flights this often


def _flight(kind: str, gravity: bool):
    """(packed, y0, R0): symmetric (the seed's start: at rest, pitched, head wind) or 3-D (a
    side wind, a rolled and yawed attitude, lateral and angular rates)."""
    settings = Settings().with_overrides(sim={"pitch_deg": PITCH_DEG, "gravity": gravity})
    if kind == "3-D":
        settings = settings.with_overrides(aero={"wind_m_s": (-2.0, 0.5, 0.0)})
    packed = S.pack_model(load_design("mimic"), settings)
    y0, r0 = packed.y0.copy(), packed.r0.copy()
    if kind == "3-D":
        y0[dyn.Y_V + 4 : dyn.Y_V + 10] = [0.3, -0.2, 0.1, 2.0, -1.0, 3.0]
        r0 = np.ascontiguousarray(rot_z(0.2) @ rot_y(math.radians(PITCH_DEG)) @ rot_x(0.3))
    return packed, y0, r0


def rot_z(psi: float) -> np.ndarray:
    c, s = math.cos(psi), math.sin(psi)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def attitude_difference_rad(r_a: np.ndarray, r_b: np.ndarray) -> float:
    """|log(R_aᵀ R_b)|, rad, from the skew part (accurate for small angles, unlike acos)."""
    d = r_a.T @ r_b
    return float(np.linalg.norm([d[2, 1] - d[1, 2], d[0, 2] - d[2, 0], d[1, 0] - d[0, 1]]) / 2)


@pytest.mark.parametrize(
    ("kind", "gravity", "t_s"),
    # three wingbeats of the seed's start, two of a 3-D flight; gravity off: half a wingbeat
    [
        ("symmetric", True, 0.3),
        ("3-D", True, 0.2),
        ("symmetric", False, 0.05),
        ("3-D", False, 0.05),
    ],
    ids=["symmetric-gravity", "3d-gravity", "symmetric-no-gravity", "3d-no-gravity"],
)
def test_a_flight_replayed_with_mujocos_accelerations_stays_on_aerobats(kind, gravity, t_s):
    packed, y, r_wb = _flight(kind, gravity)
    model, dt = packed.model, packed.dt
    ref = Referee(model)
    y_a, r_a, q1_a = y.copy(), r_wb.copy(), packed.q1_0.copy()
    q1 = packed.q1_0.copy()
    n_chunks = round(t_s / (dt * CHUNK_STEPS))
    worst = {"attitude_rad": 0.0, "x_m": 0.0, "theta_rad": 0.0, "v_rel": 0.0}
    groups = (slice(0, 4), slice(4, 7), slice(7, 10))  # θ̇ (rad/s), ẋ_B (m/s), ω_B (rad/s)
    scale = np.zeros(len(groups))  # each group's largest magnitude in aerobat's flight so far
    for _ in range(n_chunks):
        _, status, _, y_a, r_a, q1_a = S.rollout(
            model, y_a, r_a, q1_a, dt, CHUNK_STEPS, CHUNK_STEPS + 1, 0.0, False
        )
        assert status == dyn.STATUS_OK
        for _ in range(CHUNK_STEPS):
            y, r_wb, q1 = replay_step(model, ref, y, r_wb, q1, dt)
        v_a, v = y_a[dyn.Y_V : dyn.Y_V + 10], y[dyn.Y_V : dyn.Y_V + 10]
        scale = np.maximum(scale, [np.max(np.abs(v_a[g])) for g in groups])
        v_rel = max(
            np.max(np.abs(v[g] - v_a[g])) / (scale[k] if scale[k] > 0.0 else 1.0)
            for k, g in enumerate(groups)
        )
        worst["attitude_rad"] = max(worst["attitude_rad"], attitude_difference_rad(r_a, r_wb))
        worst["x_m"] = max(worst["x_m"], float(np.max(np.abs(y_a[:3] - y[:3]))))
        theta_a, theta = y_a[dyn.Y_TH : dyn.Y_TH + 4], y[dyn.Y_TH : dyn.Y_TH + 4]
        worst["theta_rad"] = max(worst["theta_rad"], float(np.max(np.abs(theta_a - theta))))
        worst["v_rel"] = max(worst["v_rel"], float(v_rel))
    assert max(worst.values()) < TOLERANCE, worst
    # a real flight, not a state that stood still: the body fell or flew and turned
    assert np.linalg.norm(y_a[:3]) > 1e-3
    assert attitude_difference_rad(packed.r0, r_a) > math.radians(0.5)
    if kind == "3-D":
        assert abs(y_a[1]) > 1e-4  # it left the symmetry plane
