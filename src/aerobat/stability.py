"""Stability of the wingbeat: the robot's wingbeat map, its periodic orbit, Floquet multipliers,
and the pitch stabiliser K_c designed on the linearised map.

The section
-----------
The crank speed loop drives the crank to ω_ref = 2π f, so a flapping flight is a periodic
system of period T = 1/f. The section is a fixed crank angle, and the wingbeat map P takes
the state there to the state one crank revolution later (the flow until the crank has turned
by exactly 2π: whole RK4 steps, then one shorter step onto the section,
:meth:`WingbeatMap.flow_to_section`).
On the section the crank angle is fixed, so a crank phase shift — neutral, the speed loop
does not hold a phase — is not a state. One motor drives both wings (the seed's Aerobat), so
both cranks share one rate. The state at the section, with the cyclic coordinates removed
(:class:`WingbeatMap`):

    attitude   yaw ψ, pitch θ_y, roll φ (ZYX angles; ψ dropped where the heading is cyclic:
               no horizontal wind), rad
    wings      θsL, θeL, θsR, θeR and their rates
    body       ẋ_B (W; heading-relative where the heading is cyclic), ω_B (B)
    KS inputs  the crank rate, FDC lengths and rates

The position x_B is cyclic (nothing depends on it) and dropped. ``symmetric=True`` keeps only
the mirror-symmetric motions (both wings alike, no lateral motion): the longitudinal problem of
the seed, in half the dimension, for a symmetric orbit.

One map evaluation is one wingbeat of the same compiled rollout as a flight
(:func:`aerobat.sim.rollout`), a batch of them runs on threads (one per core).
"""

from __future__ import annotations

import math
import os
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field

import numpy as np

from aerobat import dynamics as dyn
from aerobat import floquet, limits
from aerobat import sim as S
from aerobat.design import Design, DesignError, load_design
from aerobat.design.settings import Settings

FD_STEP = 1e-4  # central-difference step, in scaled units (docs/stability.md)
NEWTON_TOL = 1e-8  # scaled residual of the periodic orbit
SETTLE_BEATS = 20  # the first guess of the orbit: the state after this many wingbeats


def euler_zyx(r: np.ndarray) -> tuple[float, float, float]:
    """(ψ, θ, φ) with R = R_z(ψ) R_y(θ) R_x(φ); θ is the pitch, positive nose-down."""
    return (
        math.atan2(r[1, 0], r[0, 0]),
        math.asin(max(-1.0, min(1.0, -r[2, 0]))),
        math.atan2(r[2, 1], r[2, 2]),
    )


def rotation_zyx(psi: float, theta: float, phi: float) -> np.ndarray:
    """R_z(ψ) R_y(θ) R_x(φ)."""
    cz, sz = math.cos(psi), math.sin(psi)
    cy, sy = math.cos(theta), math.sin(theta)
    cx, sx = math.cos(phi), math.sin(phi)
    rz = np.array([[cz, -sz, 0.0], [sz, cz, 0.0], [0.0, 0.0, 1.0]])
    ry = np.array([[cy, 0.0, sy], [0.0, 1.0, 0.0], [-sy, 0.0, cy]])
    rx = np.array([[1.0, 0.0, 0.0], [0.0, cx, -sx], [0.0, sx, cx]])
    return rz @ ry @ rx


@dataclass
class WingbeatMap:
    """The map from one wingbeat to the next, for a design and settings (module docstring).

    Attributes
    ----------
    packed : aerobat.sim.Packed
    period_s : float
    n_steps : int
        RK4 steps per wingbeat.
    names : list of str
        The section state's components; ``scale`` (n,) their scales.
    """

    design: Design
    settings: Settings
    symmetric: bool = False
    workers: int | None = None
    packed: S.Packed = field(init=False)

    def __post_init__(self):
        s = self.settings
        f = s.control.flap_hz
        if f <= 0:
            raise DesignError("the wingbeat map needs a flapping frequency > 0 Hz")
        self.packed = S.pack_model(self.design, s)
        limits.check_wingbeat(f, self.packed.dt)  # a wingbeat not too long for the step
        self.period_s = 1.0 / f
        steps = self.period_s / self.packed.dt
        self.n_steps = round(steps)
        if abs(steps - self.n_steps) > 1e-6 * steps:
            raise DesignError(
                f"a wingbeat of {self.period_s:g} s is not a whole number of steps of "
                f"dt = {self.packed.dt:g} s: choose sim.dt_s so that 1/(f dt) is an integer"
            )
        wind = s.aero.wind_m_s
        self.heading_cyclic = wind[0] == 0.0 and wind[1] == 0.0
        self.n_f = len(self.packed.fdc_names)
        self.q1_ref = self.packed.q1_0.copy()
        self.crank_ref = 0.0
        self._build_names()

    # -- the section coordinates ---------------------------------------------------------

    def _build_names(self):
        omega = 2 * math.pi / self.period_s
        names, scale = [], []

        def add(name, sc):
            names.append(name)
            scale.append(sc)

        if self.symmetric:
            add("pitch", 1.0)
            for k in ("shoulder", "elbow"):
                add(f"{k} angle", 1.0)
            for k in ("shoulder", "elbow"):
                add(f"{k} rate", omega)
            add("forward speed", 1.0)
            add("vertical speed", 1.0)
            add("pitch rate", 0.1 * omega)
            add("crank rate", omega)
            for n in self.packed.fdc_names:
                add(f"FDC {n}", 1e-3)
            for n in self.packed.fdc_names:
                add(f"FDC {n} rate", 1e-3 * omega)
        else:
            if not self.heading_cyclic:
                add("yaw", 1.0)
            add("pitch", 1.0)
            add("roll", 1.0)
            for side in ("left", "right"):
                for k in ("shoulder", "elbow"):
                    add(f"{k} angle {side}", 1.0)
            for side in ("left", "right"):
                for k in ("shoulder", "elbow"):
                    add(f"{k} rate {side}", omega)
            for k in ("forward speed", "lateral speed", "vertical speed"):
                add(k, 1.0)
            for k in ("roll rate", "pitch rate", "yaw rate"):
                add(k, 0.1 * omega)
            add("crank rate", omega)
            for side in ("left", "right"):
                for n in self.packed.fdc_names:
                    add(f"FDC {n} {side}", 1e-3)
            for side in ("left", "right"):
                for n in self.packed.fdc_names:
                    add(f"FDC {n} rate {side}", 1e-3 * omega)
        self.names = names
        self.scale = np.array(scale)

    @property
    def n(self) -> int:
        return len(self.names)

    def to_section(self, y: np.ndarray, r: np.ndarray) -> np.ndarray:
        """The section state x (n,) of a kernel state (y, R_WB)."""
        psi, theta, phi = euler_zyx(r)
        v_w = y[dyn.Y_V + 4 : dyn.Y_V + 7].copy()
        if self.heading_cyclic:
            c, s = math.cos(-psi), math.sin(-psi)
            v_w[0], v_w[1] = c * v_w[0] - s * v_w[1], s * v_w[0] + c * v_w[1]
        th = y[dyn.Y_TH : dyn.Y_TH + 4]
        rates = y[dyn.Y_V : dyn.Y_V + 4]
        om = y[dyn.Y_V + 7 : dyn.Y_V + 10]
        crank_rate = y[dyn.Y_CRANK_RATE : dyn.Y_CRANK_RATE + 1]
        nf = self.n_f
        lengths = y[dyn.Y_FDC : dyn.Y_FDC + 2 * nf]
        length_rates = y[dyn.Y_FDC + 2 * nf : dyn.Y_FDC + 4 * nf]
        if self.symmetric:
            return np.concatenate(
                [
                    [theta],
                    th[0:2],
                    rates[0:2],
                    [v_w[0], v_w[2], om[1]],
                    crank_rate,
                    lengths[:nf],
                    length_rates[:nf],
                ]
            )
        att = [theta, phi] if self.heading_cyclic else [psi, theta, phi]
        return np.concatenate([att, th, rates, v_w, om, crank_rate, lengths, length_rates])

    def from_section(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The kernel state (y, R_WB) of a section state x (position at the origin)."""
        y = self.packed.y0.copy()
        y[dyn.Y_X : dyn.Y_X + 3] = 0.0
        nf = self.n_f
        if self.symmetric:
            theta = x[0]
            r = rotation_zyx(0.0, theta, 0.0)
            y[dyn.Y_TH : dyn.Y_TH + 4] = np.tile(x[1:3], 2)
            y[dyn.Y_V : dyn.Y_V + 4] = np.tile(x[3:5], 2)
            y[dyn.Y_V + 4 : dyn.Y_V + 7] = [x[5], 0.0, x[6]]
            y[dyn.Y_V + 7 : dyn.Y_V + 10] = [0.0, x[7], 0.0]
            y[dyn.Y_CRANK : dyn.Y_CRANK + 2] = self.crank_ref
            y[dyn.Y_CRANK_RATE : dyn.Y_CRANK_RATE + 2] = x[8]
            y[dyn.Y_FDC : dyn.Y_FDC + 2 * nf] = np.tile(x[9 : 9 + nf], 2)
            y[dyn.Y_FDC + 2 * nf : dyn.Y_FDC + 4 * nf] = np.tile(x[9 + nf : 9 + 2 * nf], 2)
            return y, r
        k = 2 if self.heading_cyclic else 3
        psi, theta, phi = (0.0, x[0], x[1]) if self.heading_cyclic else (x[0], x[1], x[2])
        r = rotation_zyx(psi, theta, phi)
        y[dyn.Y_TH : dyn.Y_TH + 4] = x[k : k + 4]
        y[dyn.Y_V : dyn.Y_V + 4] = x[k + 4 : k + 8]
        y[dyn.Y_V + 4 : dyn.Y_V + 7] = x[k + 8 : k + 11]
        y[dyn.Y_V + 7 : dyn.Y_V + 10] = x[k + 11 : k + 14]
        y[dyn.Y_CRANK : dyn.Y_CRANK + 2] = self.crank_ref
        y[dyn.Y_CRANK_RATE : dyn.Y_CRANK_RATE + 2] = x[k + 14]
        y[dyn.Y_FDC : dyn.Y_FDC + 4 * nf] = x[k + 15 : k + 15 + 4 * nf]
        return y, r

    # -- the map ---------------------------------------------------------------------------

    def flow(self, y, r, q1, n_beats: int = 1, model: dyn.Model | None = None):
        """(y, R, q1, status) after n_beats wingbeats of time from a kernel state."""
        n = self.n_steps * n_beats
        _, status, _, y1, r1, q11 = S.rollout(
            model or self.packed.model, y, r, q1, self.packed.dt, n, n, 0.0, False
        )
        return y1, r1, q11, status

    def flow_to_section(self, y, r, q1, model: dyn.Model | None = None):
        """(y, R, q1, status) when the crank has turned by exactly 2π from y's crank angle:
        whole steps while more than 1.5 steps remain, then steps of the remaining time by the
        crank rate until the crank lies on the section (to 1e-13 rad)."""
        m = model or self.packed.model
        dt = self.packed.dt
        target = y[dyn.Y_CRANK] + 2 * math.pi
        n = max(1, self.n_steps - 2)
        _, status, _, y, r, q1 = S.rollout(m, y, r, q1, dt, n, n, 0.0, False)
        for _ in range(self.n_steps):
            if status != dyn.STATUS_OK:
                break
            gap = target - y[dyn.Y_CRANK]
            if abs(gap) < 1e-13:
                break
            h = gap / y[dyn.Y_CRANK_RATE]
            h = dt if h > 1.5 * dt else h
            _, status, _, y, r, q1 = S.rollout(m, y, r, q1, h, 1, 1, 0.0, False)
        return y, r, q1, status

    def _one(self, x: np.ndarray, model: dyn.Model | None = None) -> np.ndarray:
        y, r = self.from_section(x)
        y1, r1, _, status = self.flow_to_section(y, r, self.q1_ref, model)
        if status != dyn.STATUS_OK:
            return np.full(self.n, np.nan)
        return self.to_section(y1, r1)

    def __call__(self, xs: np.ndarray, models=None) -> np.ndarray:
        """P on a batch (B, n) -> (B, n), in parallel; NaN rows for failed wingbeats."""
        xs = np.atleast_2d(xs)
        models = models or [None] * len(xs)
        with ThreadPoolExecutor(min(self.workers or os.cpu_count() or 1, len(xs))) as pool:
            return np.array(list(pool.map(self._one, xs, models)))

    def settle(self, n_beats: int = SETTLE_BEATS) -> np.ndarray:
        """The section state after n_beats wingbeats from the settings' initial state (the
        orbit's first guess); it also fixes the KS warm start and the crank reference."""
        limits.refuse_above(
            self.n_steps * n_beats,
            "MAX_RK4_STEPS",
            unit="RK4 steps",
            what=f"a settling run of {n_beats} wingbeats of {self.n_steps} steps",
            way_out="give fewer settle beats (--settle-beats) or a higher control.flap_hz",
        )
        p = self.packed
        y, r, q1, status = self.flow(p.y0, p.r0, p.q1_0, n_beats)
        if status != dyn.STATUS_OK:
            raise floquet.FloquetError(
                f"the {n_beats}-wingbeat settling run failed: "
                f"{S.failure_reason(self.packed, status, y, q1)}"
            )
        self.q1_ref = q1.copy()
        self.crank_ref = float(y[dyn.Y_CRANK])
        return self.to_section(y, r)


# ---------------------------------------------------------------------------------------------
# Results


MODE_SHARE = 0.2  # a state names a mode when it holds this share of the eigenvector's norm


def mode_label(vector: np.ndarray, names: list[str]) -> str:
    """The states that dominate a (scaled) eigenvector, largest first: "pitch, forward speed"."""
    share = np.abs(vector) ** 2
    share = share / share.sum()
    order = np.argsort(-share)
    picked = [names[i] for i in order[:3] if share[i] >= MODE_SHARE] or [names[order[0]]]
    return ", ".join(picked)


#: JSON keys of a stability result -> (units, description)
RESULTS = {
    "design": ("", "design name"),
    "controller": ("", "open or pitch"),
    "period_s": ("s", "the wingbeat period T = 1/f"),
    "orbit_residual": ("1", "max |P(x) − x| / scale at the periodic orbit"),
    "converged": ("", "whether Newton shooting reached the tolerance"),
    "multipliers": ("1", "Floquet multipliers [re, im], largest |λ| first"),
    "max_abs": ("1", "the largest |λ| (< 1: the orbit attracts)"),
    "modes": ("", "the dominant states of each multiplier's eigenvector"),
    "orbit": ("", "the orbit at the section: pitch_deg, velocity_W_m_s"),
    "state_names": ("", "the section state's components (symmetric: longitudinal only)"),
    "pitch_mode": ("", "the mode with the largest pitch share: multiplier, |λ|, |eigenvector|"),
    "dt_s": ("s", "RK4 step of the wingbeat map: sim.dt_s, or the automatic one"),
    "wall_s": ("s", "wall time"),
}


@dataclass(frozen=True)
class Stability:
    """A periodic orbit and its Floquet multipliers (:data:`RESULTS`)."""

    design: str
    controller: str
    period_s: float
    orbit_residual: float
    converged: bool
    values: np.ndarray
    vectors: np.ndarray
    names: list[str]
    x: np.ndarray
    monodromy: np.ndarray
    scale: np.ndarray
    wall_s: float
    dt_s: float = math.nan

    @property
    def max_abs(self) -> float:
        return float(np.max(np.abs(self.values)))

    @property
    def modes(self) -> list[str]:
        return [mode_label(self.vectors[:, k], self.names) for k in range(len(self.values))]

    def mode(self, name: str) -> int:
        """Index of the multiplier whose eigenvector holds the largest share of state ``name``
        (``mode("pitch")``: the pitch mode)."""
        if name not in self.names:
            raise KeyError(f"no state {name!r}: the states are {', '.join(self.names)}")
        i = self.names.index(name)
        share = np.abs(self.vectors[i, :]) ** 2 / np.sum(np.abs(self.vectors) ** 2, axis=0)
        return int(np.argmax(share))

    def orbit(self) -> dict:
        i_pitch = self.names.index("pitch")
        speeds = [
            n for n in ("forward speed", "lateral speed", "vertical speed") if n in self.names
        ]
        v = {n: float(self.x[self.names.index(n)]) for n in speeds}
        return {
            "pitch_deg": math.degrees(self.x[i_pitch]),
            "velocity_W_m_s": [
                v.get("forward speed", 0.0),
                v.get("lateral speed", 0.0),
                v.get("vertical speed", 0.0),
            ],
        }

    def to_json(self) -> dict:
        k = self.mode("pitch")
        return {
            "design": self.design,
            "controller": self.controller,
            "period_s": self.period_s,
            "orbit_residual": self.orbit_residual,
            "converged": self.converged,
            "multipliers": [[float(v.real), float(v.imag)] for v in self.values],
            "max_abs": self.max_abs,
            "modes": self.modes,
            "orbit": self.orbit(),
            "state_names": self.names,
            "pitch_mode": {
                "multiplier": [float(self.values[k].real), float(self.values[k].imag)],
                "abs": float(abs(self.values[k])),
                "eigenvector_abs": np.abs(self.vectors[:, k]).tolist(),
            },
            "dt_s": self.dt_s,
            "wall_s": self.wall_s,
        }


def stability(
    design: Design | str,
    settings: Settings | None = None,
    *,
    symmetric: bool = False,
    settle_beats: int = SETTLE_BEATS,
    step: float = FD_STEP,
    tol: float = NEWTON_TOL,
    workers: int | None = None,
) -> Stability:
    """The periodic orbit (Newton shooting from the state after ``settle_beats`` wingbeats)
    and its Floquet multipliers.

    Parameters
    ----------
    symmetric
        Only the mirror-symmetric (longitudinal) motions (a symmetric orbit: no side wind).
    step
        Central-difference step in scaled units.

    Returns
    -------
    Stability
        ``converged`` is False when Newton did not reach ``tol``: the multipliers are then
        those at the best state found (a drifting orbit: see ``orbit_residual``).
    """
    start = time.perf_counter()
    design = design if isinstance(design, Design) else load_design(design)
    settings = settings or Settings()
    wmap = WingbeatMap(design, settings, symmetric=symmetric, workers=workers)
    x0 = wmap.settle(settle_beats)
    fp = floquet.newton_fixed_point(wmap, x0, wmap.scale, step=step, tol=tol)
    values, vectors = floquet.multipliers(fp.monodromy, wmap.scale)
    return Stability(
        design=design.name,
        controller=settings.control.controller,
        period_s=wmap.period_s,
        orbit_residual=fp.residual,
        converged=fp.converged,
        values=values,
        vectors=vectors,
        names=wmap.names,
        x=fp.x,
        monodromy=fp.monodromy,
        scale=wmap.scale,
        wall_s=time.perf_counter() - start,
        dt_s=wmap.packed.dt,
    )


# ---------------------------------------------------------------------------------------------
# K_c from the linearised wingbeat map


def _model_with_fdc_ref(model: dyn.Model, l_zp: np.ndarray) -> dyn.Model:
    fdc = model.fdc.copy()
    fdc[dyn.FDC_ZP] = l_zp
    return model._replace(fdc=fdc)


def linearise(
    wmap: WingbeatMap, x: np.ndarray, step: float = FD_STEP
) -> tuple[np.ndarray, np.ndarray]:
    """x⁺ = A x + B Δl_ref about a section state x: A = ∂P/∂x, B (n, n_f) = ∂P/∂l_ref,zp
    (m), both by central differences in one batch.

    The inputs are the FDC references, held over the wingbeat (both wings alike)."""
    p = wmap.packed
    n_f = wmap.n_f
    h_l = step * 1e-3  # m: the scaled step of an FDC length (scale 1 mm)
    xs = [x + step * wmap.scale[j] * e for j, e in enumerate(np.eye(wmap.n))]
    xs += [x - step * wmap.scale[j] * e for j, e in enumerate(np.eye(wmap.n))]
    models = [None] * len(xs)
    l0 = p.model.fdc[dyn.FDC_ZP]
    for sign in (1.0, -1.0):
        for j in range(n_f):
            xs.append(x)
            models.append(_model_with_fdc_ref(p.model, l0 + sign * h_l * np.eye(n_f)[j]))
    out = wmap(np.array(xs), models)
    n = wmap.n
    a = ((out[:n] - out[n : 2 * n]) / (2 * step * wmap.scale)).T
    b = ((out[2 * n : 2 * n + n_f] - out[2 * n + n_f :]) / (2 * h_l)).T
    return a, b


#: JSON keys of a synthesis result -> (units, description)
SYNTHESIS = {
    "kc_mm_per_deg": ("mm/deg", "K_c of l_ref = l_ref,zp + K_c (θ_y,ref − θ_y), by FDC"),
    "closed_loop_max_abs": ("1", "largest |λ| of the linear map closed by the pitch-only K_c"),
    "open_loop_max_abs": ("1", "largest |λ| of the open-loop map"),
    "lqr_max_abs": ("1", "largest |λ| with the full-state LQR gain"),
    "pitch_ref_deg": ("deg", "θ_y,ref: the open-loop orbit's pitch at the section"),
    "q_pitch": ("1", "LQR weight on pitch (rad²)"),
    "r_fdc": ("1", "LQR weight on each FDC reference (mm²)"),
    "dt_s": ("s", "RK4 step of the wingbeat map: sim.dt_s, or the automatic one"),
    "wall_s": ("s", "wall time"),
}


@dataclass(frozen=True)
class Synthesis:
    """K_c designed on the linearised wingbeat map (:data:`SYNTHESIS`)."""

    kc_mm_per_deg: dict[str, float]
    closed_loop_max_abs: float
    open_loop_max_abs: float
    lqr_max_abs: float
    pitch_ref_deg: float
    q_pitch: float
    r_fdc: float
    wall_s: float
    full_state_gain: np.ndarray = field(repr=False)
    dt_s: float = math.nan

    def to_json(self) -> dict:
        return {k: getattr(self, k) for k in SYNTHESIS}


def _rho(a: np.ndarray) -> float:
    return float(np.max(np.abs(np.linalg.eigvals(a))))


def synthesize_kc(
    design: Design | str,
    settings: Settings | None = None,
    *,
    q_pitch: float = 1.0,
    r_fdc: float = 1e-3,
    q_other: float = 1e-4,
    kc_bound_mm_per_deg: float = 2.0,
    settle_beats: int = SETTLE_BEATS,
    step: float = FD_STEP,
    workers: int | None = None,
) -> Synthesis:
    """K_c for the seed's pitch stabiliser from the linearised wingbeat map (longitudinal).

    1. The open-loop orbit (Newton shooting on the symmetric wingbeat map) and x⁺ = A x + B u
       about it, u = Δl_ref in mm, the state scaled (module docstring).
    2. The discrete LQR gain K (scipy ``solve_discrete_are``) for the cost
       Σ q_pitch δθ² + q_other |x_s|² + r_fdc |u|² per wingbeat: full state feedback u = −K x_s.
    3. Projected onto the seed's structure u = K_c (θ_y,ref − θ_y): the pitch-only gain k that
       minimises the same quadratic cost of the closed loop A − B k e_θᵀ (its discrete Lyapunov
       equation), from K's pitch column, within ±kc_bound_mm_per_deg.

    θ_y,ref is the orbit's section pitch. The law in the kernel acts at every RK stage, not
    once per wingbeat: check the result with ``stability(..., controller="pitch")``.

    The inputs u are the free FDCs' references (:func:`aerobat.sim.free_fdcs`): an FDC that
    shapes the massed humerus or radius is held (its column of B dropped, its K_c 0).

    Raises
    ------
    DesignError
        Before any flight, for a design with no free FDC (:func:`aerobat.sim.pitch_inputs`).
    """
    from scipy.linalg import solve_discrete_are, solve_discrete_lyapunov
    from scipy.optimize import minimize

    start = time.perf_counter()
    design = design if isinstance(design, Design) else load_design(design)
    inputs = S.pitch_inputs(design)  # the free FDCs' indices; refuses a design with none
    settings = (settings or Settings()).with_overrides(control={"controller": "open"})
    wmap = WingbeatMap(design, settings, symmetric=True, workers=workers)
    x0 = wmap.settle(settle_beats)
    fp = floquet.newton_fixed_point(wmap, x0, wmap.scale, step=step)
    a, b = linearise(wmap, fp.x, step)
    # the inputs: the free FDCs only; those that shape the massed humerus/radius are held at
    # l_ref,zp (K_c = 0, aerobat.sim.held_fdcs)
    b = b[:, inputs]
    sc = wmap.scale
    a_s = a * sc[None, :] / sc[:, None]
    b_s = b * 1e-3 / sc[:, None]  # u in mm
    n, m = b_s.shape
    i_pitch = wmap.names.index("pitch")
    q = q_other * np.eye(n)
    q[i_pitch, i_pitch] += q_pitch
    r = r_fdc * np.eye(m)
    p_are = solve_discrete_are(a_s, b_s, q, r)
    k_full = np.linalg.solve(r + b_s.T @ p_are @ b_s, b_s.T @ p_are @ a_s)
    e_p = np.zeros(n)
    e_p[i_pitch] = 1.0
    bound = kc_bound_mm_per_deg * 180.0 / math.pi  # mm/rad

    def cost(k):
        a_cl = a_s - np.outer(b_s @ k, e_p)
        if _rho(a_cl) >= 1.0:
            return 1e12 * _rho(a_cl)
        q_cl = q + r_fdc * np.outer(e_p, e_p) * float(k @ k)
        return float(np.trace(solve_discrete_lyapunov(a_cl.T, q_cl)))

    k0 = np.clip(k_full[:, i_pitch], -bound, bound)
    res = minimize(cost, k0, method="Powell", bounds=[(-bound, bound)] * m, options={"xtol": 1e-3})
    k = res.x
    kc = np.zeros(wmap.n_f)
    kc[inputs] = k * math.pi / 180.0  # mm/rad -> mm/deg: u = −k δθ = K_c (θ_ref − θ)
    return Synthesis(
        kc_mm_per_deg={nm: float(v) for nm, v in zip(wmap.packed.fdc_names, kc, strict=True)},
        closed_loop_max_abs=_rho(a_s - np.outer(b_s @ k, e_p)),
        open_loop_max_abs=_rho(a_s),
        lqr_max_abs=_rho(a_s - b_s @ k_full),
        pitch_ref_deg=math.degrees(fp.x[i_pitch]),
        q_pitch=q_pitch,
        r_fdc=r_fdc,
        wall_s=time.perf_counter() - start,
        full_state_gain=k_full,
        dt_s=wmap.packed.dt,
    )
