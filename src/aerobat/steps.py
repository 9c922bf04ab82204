"""The RK4 step a design's rods allow: their fastest modes and RK4's stability region.

A rod (seed eq. 11) is a stiff spring-damper between a KS point P, whose motion the massless KS
prescribes, and a point Q of a massed link (the humerus about the shoulder, the radius about
the elbow). Linearised about a configuration of the wing, the massed subsystem (seed eq. 10) is

    M2 δv̇ + C δv + K δq = 0,     K = Σ_rods k Jᵀ N J + K_joint,   C = Σ_rods b Jᵀ N J + C_joint

with J = ∂r_Q/∂θ (B) the rod point's Jacobian by the joint angles, N = n nᵀ for a rod of rest
length l0 > 0 (n its direction: it pulls along itself) and N = I for a zero-length bushing
(ks7's: it pulls in every direction), and M2 the whole robot's mass matrix, the body free: a
rod's force is internal (its reaction acts on the body), so the body recoils and the wing's
effective inertia is smaller than about a fixed pivot. Left out: the rod's geometric stiffness
(tension × (I − n nᵀ)/l, small while the rod stays near its rest length), the aerodynamic
damping (it damps; the measurements below agree without it) and the KS's own motion (it is
prescribed: the massless KS takes no rod load back).

The robot is mirror-symmetric, so its motions split exactly into symmetric ones (θ_L = θ_R,
body x, z and pitch) and antisymmetric ones (θ_L = −θ_R, body y, roll and yaw); in each the
body's three coordinates carry no spring and are eliminated exactly (the wing sees the effective
mass M_θθ − M_θb M_bb⁻¹ M_bθ), leaving two modes of the wing against its rods. A
longitudinal flight stays exactly symmetric (the kernel's mirror path), but a side wind, a
stability analysis's perturbations or the Gym environment's winds excite the antisymmetric
modes too, which are the faster ones (the body's roll inertia is the smallest); the rule takes
both.

Each eigenvalue λ of the first-order form [[0, I], [−M_eff⁻¹K, −M_eff⁻¹C]] (a damped mode
λ = −ζω ± iω√(1 − ζ²), or a real one when it is overdamped) is stable under RK4 at step h when
|R(λh)| ≤ 1, with R(z) = 1 + z + z²/2 + z³/6 + z⁴/24 RK4's amplification factor (its
stability function). :func:`rk4_step_limit` finds the largest h such that every step up to it
is stable, along the ray z = λh: 2.785/|λ| on the negative real axis, 2√2/|λ| on the
imaginary axis (ζ = 0), 2.62/|λ| at ζ = 0.5, between 2.61/|λ| and 2.96/|λ| for any ζ. A mode
belongs to the rod that holds most of its spring energy (x̄ᵀ k Jᵀ N J x over the rods).

Measured against real flights (docs/performance.md, step-size study): mimic's symmetric limit
at nominal FDCs is 3.5e-4 s (it flies at 3.5e-4 s and a rod over-stretches at 4e-4 s), its
antisymmetric one 1.56e-4 s (with a side wind of 0.5 m/s it flies at 1.6e-4 s and fails at
1.7e-4 s); ks7: 6.2e-4 s symmetric (flies 6.5e-4, fails 7e-4), 2.4e-4 s antisymmetric (flies
2.3e-4, fails 2.5e-4); a new user's design with zero-length bushings at the defaults
(tests/data/designs/stiff_bushing_fourbars.toml): 6.2e-5 s symmetric (flies 7e-5, fails 8e-5),
1.76e-5 s antisymmetric (flies 1.75e-5, fails 1.9e-5).

The step rule (:func:`resolve_step`): without a given step, the largest ``NOMINAL_DT_S / k``
(k a whole number) at most the limit over :data:`STEP_MARGIN`, so that wingbeats (0.1 s),
saved samples and control periods stay whole numbers of steps; ``save_every`` is then scaled
by k so the saved samples keep their spacing. A given step above the limit is refused.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from aerobat import dynamics as dyn
from aerobat.design import DesignError
from aerobat.design.settings import NOMINAL_DT_S

#: the automatic step is at most the rods' limit divided by this. The limits agree with the
#: measured failures to within 10 %, erring on the safe side (module docstring), and are taken
#: on a grid (crank every 10°, the low/nominal/high FDC corners) whose gaps move a lever or an
#: inertia a little; 1.25 covers both and leaves the fastest mode well damped by RK4
#: (|R(λh)| = 0.61 per step at ζ = 0.5, 0.57 at ζ = 0). A larger margin would cost steps that
#: no measurement asks for: mimic's limit over its FDC range is 1.39e-4 s, so its step stays
#: the seed's 1e-4 s
STEP_MARGIN = 1.25
#: the smallest automatic step: below it the rods are too stiff for an explicit integrator
#: (a one-second flight would take more than a million steps, 10–20 s of wall time per
#: simulated second); soften or damp them less, or give the step yourself
MIN_DT_S = 1e-6
#: crank samples per revolution of the mode analysis (the lever and the inertia vary slowly:
#: 36 samples find mimic's limit within 0.1 % of 180)
MODE_CRANK_POINTS = 36

SYMMETRIES = ("symmetric", "antisymmetric")

# the generalised velocities v (10): θsL, θeL, θsR, θeR, ẋ_B (W, 3), ω_B (B, 3); the columns of
# each basis are the five coordinates of one class of motions
_BASIS = np.zeros((2, 10, 5))
for _sym, _sign in enumerate((1.0, -1.0)):
    _BASIS[_sym, 0, 0] = _BASIS[_sym, 1, 1] = 1.0
    _BASIS[_sym, 2, 0] = _BASIS[_sym, 3, 1] = _sign
_BASIS[0, 4, 2] = _BASIS[0, 6, 3] = _BASIS[0, 8, 4] = 1.0  # ẋ, ż, pitch rate
_BASIS[1, 5, 2] = _BASIS[1, 7, 3] = _BASIS[1, 9, 4] = 1.0  # ẏ, roll and yaw rates


def rk4_amplification(z):
    """RK4's stability function R(z) = 1 + z + z²/2 + z³/6 + z⁴/24 (complex, any shape): one
    step of y' = λy multiplies y by R(λh)."""
    z = np.asarray(z, dtype=complex)
    return 1.0 + z * (1.0 + z * (0.5 + z * (1.0 / 6.0 + z / 24.0)))


#: |z| beyond which every ray from the origin has left RK4's stability region (its farthest
#: point is 2.96, at ζ ≈ 0.14), and the grid on which the first crossing is bracketed: rays into
#: the left half-plane leave the region once and do not come back (checked on 4000 directions at
#: 1e-5 resolution: tests/test_steps.py), so the grid only guards against a ray that would
_RAY_END = 3.0
_RAY_GRID = np.linspace(0.0, _RAY_END, 61)[1:]
_BISECTIONS = 50  # 0.05 / 2⁵⁰: below rounding
#: Re λ/|λ| above which a mode grows (RK4 takes no step of it); below it, rounding of an
#: undamped mode's eigenvalues (1e-15 relative)
GROWING_RE = 1e-9
#: h|λ| at the limit lies between these for every eigenvalue of the closed left half-plane
#: (2.6156 at ζ ≈ 0.54, 2.9601 at ζ ≈ 0.14: tests/test_steps.py), so only the eigenvalues
#: whose lower bound undercuts the others' upper bounds can set a limit
RAY_X_MIN, RAY_X_MAX = 2.615, 2.961


def rk4_step_limit(lam) -> np.ndarray:
    """The largest step h (s) with |R(λh')| ≤ 1 for every 0 < h' ≤ h, for each eigenvalue λ.

    Parameters
    ----------
    lam : complex array, any shape
        Eigenvalues, 1/s, with Re λ ≤ 0 (a passive system's).

    Returns
    -------
    array of the same shape
        s; inf for λ = 0, 0 for an eigenvalue RK4 cannot take at any step (Re λ > 0).

    Notes
    -----
    Along the ray z = x e^{iφ} (x = h|λ|), the first x where |R| exceeds 1 is bracketed on a
    grid of x up to 3 and refined by bisection to rounding. h|λ| at the limit is 2.785 on the
    negative real axis (an overdamped mode), 2√2 on the imaginary axis (ζ = 0), 2.62 at
    ζ = 0.5 and between 2.61 and 2.96 for every damping.
    """
    lam = np.asarray(lam, dtype=complex)
    out = np.full(lam.shape, np.inf)
    mag = np.abs(lam)
    live = mag > 0.0
    if not np.any(live):
        return out
    e = lam[live] / mag[live]
    # conjugates have the same limit: one evaluation per direction
    e, back = np.unique(np.round(e.real + 1j * np.abs(e.imag), 15), return_inverse=True)
    g = np.abs(rk4_amplification(e[:, None] * _RAY_GRID[None, :])) - 1.0
    # on the imaginary axis |R| − 1 = −x⁶/72 + x⁸/576 < 0 up to 2√2: no false crossing
    outside = g > 1e-14
    crosses = outside.any(axis=1)
    first = np.where(crosses, outside.argmax(axis=1), 0)
    lo = np.where(first > 0, _RAY_GRID[np.maximum(first - 1, 0)], 0.0)
    hi = _RAY_GRID[first]
    for _ in range(_BISECTIONS):
        mid = 0.5 * (lo + hi)
        bad = np.abs(rk4_amplification(e * mid)) - 1.0 > 1e-14
        hi = np.where(bad, mid, hi)
        lo = np.where(bad, lo, mid)
    x = np.where(crosses, lo, np.inf)
    # a growing mode: |R| grows from x = 0 (d|R|²/dx = 2 Re e there); an undamped one's
    # eigenvalues carry rounding in their real part, whichever its sign
    x = np.where(e.real > GROWING_RE, 0.0, x)
    out[live] = x[back.ravel()] / mag[live]
    return out


def _perp(v: np.ndarray) -> np.ndarray:
    """e_x × v for in-plane vectors v (..., 2) of the KS plane (body y, z)."""
    return np.stack([-v[..., 1], v[..., 0]], axis=-1)


def rod_matrices(
    k_b: np.ndarray,
    finite: tuple[bool, bool],
    shoulder: np.ndarray,
    elbow: np.ndarray,
    q_massed: np.ndarray,
    p_ks: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Each rod's stiffness and damping matrices by the joint angles, both wings, at N
    mirror-symmetric poses.

    Parameters
    ----------
    k_b : (2, 2) array
        Per rod (humerus, radius): stiffness k (N/m) and damping b (N·s/m).
    finite : (bool, bool)
        Per rod: rest length l0 > 0 (it pulls along itself, N = n nᵀ), else a zero-length
        bushing (N = I).
    shoulder, elbow : (N, 2) arrays
        The left wing's shoulder and elbow joints, KS plane (body y, z), m.
    q_massed, p_ks : (N, 2, 2) arrays
        Per pose and rod, its massed point Q and its KS point P, KS plane, m.

    Returns
    -------
    k_rod, c_rod : (N, 2, 10, 10) arrays
        Per pose and rod: k Jᵀ N J and b Jᵀ N J of both wings in v's coordinates (module
        docstring), J = ∂r_Q/∂θ: a rotation about body x, ∂r_Q/∂θs = σ e_x × (r_Q − r_S) and,
        on the radius, ∂r_Q/∂θe = σ e_x × (r_Q − r_E). The right wing's block equals the
        left's (σ² = 1): the robot is mirror-symmetric.
    """
    n = shoulder.shape[0]
    k_rod = np.zeros((n, 2, 10, 10))
    c_rod = np.zeros((n, 2, 10, 10))
    for rod in range(2):
        q = q_massed[:, rod]
        jac = np.zeros((n, 2, 2))  # (pose, in-plane component, θs/θe)
        jac[:, :, 0] = _perp(q - shoulder)
        if rod == 1:
            jac[:, :, 1] = _perp(q - elbow)
        if finite[rod]:
            d = p_ks[:, rod] - q
            u = d / np.linalg.norm(d, axis=-1, keepdims=True)
            jn = np.einsum("ni,nij->nj", u, jac)
            g = jn[:, :, None] * jn[:, None, :]
        else:
            g = np.einsum("nij,nik->njk", jac, jac)
        for side in range(2):
            block = slice(2 * side, 2 * side + 2)
            k_rod[:, rod, block, block] = k_b[rod, 0] * g
            c_rod[:, rod, block, block] = k_b[rod, 1] * g
    return k_rod, c_rod


def joint_matrices(s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The shoulder and elbow torsion springs (seed u_i) as (10, 10) stiffness and damping."""
    k = np.zeros((10, 10))
    c = np.zeros((10, 10))
    for side in range(2):
        k[2 * side, 2 * side] = s[dyn.S_K_S]
        k[2 * side + 1, 2 * side + 1] = s[dyn.S_K_E]
        c[2 * side, 2 * side] = s[dyn.S_B_S]
        c[2 * side + 1, 2 * side + 1] = s[dyn.S_B_E]
    return k, c


@dataclass(frozen=True)
class Modes:
    """The linearised modes of a set of configurations (:func:`modes`).

    Attributes
    ----------
    lam : (N, 2, 4) complex array
        Eigenvalues, 1/s, per configuration and symmetry (:data:`SYMMETRIES`): the wing's two
        modes against its rods (the body's free motions eliminated).
    share : (N, 2, 4, 2) array
        Each rod's (humerus, radius) share of each mode's rod-spring energy.
    max_dt : (N, 2, 4) array
        :func:`rk4_step_limit` of each eigenvalue that can set a minimum (every rod's, the
        symmetric modes', all modes'), s; a lower bound for the others.
    """

    lam: np.ndarray
    share: np.ndarray
    max_dt: np.ndarray

    @property
    def owner(self) -> np.ndarray:
        """(N, 2, 4): the rod holding most of each mode's spring energy, −1 for none."""
        held = self.share.sum(axis=-1) > 0.0
        return np.where(held, self.share.argmax(axis=-1), -1)


def modes(mass: np.ndarray, k_rod: np.ndarray, c_rod: np.ndarray, k_joint, c_joint) -> Modes:
    """Eigenvalues of M2 δv̇ + C δv + K δq = 0, split into symmetric and antisymmetric motions.

    The body's coordinates carry no stiffness or damping, so they are eliminated exactly: in
    each class the wing's two angles see the effective mass M_θθ − M_θb M_bb⁻¹ M_bθ (the body
    recoils), and each class has two modes (four eigenvalues) of the wing against its rods.

    Parameters
    ----------
    mass : (N, 10, 10) array
        M2 at each configuration (``dynamics.mass_matrix_and_bias``, both wings).
    k_rod, c_rod : (N, 2, 10, 10) arrays
        :func:`rod_matrices` at each configuration.
    k_joint, c_joint : (10, 10) arrays
        :func:`joint_matrices`.

    Returns
    -------
    Modes
        Four eigenvalues per configuration and class.
    """
    n = mass.shape[0]
    lam = np.zeros((n, 2, 4), dtype=complex)
    share = np.zeros((n, 2, 4, 2))
    for sym in range(2):
        t = _BASIS[sym]
        m_r = t.T @ mass @ t  # (N, 5, 5): θs, θe, then the body's three
        m_eff = m_r[:, :2, :2] - m_r[:, :2, 2:] @ np.linalg.solve(m_r[:, 2:, 2:], m_r[:, 2:, :2])
        kr = (t.T @ k_rod @ t)[:, :, :2, :2]  # (N, 2 rods, 2, 2)
        k_r = kr.sum(axis=1) + (t.T @ k_joint @ t)[:2, :2]
        c_r = (t.T @ c_rod @ t).sum(axis=1)[:, :2, :2] + (t.T @ c_joint @ t)[:2, :2]
        a = np.zeros((n, 4, 4))
        a[:, :2, 2:] = np.eye(2)
        a[:, 2:, :2] = -np.linalg.solve(m_eff, k_r)
        a[:, 2:, 2:] = -np.linalg.solve(m_eff, c_r)
        w = np.linalg.eigvals(a)  # (N, 4)
        # each eigenvector's angles x span the null space of Q(λ) = λ² M + λ C + K (2 × 2): of
        # its two candidate null vectors, the one of the larger norm (Q ≠ 0 for a mode)
        q = (
            w[..., None, None] ** 2 * m_eff[:, None]
            + w[..., None, None] * c_r[:, None]
            + k_r[:, None]
        )
        x1 = np.stack([-q[..., 0, 1], q[..., 0, 0]], axis=-1)
        x2 = np.stack([q[..., 1, 1], -q[..., 1, 0]], axis=-1)
        pick = np.linalg.norm(x1, axis=-1) >= np.linalg.norm(x2, axis=-1)
        x = np.where(pick[..., None], x1, x2)  # (N, 4, 2)
        energy = np.abs(np.einsum("nmi,nrij,nmj->nmr", x.conj(), kr, x))  # (N, 4, 2 rods)
        total = energy.sum(axis=-1, keepdims=True)
        share[:, sym] = np.where(total > 0.0, energy / np.where(total > 0.0, total, 1.0), 0.0)
        lam[:, sym] = w
    return Modes(lam=lam, share=share, max_dt=_candidate_limits(lam, share))


def _candidate_limits(lam: np.ndarray, share: np.ndarray) -> np.ndarray:
    """:func:`rk4_step_limit` of the eigenvalues that can set a minimum (of every rod's modes,
    of the symmetric ones, of all): exact for them, the lower bound RAY_X_MIN/|λ| for the rest
    (which no minimum reaches: each is above some other eigenvalue's exact limit)."""
    mag = np.abs(lam)
    with np.errstate(divide="ignore"):
        lower = np.where(mag > 0.0, RAY_X_MIN / mag, np.inf)
        upper = np.where(mag > 0.0, RAY_X_MAX / mag, np.inf)
    held = share.sum(axis=-1) > 0.0
    owner = np.where(held, share.argmax(axis=-1), -1)
    symmetric = np.zeros(lam.shape, dtype=bool)
    symmetric[:, 0] = True
    candidate = np.zeros(lam.shape, dtype=bool)
    for group in (owner == 0, owner == 1, symmetric, np.ones(lam.shape, dtype=bool)):
        if group.any():
            candidate |= group & (lower <= upper[group].min())
    candidate |= np.real(lam) > 0.0  # growing: its limit is 0
    out = lower.copy()
    out[candidate] = rk4_step_limit(lam[candidate])
    return out


@dataclass(frozen=True)
class RodMode:
    """A rod's limiting mode over the crank revolution and the FDC range.

    Attributes
    ----------
    name : str
    k_n_m, b_ns_m : float
        The rod's stiffness (N/m) and damping (N·s/m) in the flight (settings override).
    mode_hz : float
        |λ|/2π of the mode that limits its step: its undamped natural frequency (the rate of
        an overdamped mode), Hz.
    zeta : float
        −Re λ/|λ| (1 for an overdamped mode's real eigenvalue).
    max_dt_s : float
        The largest RK4 step that mode allows, s (:func:`rk4_step_limit`).
    symmetry : str
        ``"symmetric"`` or ``"antisymmetric"`` (the body's pitch and heave, or its roll and
        yaw, recoil against the wings).
    crank_deg : float
        Where in the revolution, deg.
    fdc_mm : dict
        At which FDC setting (a low/nominal/high corner), mm.
    own_mode : bool
        False when the rod leads no mode anywhere: then it is the mode in which it holds its
        largest share of the spring energy.
    """

    name: str
    k_n_m: float
    b_ns_m: float
    mode_hz: float
    zeta: float
    max_dt_s: float
    symmetry: str
    crank_deg: float
    fdc_mm: dict
    own_mode: bool = True

    def describe(self) -> str:
        """'rod L11 (k 1e+06 N/m, b 60 N·s/m) makes an antisymmetric mode of 3001 Hz (ζ 0.57)
        near crank 230°'."""
        article = "an" if self.symmetry[0] in "aeiou" else "a"
        return (
            f"rod {self.name} (k {self.k_n_m:.3g} N/m, b {self.b_ns_m:.3g} N·s/m) makes "
            f"{article} {self.symmetry} mode of {self.mode_hz:.0f} Hz (ζ {self.zeta:.2f}) near "
            f"crank {self.crank_deg:.0f}°"
        )


@dataclass(frozen=True)
class StepLimit:
    """What a design's rods allow RK4 (:func:`aerobat.sim.step_limit`).

    Attributes
    ----------
    rods : tuple of RodMode
        One per rod, in the order humerus rod, radius rod.
    max_stable_dt_s : float
        The largest step every mode of every configuration allows, s (inf: no mode).
    max_stable_dt_symmetric_s : float
        The same for the symmetric modes alone (what a longitudinal flight would take; not
        used by the rule, see the module docstring).
    configurations : int
        Configurations analysed (crank samples × revolving FDC corners).
    """

    rods: tuple[RodMode, ...]
    max_stable_dt_s: float
    max_stable_dt_symmetric_s: float
    configurations: int

    @property
    def limiting(self) -> RodMode | None:
        """The rod whose mode sets :attr:`max_stable_dt_s`."""
        return min(self.rods, key=lambda r: r.max_dt_s) if self.rods else None

    @property
    def auto_dt_s(self) -> float:
        """The step the rule takes when none is given (:func:`resolve_step`), s."""
        return NOMINAL_DT_S / auto_step_factor(self)


def rod_modes(
    names: tuple[str, str],
    k_b: np.ndarray,
    md: Modes,
    crank_rad: np.ndarray,
    fdc_mm: list[dict],
) -> tuple[RodMode, ...]:
    """Each rod's limiting mode from :func:`modes` of N configurations.

    Parameters
    ----------
    names : (humerus rod, radius rod)
    k_b : (2, 2) array
        Per rod, its stiffness (N/m) and damping (N·s/m).
    md : Modes
    crank_rad : (N,) array
        Each configuration's crank angle, rad.
    fdc_mm : list of N dicts
        Each configuration's FDC lengths, mm.
    """
    out = []
    for rod, name in enumerate(names):
        mine = md.owner == rod
        own = bool(mine.any())
        if own:
            dt = np.where(mine, md.max_dt, np.inf)
            idx = np.unravel_index(int(np.argmin(dt)), dt.shape)
        else:
            # a rod that leads no mode: the mode where it holds its largest share
            sh = md.share[..., rod]
            idx = np.unravel_index(int(np.argmax(sh)), sh.shape)
        lam = md.lam[idx]
        mag = abs(lam)
        out.append(
            RodMode(
                name=name,
                k_n_m=float(k_b[rod, 0]),
                b_ns_m=float(k_b[rod, 1]),
                mode_hz=float(mag / (2 * math.pi)),
                zeta=max(0.0, float(-lam.real / mag)) if mag > 0 else 0.0,
                max_dt_s=float(rk4_step_limit(lam)),
                symmetry=SYMMETRIES[idx[1]],
                crank_deg=float(math.degrees(crank_rad[idx[0]]) % 360.0),
                fdc_mm=dict(fdc_mm[idx[0]]),
                own_mode=own,
            )
        )
    return tuple(out)


def auto_step_factor(limit: StepLimit) -> int:
    """k of the automatic step NOMINAL_DT_S / k: the smallest whole k with
    NOMINAL_DT_S / k ≤ max_stable_dt_s / STEP_MARGIN."""
    allowed = limit.max_stable_dt_s / STEP_MARGIN
    if not allowed < NOMINAL_DT_S:  # inf included
        return 1
    if allowed <= 0.0:
        raise DesignError("the rods allow no RK4 step at all")
    k = math.ceil(NOMINAL_DT_S / allowed)
    while NOMINAL_DT_S / k > allowed:  # rounding of the division
        k += 1
    return k


def resolve_step(
    limit: StepLimit, dt_s: float | None, save_every: int, design: str
) -> tuple[float, int]:
    """The step a flight takes and its saving interval in steps.

    Parameters
    ----------
    limit : StepLimit
    dt_s : float or None
        The given step (``Sim.dt_s``), s; None: automatic.
    save_every : int
        ``Sim.save_every``: steps between saved samples when dt_s is given, steps of
        NOMINAL_DT_S when it is automatic (so the spacing stays save_every × 1e-4 s).
    design : str
        For the messages.

    Returns
    -------
    dt : float
        s; exactly NOMINAL_DT_S when the rods allow it (mimic: the seed's 1e-4 s).
    save_every : int
        Steps between saved samples.

    Raises
    ------
    DesignError
        A given step above the limit (naming the rod, its mode and the step it needs), or an
        automatic one below :data:`MIN_DT_S`.
    """
    worst = limit.limiting
    if dt_s is None:
        k = auto_step_factor(limit)
        dt = NOMINAL_DT_S / k
        if dt < MIN_DT_S:
            raise DesignError(
                f"design {design}: {worst.describe()} that RK4 takes only at steps up to "
                f"{worst.max_dt_s:.3g} s, below the floor of {MIN_DT_S:g} s (with the margin "
                f"{STEP_MARGIN:g}); soften or damp that rod less (rods.k_n_m, rods.b_ns_m or "
                "springs.rod_k_n_m / rod_b_ns_m), or set sim.dt_s yourself"
            )
        return dt, save_every * k
    if worst is not None and dt_s > limit.max_stable_dt_s:
        return _refuse(limit, dt_s, design)
    return float(dt_s), save_every


def _refuse(limit: StepLimit, dt_s: float, design: str):
    worst = limit.limiting
    raise DesignError(
        f"sim.dt_s = {dt_s:g} s is too large for design {design}: {worst.describe()}, which "
        f"needs dt ≤ {worst.max_dt_s:.3g} s for RK4; leave the step unset (automatic: "
        f"{limit.auto_dt_s:.3g} s) or give at most {worst.max_dt_s:.3g} s (aerobat design check "
        f"{design} lists every rod)"
    )
