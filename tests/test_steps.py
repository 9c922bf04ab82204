"""The step rule (aerobat.steps): RK4's limit, the rods' modes, and real flights against both."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from aerobat import dynamics as dyn
from aerobat import sim as S
from aerobat import steps
from aerobat.design import DesignError, load_design
from aerobat.design.settings import NOMINAL_DT_S, Settings
from aerobat.linkage import all_points, build

NEW_USER = Path(__file__).parent / "data" / "designs" / "stiff_bushing_fourbars.toml"


def rk4_step_matrix(a: np.ndarray, h: float) -> np.ndarray:
    """One classical RK4 step of x' = A x, as a matrix (the four stages, written out)."""
    eye = np.eye(a.shape[0])
    k1 = a
    k2 = a @ (eye + 0.5 * h * k1)
    k3 = a @ (eye + 0.5 * h * k2)
    k4 = a @ (eye + h * k3)
    return eye + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)


@pytest.mark.parametrize("zeta", [0.0, 0.05, 0.3, 0.5, 0.57, 0.9, 0.99, 1.0, 1.5, 3.0])
def test_the_rk4_limit_is_where_a_damped_oscillator_stops_decaying(zeta):
    """x'' + 2ζω x' + ω² x = 0, integrated by RK4 steps: its step matrix's spectral radius
    stays ≤ 1 up to the limit of its eigenvalues and exceeds 1 just past it; the limit is where
    RK4's amplification factor |R(λh)| reaches 1."""
    omega = 2 * math.pi * 3000.0
    a = np.array([[0.0, 1.0], [-(omega**2), -2 * zeta * omega]])
    lam = np.linalg.eigvals(a)
    h = float(steps.rk4_step_limit(lam).min())
    assert 2.6 / omega / max(1.0, 2 * zeta) < h < 3.0 / omega * 1.001
    for factor, stable in ((0.999, True), (1.001, False)):
        rho = np.max(np.abs(np.linalg.eigvals(rk4_step_matrix(a, factor * h))))
        assert (rho <= 1.0 + 1e-12) == stable, (zeta, factor, rho)
    worst = lam[np.argmin(steps.rk4_step_limit(lam))]
    assert abs(steps.rk4_amplification(worst * h)) == pytest.approx(1.0, abs=1e-9)


def test_the_rk4_limit_on_the_axes_is_the_textbook_one():
    """2.785… on the negative real axis, 2√2 on the imaginary axis (|R(iy)|² = 1 − y⁶/72 +
    y⁸/576)."""
    h = steps.rk4_step_limit(np.array([-1.0, 1j, -1j, 0.0, 1.0]))
    assert h[0] == pytest.approx(2.785293563405282, rel=1e-12)
    assert h[1] == h[2] == pytest.approx(2 * math.sqrt(2), rel=1e-12)
    assert h[3] == math.inf  # no dynamics, no limit
    assert h[4] == 0.0  # a growing mode: no step is stable


def test_no_ray_into_the_left_half_plane_leaves_rk4s_region_twice():
    """The limit is the first crossing along the ray λh; the coarse grid of rk4_step_limit
    relies on there being one crossing only."""
    x = np.arange(1, 10_001) * 3e-4
    for phi in np.linspace(math.pi / 2, math.pi, 200):
        inside = np.abs(steps.rk4_amplification(x * np.exp(1j * phi))) <= 1.0 + 1e-14
        first_out = int(np.argmin(inside))
        assert not inside[first_out:].any(), math.degrees(phi)
        assert steps.rk4_step_limit(np.exp(1j * phi)) == pytest.approx(x[first_out], abs=3e-4)
        assert steps.RAY_X_MIN <= steps.rk4_step_limit(np.exp(1j * phi)) <= steps.RAY_X_MAX


def test_the_limits_computed_only_where_a_minimum_can_be_keep_every_minimum_exact():
    """modes() bisects only the eigenvalues whose bound can undercut the others': every rod's
    smallest limit, the symmetric ones' and the overall one are those of all eigenvalues."""
    rng = np.random.default_rng(3)
    n = 500
    mag = 10 ** rng.uniform(2, 5, (n, 2, 4))
    lam = mag * np.exp(1j * rng.uniform(math.pi / 2, math.pi, (n, 2, 4)))
    share = rng.dirichlet([1.0, 1.0], (n, 2, 4))
    fast = steps._candidate_limits(lam, share)
    exact = steps.rk4_step_limit(lam)
    assert np.all(fast <= exact * (1 + 1e-12))  # a bound where not computed
    owner = share.argmax(axis=-1)
    for group in (owner == 0, owner == 1):
        assert fast[group].min() == exact[group].min()
    assert fast[:, 0].min() == exact[:, 0].min() and fast.min() == exact.min()


@pytest.mark.parametrize("design", ["mimic", "ks7"])
def test_rod_matrices_are_the_derivatives_of_the_kernels_rod_forces(design):
    """K and C of the linearised rods (steps.rod_matrices, from the linkage's points) are
    −∂Q_rod/∂θ and −∂Q_rod/∂θ̇ of dynamics.rod_forces at the rest pose (rods unstretched):
    mimic's rods of finite length pull along themselves, ks7's bushings in every direction."""
    d = load_design(design)
    p = S.pack_model(d, Settings())
    m = p.model
    pts = np.zeros((2, 2, 2, 3))
    zero = np.zeros(p.q1_0.shape[1])
    for side in range(2):
        dyn.ks_rod_points(
            m.ks, m.s, m.ints, p.q1_0[side], zero, side, zero, np.empty((3, 2)), pts[side]
        )

    def q_rod(theta, thetad):
        v = np.zeros(10)
        v[:4] = thetad
        trig = np.empty((2, 2, 2))
        dyn.segment_trig(theta, trig)
        out = np.zeros(10)
        dyn.rod_forces(m.s, m.vec, v, np.eye(3), pts, out, 2, trig, np.empty((4, 3)))
        return out[:4]

    theta0 = p.y0[dyn.Y_TH : dyn.Y_TH + 4]
    eps = 1e-7
    k_fd = np.zeros((4, 4))
    c_fd = np.zeros((4, 4))
    for j in range(4):
        e = np.zeros(4)
        e[j] = eps
        k_fd[:, j] = -(q_rod(theta0 + e, 0 * e) - q_rod(theta0 - e, 0 * e)) / (2 * eps)
        c_fd[:, j] = -(q_rod(theta0, e) - q_rod(theta0, -e)) / (2 * eps)
    rigid = build(d, "rigid")
    q = rigid.assemble(math.radians(d.assembly.crank_deg))
    at = all_points(rigid.packed, q, np.zeros_like(q), np.zeros_like(q))[0]
    ix = rigid.index
    shoulder, elbow = S.wing_joints(d)
    rods = S._rods_of(d)
    k_b = np.array(
        [[m.s[dyn.S_ROD_K_H], m.s[dyn.S_ROD_B_H]], [m.s[dyn.S_ROD_K_R], m.s[dyn.S_ROD_B_R]]]
    )
    k_rod, c_rod = steps.rod_matrices(
        k_b,
        (m.s[dyn.S_ROD_L0_H] > 0, m.s[dyn.S_ROD_L0_R] > 0),
        at[None, ix.point(d.wing.humerus, shoulder)],
        at[None, ix.point(d.wing.humerus, elbow)],
        np.array([[at[ix.point(r.massed_link, r.massed_point)] for r in rods]]),
        np.array([[at[ix.point(r.ks_link, r.ks_point)] for r in rods]]),
    )
    k_lin = k_rod[0].sum(axis=0)[:4, :4]
    c_lin = c_rod[0].sum(axis=0)[:4, :4]
    scale = np.abs(k_lin).max()
    assert np.allclose(k_fd, k_lin, rtol=0.0, atol=2e-5 * scale), (k_fd, k_lin)
    assert np.allclose(c_fd, c_lin, rtol=0.0, atol=2e-5 * np.abs(c_lin).max())


def test_mimic_and_ks7_resolve_to_exactly_the_seeds_step():
    """Their rods allow more than 1e-4 s × 1.25 over the whole FDC range: their flights keep
    the seed's step, bit for bit, and their samples stay 10 steps apart."""
    for name in ("mimic", "ks7"):
        dt, save_every = S.resolve_step(load_design(name), Settings())
        assert dt == NOMINAL_DT_S == 1e-4 and save_every == 10
        assert S.step_limit(load_design(name)).max_stable_dt_s > steps.STEP_MARGIN * 1e-4


def test_a_stiff_design_gets_a_smaller_step_on_the_same_time_grid():
    """The new user's design (zero-length bushings at the default 1e6 N/m, 60 N·s/m): its
    automatic step is 1e-4/k, within its rods' limit over the margin, the saved samples 1 ms
    apart as for mimic."""
    d = load_design(NEW_USER)
    limit = S.step_limit(d)
    dt, save_every = S.resolve_step(d, Settings())
    k = round(NOMINAL_DT_S / dt)
    assert k > 1 and dt == NOMINAL_DT_S / k
    assert dt <= limit.max_stable_dt_s / steps.STEP_MARGIN < NOMINAL_DT_S / (k - 1)
    assert save_every * dt == pytest.approx(1e-3, rel=1e-12)
    assert limit.limiting.name == "radius_drive"


def test_a_step_above_the_rods_limit_is_refused_naming_the_rod():
    d = load_design(NEW_USER)
    with pytest.raises(DesignError, match=r"rod radius_drive .* Hz .* needs dt ≤ 1\.7\de-05 s"):
        S.pack_model(d, Settings().with_overrides(sim={"dt_s": 1e-4, "t_end_s": 0.01}))
    limit = S.step_limit(d)
    ok = S.pack_model(d, Settings().with_overrides(sim={"dt_s": limit.max_stable_dt_s * 0.99}))
    assert ok.dt == limit.max_stable_dt_s * 0.99


def test_rods_too_stiff_for_any_step_are_refused():
    settings = Settings().with_overrides(springs={"rod_k_n_m": 1e13, "rod_b_ns_m": 1e5})
    with pytest.raises(DesignError, match="below the floor of 1e-06 s"):
        S.resolve_step(load_design("mimic"), settings)


def test_the_step_limit_is_cached_per_design_and_the_settings_it_depends_on():
    d = load_design("mimic")
    first = S.step_limit(d, Settings())
    assert S.step_limit(d, Settings().with_overrides(sim={"pitch_deg": 20.0})) is first
    assert S.step_limit(d, Settings().with_overrides(control={"fdc_ref_mm": {"l3b": 7.8}})) is first
    # more damping: the overdamped mode's rate is b over the wing's inertia, a smaller step
    damped = S.step_limit(d, Settings().with_overrides(springs={"rod_b_ns_m": 3000.0}))
    assert damped is not first and damped.max_stable_dt_s < 0.1 * first.max_stable_dt_s
    assert damped.limiting.zeta == 1.0


def _flies(design, settings: Settings, dt: float, t_end: float) -> bool:
    """A rollout at step dt, past the rule (the kernel takes any step it is given)."""
    p = S.pack_model(design, settings.with_overrides(sim={"t_end_s": t_end}))
    n = round(t_end / dt)
    _, status, _, _, _, _ = S.rollout(p.model, p.y0, p.r0, p.q1_0, dt, n, n, 0.0, False)
    return status == dyn.STATUS_OK


@pytest.mark.slow
@pytest.mark.parametrize("name", ["mimic", "ks7", "new_user"])
def test_flights_fly_below_the_predicted_limit_and_fail_above_it(name):
    """The prediction against real flights at nominal FDCs, pitch 33°: with a side wind of
    0.5 m/s (antisymmetric modes excited) a flight at 0.9 × the predicted limit flies 0.3 s and
    one at 1.25 × (the margin) over-stretches a rod. In longitudinal flight only the symmetric
    modes are excited: 1.25 × the symmetric limit fails, 0.9 × flies."""
    d = load_design(NEW_USER if name == "new_user" else name)
    nominal = build(d, "rigid").fdc_nominal_m
    limit = S.step_limit(d, fdc_m=[nominal])
    base = Settings().with_overrides(sim={"pitch_deg": 33.0})
    side = base.with_overrides(aero={"wind_m_s": (-2.0, 0.5, 0.0)})
    h = limit.max_stable_dt_s
    assert _flies(d, side, 0.9 * h, 0.3)
    assert not _flies(d, side, steps.STEP_MARGIN * h, 0.3)
    h_sym = limit.max_stable_dt_symmetric_s
    assert _flies(d, base, 0.9 * h_sym, 0.3)
    assert not _flies(d, base, steps.STEP_MARGIN * h_sym, 0.3)
